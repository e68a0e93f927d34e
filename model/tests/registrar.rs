//! The `Registrar` facade: deterministic output, and input checks that say what to change.

use burn::prelude::*;
use cofinet::synth::{PairSettings, make_pair};
use cofinet_model::registrar::{Registrar, RegistrarError, RegistrarSettings};
use cofinet_model::{CoFiNet, ModelConfig};

fn small_registrar() -> Registrar {
    let device = Device::flex();
    let mut settings = RegistrarSettings::indoor_3dmatch();
    settings.model = ModelConfig { first_feats_dim: 32, gnn_feats_dim: 64, final_feats_dim: 16, ..ModelConfig::default() };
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
        assert!(c.src < pair.src.len() && c.tgt < pair.tgt.len());
    }
    eprintln!("registrar: {} correspondences, {} points used, total {} ms", a.num_correspondences, a.points_used[0], a.timings.total_us / 1000);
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
    // NaN.
    let mut nan = pair.src.clone();
    nan[10][1] = f32::NAN;
    assert!(message(r.register(&nan, &pair.tgt).expect_err("NaN")).contains("non-finite"));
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
