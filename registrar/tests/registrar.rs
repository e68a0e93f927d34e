//! The `Registrar` facade: deterministic output, and input checks that say what to change.

use burn::prelude::*;
use cofinet_geometry::synth::{PairSettings, make_pair};
use cofinet_network::{CoFiNet, ModelConfig};
use cofinet_registrar::{Registrar, RegistrarError, RegistrarSettings};

fn small_registrar() -> Registrar {
    let device = Device::flex();
    let mut settings = RegistrarSettings::indoor_3dmatch();
    settings.model =
        ModelConfig { first_feats_dim: 32, gnn_feats_dim: 64, final_feats_dim: 16, ..ModelConfig::default() };
    settings.return_correspondences = true;
    let model = CoFiNet::new(&settings.model, 0, &device);
    Registrar::from_model(model, settings, &device)
}

#[test]
fn same_input_gives_the_same_output() {
    let pair = make_pair(3, &PairSettings::default()).expect("synthetic pair");
    let r = small_registrar();
    let a = r.register(&pair.src, &pair.tgt).expect("registration");
    let b = r.register(&pair.src, &pair.tgt).expect("registration");
    assert_eq!(a.transform, b.transform);
    assert_eq!(a.correspondences, b.correspondences);
    assert!(a.num_correspondences > 0);
    // Correspondence indices refer to the clouds as given.
    for c in a.correspondences.iter().flatten() {
        assert!((c.src as usize) < pair.src.len() && (c.tgt as usize) < pair.tgt.len());
    }
    eprintln!(
        "registrar: {} correspondences, {} points used, total {} ms",
        a.num_correspondences,
        a.points_used[0],
        a.timings.total / 1000
    );
}

fn message(e: RegistrarError) -> String {
    match e {
        RegistrarError::InvalidInput(m) => m,
        other => panic!("expected InvalidInput, got {other}"),
    }
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let r = small_registrar();
    let pair = make_pair(4, &PairSettings::default()).expect("synthetic pair");
    // Too few points.
    assert!(message(r.register(&pair.src[..2], &pair.tgt).expect_err("2 points")).contains("at least 3"));
    // NaN, refused when the settings keep invalid points.
    let mut nan = pair.src.clone();
    nan[10][1] = f32::NAN;
    let keep = Registrar::from_model(
        CoFiNet::new(&r.settings().model, 0, &Device::flex()),
        RegistrarSettings { drop_invalid: false, ..r.settings().clone() },
        &Device::flex(),
    );
    assert!(message(keep.register(&nan, &pair.tgt).expect_err("NaN")).contains("non-finite"));
    // Millimetres instead of metres.
    let mm: Vec<[f32; 3]> = pair.src.iter().map(|p| p.map(|v| v * 1000.0)).collect();
    assert!(message(r.register(&mm, &pair.tgt).expect_err("mm")).contains("millimetres"));
    // A tiny object at the indoor voxel size (a 15 cm bunny).
    let tiny: Vec<[f32; 3]> = pair.src.iter().map(|p| p.map(|v| v * 0.02)).collect();
    assert!(message(r.register(&pair.src, &tiny).expect_err("tiny")).contains("smaller voxel"));
    // All points identical.
    let same = vec![[1.0f32, 2.0, 3.0]; 100];
    assert!(r.register(&same, &pair.tgt).is_err());
}

/// Object scans (both clouds under 1 m) are scaled up to the scene size the network knows and the pose comes
/// back in the input's units: the same scan at twice the size gives the same rotation and twice the
/// translation (power-of-two factors keep every float identical after scaling). Without `object_span` they
/// are refused as too small.
#[test]
fn object_scans_are_scaled_up_and_the_pose_scaled_back() {
    let pair = make_pair(5, &PairSettings::default()).expect("synthetic pair");
    let shrink = |f: f32, p: &[[f32; 3]]| -> Vec<[f32; 3]> { p.iter().map(|q| q.map(|v| v * f)).collect() };
    let r = small_registrar();
    let a = r.register(&shrink(0.04, &pair.src), &shrink(0.04, &pair.tgt)).expect("object scan at 4 %");
    let b = r.register(&shrink(0.08, &pair.src), &shrink(0.08, &pair.tgt)).expect("object scan at 8 %");
    assert_eq!(a.transform.rotation, b.transform.rotation);
    for i in 0..3 {
        let (ta, tb) = (a.transform.translation.vector[i], b.transform.translation.vector[i]);
        assert!((tb - 2.0 * ta).abs() <= 1e-9 * (1.0 + tb.abs()), "translation {i}: {tb} vs 2 x {ta}");
    }
    assert!((b.inlier_rmse - 2.0 * a.inlier_rmse).abs() <= 1e-9 + 1e-6 * b.inlier_rmse);
    // Room-sized clouds are not rescaled: the translation of the full-size pair is in metres of the input.
    let full = r.register(&pair.src, &pair.tgt).expect("room");
    assert!(full.transform.to_homogeneous().iter().all(|v| v.is_finite()));
    // Without the object rule the same scans are refused.
    let device = Device::flex();
    let mut settings = r.settings().clone();
    settings.object_span = None;
    let strict = Registrar::from_model(CoFiNet::new(&settings.model, 0, &device), settings, &device);
    assert!(
        message(strict.register(&shrink(0.04, &pair.src), &shrink(0.04, &pair.tgt)).expect_err("tiny"))
            .contains("smaller voxel")
    );
}

/// LiDAR-sized scans (both over 30 m) are scaled so that a 0.3 m cell becomes one network voxel; clouds in
/// millimetres (thousands of "metres") are still refused.
#[test]
fn lidar_scans_are_scaled_to_the_outdoor_voxel() {
    let pair = make_pair(6, &PairSettings::default()).expect("synthetic pair");
    let grow = |f: f32, p: &[[f32; 3]]| -> Vec<[f32; 3]> { p.iter().map(|q| q.map(|v| v * f)).collect() };
    let r = small_registrar();
    let s = r.settings();
    let (src, tgt) = (grow(10.0, &pair.src), grow(10.0, &pair.tgt));
    let prepared = s.prepare(&src, &tgt).expect("lidar-sized pair");
    let want = s.voxel_size / 0.3;
    assert!((prepared.scale - want).abs() < 1e-6, "scale {} vs {want}", prepared.scale);
    // The kept points span the input's extent times the scale (up to a voxel).
    let (lo, hi) = cofinet_geometry::cloud::bounds(&prepared.src);
    let (lo_in, hi_in) = cofinet_geometry::cloud::bounds(&src);
    let (d, d_in) = ((hi[0] - lo[0]) as f64, (hi_in[0] - lo_in[0]) as f64);
    assert!((d / d_in - want as f64).abs() < 0.05 * want as f64, "extent {d} vs {d_in} x {want}");
    assert!(r.register(&src, &tgt).expect("registered").transform.to_homogeneous().iter().all(|v| v.is_finite()));
    // An outdoor request (lidar_always) scales whatever the extent; a plain room-sized pair is not scaled.
    assert_eq!(s.prepare(&pair.src, &pair.tgt).expect("room").scale, 1.0);
    let mut always = s.clone();
    always.lidar_always = true;
    assert!((always.prepare(&pair.src, &pair.tgt).expect("room as lidar").scale - want).abs() < 1e-6);
    // A room in millimetres is not taken for a LiDAR scan.
    let mm = grow(1000.0, &pair.src);
    assert!(message(r.register(&mm, &grow(1000.0, &pair.tgt)).expect_err("mm")).contains("millimetres"));
}

/// The shipped preset refines its estimator's pose by point-to-plane ICP: on a synthetic room pair the
/// shipped weights register, the refined pose is at least as close to the truth as the unrefined one, and
/// only the refined registration reports a refinement.
#[test]
fn icp_refines_the_estimated_pose_with_the_shipped_preset() {
    let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/cofinet-indoor-light.safetensors");
    let device = Device::flex();
    let refined = RegistrarSettings::indoor_light();
    assert!(refined.icp.is_some(), "indoor_light refines by default");
    let plain = RegistrarSettings { icp: None, ..refined.clone() };
    let pair = make_pair(2, &PairSettings::default()).expect("synthetic pair");
    let a = Registrar::new(plain, &weights, &device).expect("weights").register(&pair.src, &pair.tgt).expect("ransac");
    let b = Registrar::new(refined, &weights, &device)
        .expect("weights")
        .register(&pair.src, &pair.tgt)
        .expect("ransac + icp");
    let ((ra, ta), (rb, tb)) = (pose_error(&a.transform, &pair.gt), pose_error(&b.transform, &pair.gt));
    eprintln!("RANSAC {ra:.2} deg {ta:.3} m; + ICP {rb:.2} deg {tb:.3} m; {:?}", b.refinement);
    assert!(a.refinement.is_none());
    let r = b.refinement.expect("refined");
    assert!(r.iterations >= 1 && r.overlap > 0.3 && r.inlier_rmse < 0.1, "{r:?}");
    assert!(ra < 10.0 && ta < 0.3, "the shipped weights register this pair ({ra} deg, {ta} m)");
    assert!(rb <= ra + 0.2 && tb <= ta + 0.01 && rb < 2.0 && tb < 0.05, "ICP: {rb} deg {tb} m from {ra} deg {ta} m");
}

/// Non-finite points (an organised cloud's invalid pixels) are dropped by default and counted; the
/// correspondences still index the clouds as given, and never a dropped point.
#[test]
fn non_finite_points_are_dropped_and_counted() {
    let r = small_registrar();
    let pair = make_pair(6, &PairSettings::default()).expect("synthetic pair");
    let mut src = pair.src.clone();
    let bad = [0u32, 17, 400];
    for &i in &bad {
        src[i as usize] = [f32::NAN, 0.0, f32::INFINITY];
    }
    let reg = r.register(&src, &pair.tgt).expect("registration with dropped points");
    assert_eq!(reg.dropped, [3, 0]);
    for c in reg.correspondences.iter().flatten() {
        assert!((c.src as usize) < src.len() && !bad.contains(&c.src), "correspondence to dropped point {}", c.src);
    }
    // Without the bad points the same registration comes out (the kept points are the same).
    let clean: Vec<[f32; 3]> = src.iter().copied().filter(|p| p.iter().all(|v| v.is_finite())).collect();
    assert_eq!(r.register(&clean, &pair.tgt).expect("clean").transform, reg.transform);
}

/// The information matrix is symmetric, positive semi-definite, and its translation block counts the
/// overlapping points (three unit rows per point).
#[test]
fn the_information_matrix_counts_the_overlap() {
    let r = small_registrar();
    let pair = make_pair(7, &PairSettings::default()).expect("synthetic pair");
    let reg = r.register(&pair.src, &pair.tgt).expect("registration");
    let info = reg.information;
    assert!((info - info.transpose()).abs().max() < 1e-9 * info.abs().max().max(1.0));
    let n = info[(3, 3)];
    assert!(n > 0.0 && n == info[(4, 4)] && n == info[(5, 5)] && n.fract() == 0.0, "{info}");
    assert!(info.symmetric_eigenvalues().iter().all(|&e| e > -1e-6 * n), "{info}");
}

/// Rotation error (degrees) and translation error (metres) of `t` against `gt`.
fn pose_error(t: &nalgebra::Isometry3<f64>, gt: &nalgebra::Isometry3<f64>) -> (f64, f64) {
    use cofinet_geometry::cloud::se3::{rotation_angle_deg_of, rotation_matrix};
    let d = t * gt.inverse();
    (rotation_angle_deg_of(&rotation_matrix(&d)), d.translation.vector.norm())
}

/// A guess close to the truth wins over the pose of an untrained matcher and is refined onto the truth;
/// a guess far from it loses to the shipped weights' pose. Either way the result says which it was.
#[test]
fn an_initial_guess_competes_with_the_matcher_on_overlap() {
    use cofinet_registrar::PoseSource;
    use nalgebra::{Isometry3, UnitQuaternion, Vector3};
    let pair = make_pair(4, &PairSettings::default()).expect("synthetic pair");
    let nudge = |deg: f64, metres: f64| {
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), deg.to_radians());
        Isometry3::from_parts(Vector3::new(metres, -metres, 0.0).into(), r) * pair.gt
    };
    // Untrained weights: the matcher's pose is noise, the guess (2 deg, 2.8 cm off) is refined by ICP.
    let untrained = small_registrar();
    let reg = untrained.register_from(&pair.src, &pair.tgt, &nudge(2.0, 0.02)).expect("registration");
    let (rre, rte) = pose_error(&reg.transform, &pair.gt);
    assert_eq!(reg.pose_source, PoseSource::Guess, "RRE {rre} deg, RTE {rte} m");
    assert!(reg.refinement.is_some_and(|r| r.iterations >= 1), "{:?}", reg.refinement);
    assert!(rre < 1.0 && rte < 0.02, "refined guess off by {rre:.2} deg, {rte:.3} m");
    // The same without a guess: the learned matcher's pose (the only source of this preset), marked as such.
    assert_eq!(untrained.register(&pair.src, &pair.tgt).expect("registration").pose_source, PoseSource::Learned);
    // Shipped weights and a guess 60 degrees off: an estimated pose wins and is right.
    let weights = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/cofinet-indoor-light.safetensors");
    let trained = Registrar::new(RegistrarSettings::indoor_light(), &weights, &Device::flex()).expect("weights");
    let reg = trained.register_from(&pair.src, &pair.tgt, &nudge(60.0, 0.5)).expect("registration");
    let (rre, rte) = pose_error(&reg.transform, &pair.gt);
    assert_ne!(reg.pose_source, PoseSource::Guess, "RRE {rre} deg, RTE {rte} m");
    assert!(rre < 2.0 && rte < 0.05, "estimated pose off by {rre:.2} deg, {rte:.3} m");
}

/// Geometric correspondences register a pair the untrained network cannot: with learned matches alone the
/// pose is wrong; with FPFH matches it is right, and with both the geometric candidate wins on evidence and
/// says so.
#[test]
fn geometric_matches_register_where_the_learned_ones_fail() {
    use cofinet_registrar::{MatchSource, PoseSource};
    let pair = make_pair(3, &PairSettings::default()).expect("synthetic pair");
    let untrained = small_registrar();
    let with = |matches: MatchSource| {
        let base = untrained.settings().clone();
        let settings =
            RegistrarSettings { matches, estimator: base.clique_estimator(), icp: Some(base.default_icp()), ..base };
        let r = Registrar::from_model(CoFiNet::new(&settings.model, 0, &Device::flex()), settings, &Device::flex());
        r.register(&pair.src, &pair.tgt).expect("registration")
    };
    let learned = with(MatchSource::Learned);
    let (rre, _) = pose_error(&learned.transform, &pair.gt);
    assert!(rre > 10.0, "an untrained network should not register this pair ({rre} deg)");
    assert!(!learned.confident(), "{:?}", learned.verdict);
    assert_eq!(learned.support.geometric_agrees, None, "one source: no agreement to check");
    for matches in [MatchSource::Geometric, MatchSource::Both] {
        let reg = with(matches);
        let (rre, rte) = pose_error(&reg.transform, &pair.gt);
        assert!(rre < 2.0 && rte < 0.05, "{matches:?}: {rre} deg, {rte} m");
        assert_eq!(reg.pose_source, PoseSource::Geometric, "{matches:?}");
        assert!(reg.geometric_matches > 100 && reg.support.clique.is_some_and(|c| c >= 3), "{:?}", reg.support);
        let agrees = (matches == MatchSource::Both).then_some(true);
        assert_eq!(reg.support.geometric_agrees, agrees, "{matches:?}: the geometric candidate is the pose");
    }
}

/// With both sources, a pose the geometric correspondences' own candidate does not reach is not confident
/// under a rule that asks for their agreement: the untrained network's learned matches are replaced by ones
/// that all agree with a wrong motion, so the learned candidate (far more agreeing correspondences) wins on
/// evidence against the geometric one, which still finds the true pose.
#[test]
fn a_pose_the_geometric_candidate_does_not_reach_is_not_confirmed() {
    use cofinet_registrar::{ConfidenceRule, MatchSource, PoseSource};
    let pair = make_pair(3, &PairSettings::default()).expect("synthetic pair");
    let base = small_registrar().settings().clone();
    let settings = RegistrarSettings {
        matches: MatchSource::Both,
        estimator: base.clique_estimator(),
        icp: None,
        confidence: ConfidenceRule { require_geometric_agreement: true, ..ConfidenceRule::INDOOR_LIGHT },
        ..base
    };
    let r = Registrar::from_model(CoFiNet::new(&settings.model, 0, &Device::flex()), settings, &Device::flex());
    let prepared = r.prepare(&pair.src, &pair.tgt).expect("prepare");
    let mut matches = r.run_network(&prepared).expect("network");
    // Every learned correspondence pairs a source point with a target point within a voxel of it under
    // a motion 0.4 m away from the truth (the floor and the walls along it still meet under it).
    let wrong = pair.gt * nalgebra::Isometry3::translation(0.4, 0.0, 0.0);
    let tree = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&prepared.tgt).expect("tree");
    let close = r.settings().voxel_size.powi(2);
    let (mut src, mut tgt) = (Vec::new(), Vec::new());
    for (i, p) in prepared.src.iter().enumerate() {
        let q = cofinet_geometry::cloud::se3::apply(&wrong, *p);
        let nearest = tree.query(&q).nearest_one::<kiddo::SquaredEuclidean<f32>>().execute();
        if nearest.distance <= close {
            src.push(i);
            tgt.push(nearest.item as usize);
        }
    }
    assert!(src.len() > 200, "the wrong motion keeps {} source points on the target", src.len());
    let fine = &mut matches.fine;
    fine.conf = vec![1.0; src.len()];
    fine.slots = vec![[0, 0]; src.len()];
    (fine.src, fine.tgt) = (src, tgt);
    let reg = r.estimate_pose(&prepared, &matches).expect("pose");
    assert_eq!(reg.pose_source, PoseSource::Learned, "{:?}", reg.support);
    assert_eq!(reg.support.geometric_agrees, Some(false), "{:?}", reg.support);
    assert!(!reg.confident(), "{:?}", reg.verdict);
    assert!(reg.verdict.doubt().map(ToString::to_string).unwrap_or_default().contains("another pose"));
}

/// Turning refinement off does not make a pose confident: the overlap the rule checks is measured whether
/// ICP ran or not (a rule asking for an overlap no pose of this pair reaches flags nothing, ICP or not), and
/// an untrained network's unrefined RANSAC pose is not confident under the shipped rule.
#[test]
fn a_pose_without_icp_is_still_checked_for_overlap() {
    use cofinet_registrar::{ConfidenceRule, MatchSource};
    let pair = make_pair(8, &PairSettings::default()).expect("synthetic pair");
    let base = small_registrar().settings().clone();
    let demanding = ConfidenceRule {
        min_inliers: 0,
        min_inlier_fraction: 0.0,
        min_clique: 0,
        min_overlap: 0.99,
        require_geometric_agreement: false,
    };
    for (icp, confidence) in
        [(None, demanding), (Some(base.default_icp()), demanding), (None, ConfidenceRule::INDOOR_LIGHT)]
    {
        let settings = RegistrarSettings {
            matches: MatchSource::Learned,
            estimator: base.ransac_estimator(),
            icp: icp.clone(),
            confidence,
            ..base.clone()
        };
        let r = Registrar::from_model(CoFiNet::new(&settings.model, 0, &Device::flex()), settings, &Device::flex());
        let reg = r.register(&pair.src, &pair.tgt).expect("registration");
        assert_eq!(reg.refinement.is_some(), icp.is_some());
        // The overlap, measured here from the returned pose, is what the rule saw.
        let prepared = r.prepare(&pair.src, &pair.tgt).expect("prepare");
        let moved = cofinet_geometry::cloud::se3::apply_all(&reg.transform, &prepared.src);
        let tree = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&prepared.tgt).expect("tree");
        let d2 = base.voxel_size * base.voxel_size;
        let near = moved
            .iter()
            .filter(|p| tree.query(p).nearest_one::<kiddo::SquaredEuclidean<f32>>().execute().distance <= d2)
            .count();
        let overlap = near as f64 / prepared.src.len() as f64;
        assert!((reg.support.overlap - overlap).abs() < 0.02, "{} vs {overlap}", reg.support.overlap);
        assert!(!reg.confident(), "ICP {:?}, {confidence:?}: {:?}", icp.is_some(), reg.support);
    }
}
