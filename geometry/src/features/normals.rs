//! Surface normals by PCA: the direction of least variance of a point's neighbourhood.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// The unit normal of every point: the eigenvector of the smallest eigenvalue of the covariance of its
/// neighbours within `radius` (at most `max_nn`, the nearest), turned to face `viewpoint`. A point with fewer
/// than three neighbours gets the zero vector (no surface to speak of; descriptors skip it).
pub fn estimate_normals(
    points: &[[f32; 3]],
    tree: &ImmutableKdTree<f32, 3>,
    radius: f32,
    max_nn: usize,
    viewpoint: [f32; 3],
) -> Vec<[f32; 3]> {
    let r2 = radius * radius;
    points
        .par_iter()
        .map(|p| {
            // All within the radius (unsorted: faster), then the nearest `max_nn` of them.
            let mut nn: Vec<(f32, u32)> = tree
                .query(p)
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .execute()
                .iter()
                .map(|h| (h.distance, h.item))
                .collect();
            if nn.len() > max_nn.max(3) {
                nn.select_nth_unstable_by(max_nn.max(3), |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                nn.truncate(max_nn.max(3));
            }
            if nn.len() < 3 {
                return [0.0; 3];
            }
            // Covariance of the neighbourhood, in f64 around its mean.  // (3, 3)
            let q = |i: u32| {
                let v = points[i as usize];
                Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
            };
            let mean = nn.iter().map(|h| q(h.1)).sum::<Vector3<f64>>() / nn.len() as f64;
            let cov = nn.iter().fold(Matrix3::zeros(), |c, h| {
                let d = q(h.1) - mean;
                c + d * d.transpose()
            });
            let eig = cov.symmetric_eigen();
            let n = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
            let to_view =
                Vector3::new((viewpoint[0] - p[0]) as f64, (viewpoint[1] - p[1]) as f64, (viewpoint[2] - p[2]) as f64);
            let n = if n.dot(&to_view) < 0.0 { -n } else { n };
            [n.x as f32, n.y as f32, n.z as f32]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plane's normals are its normal, facing the viewpoint on either side.
    #[test]
    fn normals_of_a_plane_face_the_viewpoint() {
        let pts: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32 * 0.05, (i / 20) as f32 * 0.05, 1.0]).collect();
        let tree = ImmutableKdTree::new_from_slice(&pts).expect("tree");
        for (view, sign) in [([0.0, 0.0, 0.0], -1.0), ([0.0, 0.0, 5.0], 1.0)] {
            let n = estimate_normals(&pts, &tree, 0.12, 30, view);
            assert!(n.iter().all(|v| (v[2] - sign).abs() < 1e-5 && v[0].abs() < 1e-5), "{view:?}: {:?}", n[0]);
        }
        // Too few neighbours within the radius: no normal.
        let n = estimate_normals(&pts, &tree, 0.01, 30, [0.0; 3]);
        assert!(n.iter().all(|v| *v == [0.0; 3]));
    }
}
