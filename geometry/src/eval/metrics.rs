//! Per-pair metrics as defined by the 3DMatch benchmark and the CoFiNet scripts.

use nalgebra::{Isometry3, Matrix6, Point3, Vector6};

use crate::cloud::se3::{rotation_angle_deg, rotation_matrix};

/// Inlier distance for IR (3DMatch: 10 cm).
pub const INLIER_DISTANCE: f64 = 0.1;
/// IR threshold `tau2` for FMR (3DMatch: 5 %).
pub const INLIER_RATIO_THRESHOLD: f64 = 0.05;
/// RMSE threshold for a successful registration (3DMatch: 0.2 m).
pub const RMSE_THRESHOLD: f64 = 0.2;

/// Fraction of correspondences with `|T_gt src - tgt| < threshold` (metres).
///
/// Returns 0 for empty input. Pairs are taken from both slices in lock-step;
/// if the lengths differ the extra entries are ignored and the ratio is over
/// the shorter length. Non-finite points never count as inliers.
pub fn inlier_ratio(src_corr: &[[f32; 3]], tgt_corr: &[[f32; 3]], gt: &Isometry3<f64>, threshold: f64) -> f64 {
    let n = src_corr.len().min(tgt_corr.len());
    if n == 0 {
        return 0.0;
    }
    let inliers = src_corr.iter().zip(tgt_corr).filter(|(s, q)| (gt * p64(**s) - p64(**q)).norm() < threshold).count();
    inliers as f64 / n as f64
}

/// Fraction of pairs whose inlier ratio exceeds `tau2` (0 for an empty list).
pub fn feature_matching_recall(inlier_ratios: &[f64], tau2: f64) -> f64 {
    if inlier_ratios.is_empty() {
        return 0.0;
    }
    inlier_ratios.iter().filter(|&&ir| ir > tau2).count() as f64 / inlier_ratios.len() as f64
}

/// The 3DMatch transformation error `p = xi^T Sigma xi / Sigma[0][0]` (a squared RMSE, m^2).
///
/// `E = inv(T_gt) * T_est`; `xi = [t_E; q_E.xyz]` with `q_E` the unit quaternion
/// of `R_E` taken with `w >= 0` (as `transforms3d.quaternions.mat2quat`);
/// `info` is the 6x6 information matrix of `gt.info`. NaN if `Sigma[0][0]` is not positive.
pub fn transformation_error_3dmatch(est: &Isometry3<f64>, gt: &Isometry3<f64>, info: &Matrix6<f64>) -> f64 {
    if info[(0, 0)].is_nan() || info[(0, 0)] <= 0.0 {
        return f64::NAN;
    }
    let e = gt.inverse() * est;
    let (t, q) = (e.translation.vector, e.rotation);
    let sign = if q.w < 0.0 { -1.0 } else { 1.0 };
    let xi = Vector6::new(t.x, t.y, t.z, sign * q.i, sign * q.j, sign * q.k);
    (xi.transpose() * info * xi)[(0, 0)] / info[(0, 0)]
}

/// 3DMatch RMSE approximation in metres: `sqrt(p)` of [`transformation_error_3dmatch`].
pub fn rmse_3dmatch(est: &Isometry3<f64>, gt: &Isometry3<f64>, info: &Matrix6<f64>) -> f64 {
    transformation_error_3dmatch(est, gt, info).max(0.0).sqrt()
}

/// Benchmark success: `rmse <= threshold` (the 3DMatch protocol, threshold 0.2 m;
/// the reference scripts test `p <= 0.2**2`, i.e. inclusive).
///
/// Note: the CoFiNet/Predator `evaluate_registration(..., err2=0.2)` compares the
/// *squared* `p` against 0.2 (rmse <= ~0.447 m); see [`registration_success_cofinet_script`].
pub fn registration_success(est: &Isometry3<f64>, gt: &Isometry3<f64>, info: &Matrix6<f64>, threshold: f64) -> bool {
    rmse_3dmatch(est, gt, info) <= threshold
}

/// Success exactly as the CoFiNet benchmark script is written: `p <= threshold`
/// with `p` the squared error of [`transformation_error_3dmatch`] (threshold 0.2).
pub fn registration_success_cofinet_script(
    est: &Isometry3<f64>,
    gt: &Isometry3<f64>,
    info: &Matrix6<f64>,
    threshold: f64,
) -> bool {
    transformation_error_3dmatch(est, gt, info) <= threshold
}

/// Fallback RMSE without an information matrix: RMS of `|T_est p - T_gt p|`
/// over `points` (typically the source cloud); 0 for no points.
pub fn rmse_on_points(est: &Isometry3<f64>, gt: &Isometry3<f64>, points: &[[f32; 3]]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let sse: f64 = points.iter().map(|&p| (est * p64(p) - gt * p64(p)).norm_squared()).sum();
    (sse / points.len() as f64).sqrt()
}

/// Relative rotation error in degrees: `acos(clamp((tr(R_est^T R_gt) - 1) / 2))`.
pub fn rre_deg(est: &Isometry3<f64>, gt: &Isometry3<f64>) -> f64 {
    rotation_angle_deg(&rotation_matrix(est), &rotation_matrix(gt))
}

/// Relative translation error in metres: `|t_est - t_gt|`.
pub fn rte(est: &Isometry3<f64>, gt: &Isometry3<f64>) -> f64 {
    (est.translation.vector - gt.translation.vector).norm()
}

/// f32 point to f64.
fn p64(p: [f32; 3]) -> Point3<f64> {
    Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::{from_axis_angle, from_rotation_translation};
    use nalgebra::Vector3;

    #[test]
    fn identity_has_zero_errors() {
        let i = Isometry3::identity();
        let info = Matrix6::identity() * 3.0;
        assert_eq!(rmse_3dmatch(&i, &i, &info), 0.0);
        assert_eq!(rre_deg(&i, &i), 0.0);
        assert_eq!(rte(&i, &i), 0.0);
        assert_eq!(rmse_on_points(&i, &i, &[[1.0, 2.0, 3.0]]), 0.0);
        assert!(registration_success(&i, &i, &info, RMSE_THRESHOLD));
    }

    #[test]
    fn ten_cm_translation_rmse() {
        let est = Isometry3::translation(0.1, 0.0, 0.0);
        let info = Matrix6::identity() * 7.5;
        let gt = Isometry3::identity();
        assert!((rmse_3dmatch(&est, &gt, &info) - 0.1).abs() < 1e-12);
        assert!((transformation_error_3dmatch(&est, &gt, &info) - 0.01).abs() < 1e-12);
        assert!((rte(&est, &gt) - 0.1).abs() < 1e-12);
        assert!((rmse_on_points(&est, &gt, &[[0.0; 3], [5.0, -1.0, 2.0]]) - 0.1).abs() < 1e-7);
        // 0.3 m: fails the 0.2 m protocol, passes the script's p = 0.09 <= 0.2.
        let far = Isometry3::translation(0.0, 0.3, 0.0);
        assert!(!registration_success(&far, &gt, &info, 0.2));
        assert!(registration_success_cofinet_script(&far, &gt, &info, 0.2));
        assert!(transformation_error_3dmatch(&est, &gt, &Matrix6::zeros()).is_nan());
    }

    #[test]
    fn rotation_error_uses_positive_w_quaternion() {
        // 90 degrees about z: q = (cos 45, 0, 0, sin 45); xi = [0,0,0, 0,0,sin 45].
        let rz =
            from_rotation_translation(&from_axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2), &Vector3::zeros());
        let gt = Isometry3::identity();
        assert!((rre_deg(&rz, &gt) - 90.0).abs() < 1e-9);
        let p = transformation_error_3dmatch(&rz, &gt, &Matrix6::identity());
        assert!((p - 0.5).abs() < 1e-12);
        // Off-diagonal translation-rotation coupling picks up the sign of q_z (+).
        let mut info = Matrix6::identity();
        info[(2, 5)] = 1.0;
        info[(5, 2)] = 1.0;
        let est = Isometry3::translation(0.0, 0.0, 0.1) * rz;
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let expect = 0.01 + s * s + 2.0 * 0.1 * s;
        assert!((transformation_error_3dmatch(&est, &gt, &info) - expect).abs() < 1e-12);
        // A 270-degree turn is -90: w >= 0 flips the vector part to -sin 45.
        let r270 =
            from_rotation_translation(&from_axis_angle(&Vector3::z(), 1.5 * std::f64::consts::PI), &Vector3::zeros());
        let est = Isometry3::translation(0.0, 0.0, 0.1) * r270;
        let expect = 0.01 + s * s - 2.0 * 0.1 * s;
        assert!((transformation_error_3dmatch(&est, &gt, &info) - expect).abs() < 1e-12);
    }

    #[test]
    fn inlier_ratio_on_crafted_set() {
        let gt = Isometry3::translation(1.0, 0.0, 0.0);
        let src: Vec<[f32; 3]> = (0..10).map(|i| [i as f32, 0.0, 0.0]).collect();
        // First three map within 5 cm; the rest are 0.5 m off.
        let tgt: Vec<[f32; 3]> = src
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let off = if i < 3 { 0.05 } else { 0.5 };
                [p[0] + 1.0, p[1] + off, p[2]]
            })
            .collect();
        assert!((inlier_ratio(&src, &tgt, &gt, INLIER_DISTANCE) - 0.3).abs() < 1e-12);
        assert_eq!(inlier_ratio(&[], &[], &gt, INLIER_DISTANCE), 0.0);
    }

    #[test]
    fn fmr_on_a_list() {
        let irs = [0.01, 0.05, 0.06, 0.5, 0.0];
        assert!((feature_matching_recall(&irs, INLIER_RATIO_THRESHOLD) - 0.4).abs() < 1e-12);
        assert_eq!(feature_matching_recall(&[], INLIER_RATIO_THRESHOLD), 0.0);
    }
}
