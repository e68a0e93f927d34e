//! Point-to-point ICP refinement of an initial pose (nearest neighbours with kiddo, Kabsch per iteration).

use super::{RegistrationError, kabsch};
use crate::geometry::se3::apply;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Matrix4;
use rayon::prelude::*;

/// ICP settings.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpSettings {
    /// Pairs farther apart than this (metres) are ignored.
    pub max_correspondence_distance: f32,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Stop when the pose changes by less than this (translation metres / rotation radians, summed).
    pub tolerance: f64,
}

impl Default for IcpSettings {
    fn default() -> Self {
        Self { max_correspondence_distance: 0.05, max_iterations: 30, tolerance: 1e-6 }
    }
}

/// The refined pose and its final inlier statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// Refined transform (src into tgt).
    pub transform: Matrix4<f64>,
    /// Source points with a target neighbour within the distance.
    pub inliers: usize,
    /// Inliers / source points.
    pub fitness: f64,
    /// RMS distance of the inliers.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}

/// Refines `initial` by point-to-point ICP of `src` onto `tgt`.
pub fn icp(src: &[[f32; 3]], tgt: &[[f32; 3]], initial: &Matrix4<f64>, settings: &IcpSettings) -> Result<IcpResult, RegistrationError> {
    if src.len() < 3 || tgt.len() < 3 {
        return Err(RegistrationError::TooFewCorrespondences { found: src.len().min(tgt.len()), required: 3 });
    }
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(tgt).map_err(|_| RegistrationError::Degenerate)?;
    let r2 = settings.max_correspondence_distance * settings.max_correspondence_distance;
    let mut t = *initial;
    let mut iterations = 0;
    // Nearest target of every moved source point within the distance: (src index, tgt index, d^2).
    let matches = |t: &Matrix4<f64>| -> Vec<(usize, usize, f32)> {
        src.par_iter()
            .enumerate()
            .filter_map(|(i, p)| {
                let nn = tree.query(&apply(t, *p)).nearest_one::<SquaredEuclidean<f32>>().execute();
                (nn.distance < r2).then_some((i, nn.item as usize, nn.distance))
            })
            .collect()
    };
    for _ in 0..settings.max_iterations {
        // Step 1: correspondences under the current pose.
        let m = matches(&t);
        if m.len() < 3 {
            break;
        }
        // Step 2: best rigid fit of the original source points onto their matches.
        let a: Vec<[f32; 3]> = m.iter().map(|&(i, _, _)| src[i]).collect();
        let b: Vec<[f32; 3]> = m.iter().map(|&(_, j, _)| tgt[j]).collect();
        let next = kabsch(&a, &b, None)?;
        iterations += 1;
        let change = (next - t).abs().sum();
        t = next;
        if change < settings.tolerance {
            break;
        }
    }
    let m = matches(&t);
    let rmse = if m.is_empty() { 0.0 } else { (m.iter().map(|x| x.2 as f64).sum::<f64>() / m.len() as f64).sqrt() };
    Ok(IcpResult { transform: t, inliers: m.len(), fitness: m.len() as f64 / src.len() as f64, inlier_rmse: rmse, iterations })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::se3::{apply_all, from_axis_angle, from_rotation_translation, rotation, rotation_angle_deg};
    use nalgebra::Vector3;

    #[test]
    fn recovers_a_small_offset_on_a_structured_cloud() {
        // Random points on three orthogonal planes (a corner): well constrained, no grid aliasing.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut src = Vec::new();
        for _ in 0..3000 {
            let (u, v): (f32, f32) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            src.extend([[u, v, 0.0], [u, 0.0, v], [0.0, u, v]]);
        }
        let truth = from_rotation_translation(&from_axis_angle(&Vector3::new(0.2, 1.0, 0.3).normalize(), 0.04), &Vector3::new(0.02, -0.015, 0.0));
        let tgt = apply_all(&truth, &src);
        let r = icp(&src, &tgt, &Matrix4::identity(), &IcpSettings { max_correspondence_distance: 0.1, max_iterations: 200, tolerance: 1e-9 }).expect("icp");
        assert!(rotation_angle_deg(&rotation(&r.transform), &rotation(&truth)) < 0.1, "{}", r.transform);
        assert!((r.transform.fixed_view::<3, 1>(0, 3) - truth.fixed_view::<3, 1>(0, 3)).norm() < 1e-3);
        assert!(r.fitness > 0.99);
    }
}
