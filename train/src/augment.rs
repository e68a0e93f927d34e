//! Input preparation of a training pair: voxelise, cap the point count, random rotation, noise.

use crate::config::{NoiseKind, TrainConfig};
use crate::data::TrainPair;
use cofinet_geometry::cloud::grid_subsample;
use cofinet_geometry::cloud::se3::{apply_all, from_rotation_translation, random_rotation};
use nalgebra::{Isometry3, Vector3};
use rand::RngExt;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A random subset of at most `max` points (order kept).
pub fn cap(points: Vec<[f32; 3]>, max: usize, rng: &mut ChaCha8Rng) -> Vec<[f32; 3]> {
    if points.len() <= max {
        return points;
    }
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.shuffle(rng);
    idx.truncate(max);
    idx.sort_unstable();
    idx.into_iter().map(|i| points[i]).collect()
}

/// Adds per-coordinate noise of amplitude `noise`.
fn jitter(points: &mut [[f32; 3]], noise: f32, kind: NoiseKind, rng: &mut ChaCha8Rng) {
    if noise <= 0.0 {
        return;
    }
    match kind {
        NoiseKind::Gaussian => {
            let Ok(normal) = Normal::new(0.0f32, noise) else { return };
            points.iter_mut().flatten().for_each(|v| *v += normal.sample(rng));
        }
        NoiseKind::Uniform => points.iter_mut().flatten().for_each(|v| *v += (rng.random::<f32>() - 0.5) * noise),
    }
}

/// Voxelises both clouds at the training voxel, caps them, then (if enabled) rotates one of them at random
/// (the reference picks src or tgt with probability 1/2 and updates gt) and adds noise. Keeps tgt = gt * src.
pub fn prepare_pair(pair: &TrainPair, cfg: &TrainConfig, rng: &mut ChaCha8Rng) -> TrainPair {
    // Step 1: voxelise and cap.
    let mut src = cap(grid_subsample(&pair.src, cfg.voxel), cfg.max_points, rng);
    let mut tgt = cap(grid_subsample(&pair.tgt, cfg.voxel), cfg.max_points, rng);
    let mut gt: Isometry3<f64> = pair.gt;
    // Step 2: random rotation of one cloud.
    if cfg.rotate {
        let rot = from_rotation_translation(&random_rotation(rng), &Vector3::zeros());
        if rng.random::<f64>() > 0.5 {
            src = apply_all(&rot, &src);
            gt *= rot.inverse();
        } else {
            tgt = apply_all(&rot, &tgt);
            gt = rot * gt;
        }
    }
    // Step 3: noise.
    jitter(&mut src, cfg.noise, cfg.noise_kind, rng);
    jitter(&mut tgt, cfg.noise, cfg.noise_kind, rng);
    TrainPair { name: pair.name.clone(), src, tgt, gt }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cofinet_geometry::cloud::se3::apply;
    use rand::SeedableRng;

    #[test]
    fn augmentation_keeps_the_ground_truth_consistent() {
        let src: Vec<[f32; 3]> =
            (0..400).map(|i| [(i % 20) as f32 * 0.1, (i / 20) as f32 * 0.1, 0.3 * ((i % 7) as f32)]).collect();
        let gt = Isometry3::translation(0.3, 0.0, 0.0);
        let tgt = apply_all(&gt, &src);
        let pair = TrainPair { name: "t".into(), src, tgt, gt };
        let cfg = TrainConfig { voxel: 0.01, noise: 0.0, max_points: 100_000, ..TrainConfig::default() };
        for seed in 0..4 {
            let out = prepare_pair(&pair, &cfg, &mut ChaCha8Rng::seed_from_u64(seed));
            // Every src point lands on a tgt point.
            let err = out.src.iter().map(|s| {
                let m = apply(&out.gt, *s);
                out.tgt
                    .iter()
                    .map(|t| (0..3).map(|a| (m[a] - t[a]).powi(2)).sum::<f32>())
                    .fold(f32::INFINITY, f32::min)
                    .sqrt()
            });
            assert!(err.fold(0.0f32, f32::max) < 1e-4);
        }
    }
}
