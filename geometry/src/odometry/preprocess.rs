//! A scan made ready for tracking (KISS-ICP, Sec. III-B): points outside `(min_range, max_range)` of the
//! sensor are dropped (a point at the sensor itself is no measurement), the rest sampled one point per voxel of `0.5 v` for the map and again at `1.5 v` for
//! registration (`v` the map's voxel). Both keep measured points, not voxel centres.

use crate::cloud::voxel::voxel_filter;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// One scan, in the sensor frame, at the two samplings.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedScan {
    /// One point per `0.5 v` voxel: what the map receives.
    pub frame: Vec<[f32; 3]>,
    /// One point per `1.5 v` voxel of `frame`: what ICP aligns.
    pub source: Vec<[f32; 3]>,
}

/// Crops `points` to the range bounds and samples them for a map of voxel `voxel`.
pub fn preprocess(points: &[[f32; 3]], min_range: f32, max_range: f32, voxel: f32) -> PreparedScan {
    let (min2, max2) = (min_range * min_range, max_range * max_range);
    let cropped: Vec<[f32; 3]> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .filter(|p| {
            let r2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
            r2 > min2 && r2 < max2
        })
        .copied()
        .collect();
    // The filter keeps the first point met in each voxel: in a scan's own order that is always the same
    // beam's, a sampling biased within every voxel. Shuffled (with a fixed seed, so runs repeat), the
    // kept point is any of the voxel's.
    let mut cropped = cropped;
    cropped.shuffle(&mut ChaCha8Rng::seed_from_u64(0x6b69_7373));
    let frame = voxel_filter(&cropped, 0.5 * voxel);
    let source = voxel_filter(&frame, 1.5 * voxel);
    PreparedScan { frame, source }
}

/// The range of a scan (metres): the distance of its farthest finite point from the sensor, the default
/// `max_range` of a sequence whose sensor is not named.
pub fn scan_range(points: &[[f32; 3]]) -> f32 {
    points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
        .fold(0.0, f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_out_of_range_and_non_finite_ones_are_dropped() {
        let pts = [[0.5, 0.0, 0.0], [3.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [200.0, 0.0, 0.0]];
        let s = preprocess(&pts, 1.0, 100.0, 1.0);
        assert_eq!(
            preprocess(&[[0.0; 3], [3.0, 0.0, 0.0]], 0.0, 100.0, 1.0).frame,
            vec![[3.0, 0.0, 0.0]],
            "the origin"
        );
        assert_eq!(s.frame, vec![[3.0, 0.0, 0.0]]);
        assert_eq!(s.source, s.frame);
    }

    #[test]
    fn the_registration_sampling_is_coarser() {
        let pts: Vec<[f32; 3]> = (0..1000).map(|i| [i as f32 * 0.01, 1.0, 0.0]).collect();
        let s = preprocess(&pts, 0.0, 100.0, 0.2);
        assert_eq!(s.frame.len(), 100, "one point per 0.1 m");
        assert_eq!(s.source.len(), 34, "one per 0.3 m");
        assert_eq!(scan_range(&pts), 9.99f32.hypot(1.0));
    }
}
