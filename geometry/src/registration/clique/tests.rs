//! The clique estimator on synthetic correspondences.

use super::*;
use crate::eval::metrics::{rre_deg, rte};
use proptest::prelude::*;
use rand::RngExt;

/// `n` correspondences of which `inliers` map through a random pose with noise of about `noise` metres; the
/// rest are uniform in a 3 m box.
fn scene(n: usize, inliers: usize, noise: f32, seed: u64) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Isometry3<f64>) {
    crate::registration::test_scenes::scene(n, inliers, seed, |rng| rng.random_range(-noise..noise))
}

fn errors(t: &Isometry3<f64>, gt: &Isometry3<f64>) -> (f64, f64) {
    (rre_deg(t, gt), rte(t, gt))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// 95 % outliers: 100 inliers among 2,000 correspondences, any pose.
    #[test]
    fn recovers_a_known_pose_with_95_percent_outliers(seed in 0u64..1_000_000) {
        let (src, tgt, gt) = scene(2000, 100, 0.01, seed);
        let r = clique_pose(&src, &tgt, &CliqueSettings::with_noise_bound(0.05)).expect("pose");
        let (rot, t) = errors(&r.transform, &gt);
        prop_assert!(rot < 1.0 && t < 0.02, "rot {} deg, t {} m", rot, t);
        // Inliers: the true ones (all within 0.05 m) and at most a few outliers by chance.
        prop_assert!(r.inliers.iter().filter(|&&i| i < 100).count() >= 95, "{:?}", r.inliers.len());
        prop_assert!(r.inliers.len() <= 110);
        prop_assert!(r.clique >= 50, "clique {}", r.clique);
    }
}

/// 99 % outliers at 10,000 correspondences, where RANSAC's expected sample count is in the millions.
#[test]
fn recovers_a_pose_from_one_percent_inliers() {
    let (src, tgt, gt) = scene(10_000, 100, 0.01, 7);
    let r = clique_pose(&src, &tgt, &CliqueSettings::with_noise_bound(0.05)).expect("pose");
    let (rot, t) = errors(&r.transform, &gt);
    assert!(rot < 1.0 && t < 0.02, "rot {rot} deg, t {t} m");
}

/// More correspondences than the graph holds: the graph takes an even subset (its edges bounded), the pose
/// is still found, and its inliers are counted over all of them.
#[test]
fn more_correspondences_than_the_graph_holds_are_thinned_for_it_only() {
    let n = MAX_GRAPH_NODES + MAX_GRAPH_NODES / 2;
    let (src, tgt, gt) = scene(n, n / 10, 0.01, 11);
    let r = clique_pose(&src, &tgt, &CliqueSettings::with_noise_bound(0.05)).expect("pose");
    let (rot, t) = errors(&r.transform, &gt);
    assert!(rot < 1.0 && t < 0.02, "rot {rot} deg, t {t} m");
    assert!(r.edges <= MAX_GRAPH_NODES * (MAX_GRAPH_NODES - 1) / 2);
    assert!(r.clique <= MAX_GRAPH_NODES);
    let true_inliers = r.inliers.iter().filter(|&&i| i < n / 10).count();
    assert!(true_inliers > 9 * n / 100, "{true_inliers} of {} true inliers found over all", n / 10);
}

/// Collinear correspondences determine no rotation about their line: refused, not a made-up pose.
#[test]
fn refuses_a_collinear_set() {
    let src: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
    let tgt: Vec<[f32; 3]> = src.iter().map(|p| [p[0] + 0.5, 1.0, 2.0]).collect();
    assert_eq!(clique_pose(&src, &tgt, &CliqueSettings::default()), Err(RegistrationError::Degenerate));
}

#[test]
fn refuses_bad_input() {
    let (src, tgt, _) = scene(50, 20, 0.01, 1);
    let s = CliqueSettings::default();
    assert!(matches!(clique_pose(&src[..2], &tgt[..2], &s), Err(RegistrationError::TooFewCorrespondences { .. })));
    assert!(matches!(clique_pose(&src, &tgt[..10], &s), Err(RegistrationError::LengthMismatch { .. })));
    let mut nan = src.clone();
    nan[3][1] = f32::NAN;
    assert_eq!(clique_pose(&nan, &tgt, &s), Err(RegistrationError::NonFinite));
    let bad = CliqueSettings { noise_bound: 0.0, ..s.clone() };
    assert!(matches!(clique_pose(&src, &tgt, &bad), Err(RegistrationError::InvalidSettings(_))));
    // No three consistent correspondences: no hypothesis.
    let scattered: Vec<[f32; 3]> =
        (0..20).map(|i| [(i * i) as f32, (i * 7 % 5) as f32 * 3.0, i as f32 * 11.0]).collect();
    let other: Vec<[f32; 3]> = (0..20).map(|i| [i as f32 * 13.0, (i * i * i) as f32, (i % 3) as f32 * 17.0]).collect();
    let tight = CliqueSettings::with_noise_bound(1e-4);
    assert_eq!(clique_pose(&scattered, &other, &tight), Err(RegistrationError::NoValidHypothesis));
}

#[test]
fn deterministic_and_independent_of_the_thread_count() -> Result<(), Box<dyn std::error::Error>> {
    let (src, tgt, _) = scene(3000, 200, 0.01, 3);
    let s = CliqueSettings::with_noise_bound(0.05);
    let many = clique_pose(&src, &tgt, &s)?;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?.install(|| clique_pose(&src, &tgt, &s))?;
    assert_eq!(many, one);
    assert_eq!(many, clique_pose(&src, &tgt, &s)?);
    Ok(())
}

/// The alternatives are distinct poses: two rigid motions in one set (two objects), each found.
#[test]
fn alternatives_hold_a_second_motion() {
    let (mut src, mut tgt, gt) = scene(1000, 300, 0.005, 11);
    let (s2, t2, gt2) = scene(1000, 150, 0.005, 12);
    src.extend(&s2[..150]);
    tgt.extend(&t2[..150]);
    let r = clique_pose(&src, &tgt, &CliqueSettings { hypotheses: 3, ..CliqueSettings::with_noise_bound(0.03) })
        .expect("pose");
    let (rot, t) = errors(&r.transform, &gt);
    assert!(rot < 1.0 && t < 0.02, "best: rot {rot} deg, t {t} m");
    assert!(r.alternatives.iter().all(|h| !same_pose(&h.transform, &r.transform, 0.03)), "distinct from the best");
    assert!(
        r.alternatives.iter().any(|h| {
            let (rot, t) = errors(&h.transform, &gt2);
            rot < 1.0 && t < 0.02
        }),
        "the second motion is among the alternatives"
    );
}

/// The pruning is what finds the pose: with a pair bound that keeps every edge (no correspondence pruned),
/// the scene of the 95 % outlier test is not recovered.
#[test]
fn without_pruning_the_outliers_win() {
    let (src, tgt, gt) = scene(2000, 100, 0.01, 5);
    let pruned = clique_pose(&src, &tgt, &CliqueSettings::with_noise_bound(0.05)).expect("pose");
    let (rot, t) = errors(&pruned.transform, &gt);
    assert!(rot < 1.0 && t < 0.02, "pruned: rot {rot} deg, t {t} m");
    let everything = CliqueSettings { pair_bound: 1e9, ..CliqueSettings::with_noise_bound(0.05) };
    let unpruned = clique_pose(&src, &tgt, &everything).expect("pose");
    assert_eq!(unpruned.clique, 2000, "every correspondence in one clique");
    let (rot, t) = errors(&unpruned.transform, &gt);
    assert!(rot > 10.0 || t > 0.3, "unpruned: rot {rot} deg, t {t} m");
}
