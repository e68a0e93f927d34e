//! Trajectory metrics of odometry: chaining relative motions into poses, the absolute trajectory error
//! (ATE: RMSE of the positions after the rigid alignment that minimises it, Horn / Umeyama without scale)
//! and the relative pose error per step (RPE).
//!
//! A pose `P_i` maps scan i's points into the frame of scan 0; a motion `T_i` maps scan i into scan i - 1
//! (what registering scan i onto scan i - 1 returns), so `P_i = P_{i-1} T_i` with `P_0 = I`.

use crate::registration::kabsch;
use nalgebra::Isometry3;

/// Poses of scans 0..=n from the n motions of scans 1..=n onto their predecessors.
pub fn chain(motions: &[Isometry3<f64>]) -> Vec<Isometry3<f64>> {
    let mut poses = Vec::with_capacity(motions.len() + 1);
    poses.push(Isometry3::identity());
    for m in motions {
        let last = poses[poses.len() - 1];
        poses.push(last * m);
    }
    poses
}

/// ATE: root mean square distance between the estimated and true positions after aligning the estimate
/// rigidly onto the truth. `None` when the lengths differ or there are fewer than 3 poses.
pub fn ate_rmse(est: &[Isometry3<f64>], gt: &[Isometry3<f64>]) -> Option<f64> {
    if est.len() != gt.len() || est.len() < 3 {
        return None;
    }
    let position = |p: &Isometry3<f64>| -> [f32; 3] { p.translation.vector.map(|v| v as f32).into() };
    let e: Vec<[f32; 3]> = est.iter().map(position).collect();
    let g: Vec<[f32; 3]> = gt.iter().map(position).collect();
    // A straight-line trajectory leaves the rotation about its line free: any solution is as good.
    let align = kabsch(&e, &g, None).unwrap_or_else(|_| Isometry3::identity());
    let sum: f64 =
        est.iter().zip(gt).map(|(p, q)| ((align * p).translation.vector - q.translation.vector).norm_squared()).sum();
    Some((sum / est.len() as f64).sqrt())
}

/// Relative pose error over consecutive scans: translation RMSE (metres) and mean rotation error (degrees)
/// of `(P_{i-1}^-1 P_i)_est` against the same motion of the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeError {
    /// RMSE of the per-step translation errors, metres.
    pub translation_rmse_m: f64,
    /// Mean per-step rotation error, degrees.
    pub rotation_mean_deg: f64,
    /// Steps compared.
    pub steps: usize,
}

/// RPE per step; `None` when the lengths differ or there is no step.
pub fn rpe(est: &[Isometry3<f64>], gt: &[Isometry3<f64>]) -> Option<RelativeError> {
    if est.len() != gt.len() || est.len() < 2 {
        return None;
    }
    let motion = |p: &[Isometry3<f64>], i: usize| p[i - 1].inverse() * p[i];
    let (mut t2, mut r) = (0.0, 0.0);
    for i in 1..est.len() {
        let (e, g) = (motion(est, i), motion(gt, i));
        t2 += super::rte(&e, &g).powi(2);
        r += super::rre_deg(&e, &g);
    }
    let steps = est.len() - 1;
    Some(RelativeError { translation_rmse_m: (t2 / steps as f64).sqrt(), rotation_mean_deg: r / steps as f64, steps })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use proptest::prelude::*;

    fn pose(yaw: f64, x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Vector3::new(x, y, z).into(), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
    }

    fn curve(n: usize) -> Vec<Isometry3<f64>> {
        chain(&(0..n).map(|i| pose(0.05 + 0.01 * i as f64, 0.3, 0.02 * i as f64, 0.01)).collect::<Vec<_>>())
    }

    #[test]
    fn chaining_the_true_motions_gives_the_true_poses() {
        let gt = curve(6);
        let motions: Vec<Isometry3<f64>> = (1..gt.len()).map(|i| gt[i - 1].inverse() * gt[i]).collect();
        let est = chain(&motions);
        assert!(est.iter().zip(&gt).all(|(a, b)| (a.to_homogeneous() - b.to_homogeneous()).abs().max() < 1e-12));
        assert!(ate_rmse(&est, &gt).expect("ate") < 1e-5);
        let r = rpe(&est, &gt).expect("rpe");
        assert!(r.translation_rmse_m < 1e-9 && r.steps == 6, "{r:?}");
    }

    #[test]
    fn a_constant_offset_in_every_position_is_a_known_ate() {
        let gt = curve(8);
        // Position noise of +-0.1 m alternating along z: the best rigid alignment cannot remove it.
        let est: Vec<Isometry3<f64>> = gt
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let mut q = *p;
                q.translation.z += if i % 2 == 0 { 0.1 } else { -0.1 };
                q
            })
            .collect();
        let ate = ate_rmse(&est, &gt).expect("ate");
        assert!((ate - 0.1).abs() < 0.02, "{ate}");
        assert!(rpe(&est, &gt).expect("rpe").translation_rmse_m > 0.15);
    }

    proptest! {
        /// ATE and RPE do not see a rigid change of the estimate's world frame.
        #[test]
        fn ate_and_rpe_ignore_a_rigid_change_of_frame(yaw in -3.0f64..3.0, x in -5.0f64..5.0, y in -5.0f64..5.0) {
            let gt = curve(7);
            let frame = pose(yaw, x, y, 0.5);
            let est: Vec<Isometry3<f64>> = gt.iter().map(|p| frame * p).collect();
            prop_assert!(ate_rmse(&est, &gt).expect("ate") < 1e-4);
            let r = rpe(&est, &gt).expect("rpe");
            prop_assert!(r.translation_rmse_m < 1e-9 && r.rotation_mean_deg < 1e-5);
        }
    }

    #[test]
    fn too_short_or_unequal_trajectories_have_no_ate() {
        assert_eq!(ate_rmse(&curve(1), &curve(1)), None);
        assert_eq!(ate_rmse(&curve(4), &curve(5)), None);
    }
}
