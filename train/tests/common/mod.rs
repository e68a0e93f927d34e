//! Shared fixtures: one small synthetic pair and a tiny, fast configuration.

#![allow(dead_code)]

use cofinet_geometry::synth::{DepthCamera, PairSettings, make_pair};
use cofinet_train::config::TrainConfig;
use cofinet_train::data::TrainPair;

/// A deterministic small synthetic pair (64 x 48 depth camera, a few thousand points).
pub fn tiny_pair(seed: u64) -> TrainPair {
    let settings = PairSettings {
        camera: DepthCamera { width: 64, height: 48, ..DepthCamera::default() },
        ..PairSettings::default()
    };
    let p = make_pair(seed, &settings).expect("synthetic pair");
    TrainPair { name: format!("tiny-{seed}"), src: p.src, tgt: p.tgt, gt: p.gt }
}

/// The small network at a 6 cm voxel, no augmentation, few sampled pairs.
pub fn tiny_config() -> TrainConfig {
    TrainConfig {
        voxel: 0.06,
        max_points: 1500,
        corr_sel: 16,
        rotate: false,
        noise: 0.0,
        lr: 1e-3,
        steps_per_epoch: 10_000,
        ..TrainConfig::tiny()
    }
}
