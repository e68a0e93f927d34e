//! RANSAC tests on synthetic correspondences.

use super::*;
use crate::eval::metrics::{rre_deg, rte};
use rand::Rng;

/// Synthetic correspondences: `inlier_fraction` of them map through the ground
/// truth with ~1 cm Gaussian noise, the rest are uniform in a 3 m box.
fn scene(n: usize, inlier_fraction: f64, seed: u64) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Isometry3<f64>) {
    let inliers = (inlier_fraction * n as f64).ceil() as usize;
    crate::registration::test_scenes::scene(n, inliers, seed, |rng| 0.01 * gaussian(rng))
}

/// Standard normal sample (Box-Muller).
fn gaussian<R: Rng>(rng: &mut R) -> f32 {
    let u1 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

#[test]
fn recovers_pose_with_90_percent_outliers() {
    let (src, tgt, gt) = scene(5000, 0.1, 1);
    let r = ransac(&src, &tgt, &RansacSettings::default()).expect("ransac");
    let (rot_err, t_err) = (rre_deg(&r.transform, &gt), rte(&r.transform, &gt));
    assert!(rot_err < 1.0 && t_err < 0.02, "rot {rot_err} deg, t {t_err} m");
    assert!(r.inlier_count >= 450 && r.inlier_count == r.inliers.len(), "{}", r.inlier_count);
    assert!((r.inlier_fraction - r.inlier_count as f64 / 5000.0).abs() < 1e-12);
    assert!(r.inlier_rmse > 0.0 && r.inlier_rmse < 0.05);
}

#[test]
fn same_seed_same_result() {
    let (src, tgt, _) = scene(2000, 0.2, 2);
    let s = RansacSettings { max_iterations: 3000, ..RansacSettings::default() };
    assert_eq!(ransac(&src, &tgt, &s), ransac(&src, &tgt, &s));
}

#[test]
fn thread_count_does_not_change_result() -> Result<(), Box<dyn std::error::Error>> {
    let (src, tgt, _) = scene(2000, 0.2, 3);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    for s in [
        RansacSettings { max_iterations: 3000, ..RansacSettings::open3d_benchmark() },
        RansacSettings { batch: 64, ..RansacSettings::default() },
    ] {
        let single = pool.install(|| ransac(&src, &tgt, &s))?;
        assert_eq!(single, ransac(&src, &tgt, &s)?);
    }
    Ok(())
}

#[test]
fn open3d_preset_runs_every_iteration() {
    let (src, tgt, gt) = scene(500, 0.5, 4);
    let r = ransac(&src, &tgt, &RansacSettings::open3d_benchmark()).expect("ransac");
    assert_eq!(r.iterations, 50_000);
    assert!(rre_deg(&r.transform, &gt) < 2.0);
}

#[test]
fn early_exit_in_the_easy_case() {
    let (src, tgt, _) = scene(5000, 0.5, 5);
    let r = ransac(&src, &tgt, &RansacSettings::default()).expect("ransac");
    assert!(r.iterations <= 512, "{}", r.iterations);
    assert!(r.inlier_count >= 2400);
}

#[test]
fn kitti_preset_uses_four_point_samples() {
    let (src, tgt, gt) = scene(1000, 0.3, 6);
    let r = ransac(&src, &tgt, &RansacSettings::kitti()).expect("ransac");
    assert!(rre_deg(&r.transform, &gt) < 2.0);
}

#[test]
fn rejects_bad_input() {
    use RegistrationError as E;
    let (src, tgt, _) = scene(10, 1.0, 7);
    let d = RansacSettings::default();
    assert!(matches!(ransac(&src[..2], &tgt[..2], &d), Err(E::TooFewCorrespondences { .. })));
    assert!(matches!(ransac(&src, &tgt[..9], &d), Err(E::LengthMismatch { .. })));
    let mut nan = src.clone();
    nan[3][1] = f32::NAN;
    assert!(matches!(ransac(&nan, &tgt, &d), Err(E::NonFinite)));
    for s in [
        RansacSettings { sample_size: 2, ..d.clone() },
        RansacSettings { max_correspondence_distance: f64::NAN, ..d.clone() },
        RansacSettings { confidence: 1.5, ..d.clone() },
        RansacSettings { batch: 0, ..d.clone() },
        RansacSettings { edge_length_ratio: Some(2.0), ..d.clone() },
    ] {
        assert!(matches!(ransac(&src, &tgt, &s), Err(E::InvalidSettings(_))));
    }
    // Coincident points: every hypothesis is degenerate.
    let same = vec![[1.0f32; 3]; 10];
    let s = RansacSettings { max_iterations: 100, ..d };
    assert_eq!(ransac(&same, &same, &s), Err(E::NoValidHypothesis));
}

#[test]
fn candidate_order_is_count_then_sse_then_index() {
    let c = |index, count, sse| Candidate { index, count, sse, transform: Isometry3::identity() };
    assert!(c(5, 10, 1.0).better_than(&c(1, 9, 0.1)));
    assert!(c(5, 10, 0.5).better_than(&c(1, 10, 1.0)));
    assert!(c(1, 10, 0.5).better_than(&c(5, 10, 0.5)));
    assert!(!c(5, 10, 0.5).better_than(&c(1, 10, 0.5)));
}
