//! Points with a non-finite coordinate (the invalid pixels of organised clouds are NaN): the one place that
//! finds and drops them, for the service's checks, its engines and the registrar.

use std::borrow::Cow;

/// Whether every coordinate of `p` is finite.
pub fn is_finite(p: &[f32; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// The index of the first point with a non-finite coordinate, `None` when all are finite.
///
/// ```
/// use cofinet_geometry::cloud::first_non_finite;
/// assert_eq!(first_non_finite(&[[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0]]), Some(1));
/// assert_eq!(first_non_finite(&[[0.0, 1.0, 2.0]]), None);
/// ```
pub fn first_non_finite(points: &[[f32; 3]]) -> Option<usize> {
    points.iter().position(|p| !is_finite(p))
}

/// The finite points of a cloud, borrowed when all are, and then (`Some`) the input index of each kept
/// point.
///
/// ```
/// use cofinet_geometry::cloud::finite_points;
/// let pts = [[0.0, 0.0, 0.0], [f32::INFINITY, 0.0, 0.0], [1.0, 0.0, 0.0]];
/// let (kept, map) = finite_points(&pts);
/// assert_eq!(kept.len(), 2);
/// assert_eq!(map, Some(vec![0, 2]));
/// ```
pub fn finite_points(points: &[[f32; 3]]) -> (Cow<'_, [[f32; 3]]>, Option<Vec<usize>>) {
    if first_non_finite(points).is_none() {
        return (Cow::Borrowed(points), None);
    }
    let map: Vec<usize> = (0..points.len()).filter(|&i| is_finite(&points[i])).collect();
    (Cow::Owned(map.iter().map(|&i| points[i]).collect()), Some(map))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The kept points are exactly the finite ones, in order, and the map points back at them.
        #[test]
        fn keeps_exactly_the_finite_points_in_order(
            raw in proptest::collection::vec((0u8..4, -1e3f32..1e3), 0..200)
        ) {
            let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
            let points: Vec<[f32; 3]> = raw
                .iter()
                .map(|&(k, v)| if (k as usize) < bad.len() { [v, bad[k as usize], v] } else { [v, v, v] })
                .collect();
            let (kept, map) = finite_points(&points);
            let want: Vec<[f32; 3]> = points.iter().copied().filter(is_finite).collect();
            prop_assert_eq!(&kept[..], &want[..]);
            match map {
                None => prop_assert_eq!(want.len(), points.len()),
                Some(m) => {
                    prop_assert_eq!(m.len(), kept.len());
                    for (i, &j) in m.iter().enumerate() {
                        prop_assert_eq!(points[j], kept[i]);
                    }
                }
            }
            prop_assert_eq!(first_non_finite(&points), points.iter().position(|p| !is_finite(p)));
        }
    }
}
