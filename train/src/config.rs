//! Training configuration (TOML, every field optional) with the reference's defaults scaled to the chosen
//! training voxel. Radii given in metres; `None` means "the reference value scaled by voxel / 0.025".

use crate::data::CropSettings;
use crate::error::TrainError;
use cofinet_geometry::cloud::PyramidSettings;
use cofinet_geometry::synth::PairSettings;
use cofinet_network::ModelConfig;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Network widths (the rest of [`ModelConfig`] follows the 3DMatch model and `voxel`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelSection {
    /// Width of the first encoder level (3DMatch: 128).
    pub first_feats_dim: usize,
    /// Coarse attention width b (256).
    pub gnn_feats_dim: usize,
    /// Dense descriptor width c (32).
    pub final_feats_dim: usize,
    /// Patch size k (64).
    pub patch_size: usize,
    /// Sinkhorn iterations of both solvers (100).
    pub sinkhorn_iters: usize,
}

impl Default for ModelSection {
    fn default() -> Self {
        let m = ModelConfig::default();
        Self {
            first_feats_dim: m.first_feats_dim,
            gnn_feats_dim: m.gnn_feats_dim,
            final_feats_dim: m.final_feats_dim,
            patch_size: m.patch_size,
            sinkhorn_iters: m.sinkhorn_iters,
        }
    }
}

/// Which optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerKind {
    /// Adam (reference: betas 0.9/0.99, eps 1e-8, L2 weight decay 1e-6).
    Adam,
    /// Plain SGD (tests).
    Sgd,
}

/// Noise model of the augmentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    /// N(0, noise^2) per coordinate.
    Gaussian,
    /// U(-noise/2, noise/2) per coordinate (what the reference's dataset code actually does).
    Uniform,
}

/// Kinds of pair sources (see `cofinet-weights train --help`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    /// Endless synthetic indoor rooms (cofinet_geometry::synth).
    Synthetic,
    /// The pairs of a folder with pairs.json (--data).
    Folder,
    /// Synthetic pairs interleaved with crops of the folder's scans (--data).
    Mixed,
    /// Two overlapping crops of each single scan of a pairs folder (--data), randomly moved.
    Crops,
    /// KITTI odometry (--data ROOT with sequences/ and poses/, --sequences): scans >= 10 m apart.
    Kitti,
    /// The reference's pair list (--info, e.g. configs/indoor/train_info.pkl) over its fragments under --data
    /// (e.g. data/indoor, holding train/<scene>/cloud_bin_K.pth), pairs with overlap >= 0.3, loaded one at a time.
    List,
    /// Fragment pairs of 3DMatch scenes (--data DIR with fragments/<scene>/cloud_bin_N.ply and .info.txt poses,
    /// --scenes), both directions of every pair overlapping more than 10 %.
    Fragments,
}

/// Where a run's pairs come from; stored in its checkpoints, so that a resume reads the same data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceSpec {
    /// The kind of source.
    pub kind: SourceKind,
    /// Its folder, as given on the command line.
    pub data: Option<std::path::PathBuf>,
    /// Pair kinds taken from a pairs.json (empty = all).
    pub kinds: Vec<String>,
    /// KITTI sequences.
    pub sequences: Vec<String>,
    /// Pair list of `list`.
    pub info: Option<std::path::PathBuf>,
    /// Scenes of `fragments` (each a substring of one scene folder's name).
    #[serde(default)]
    pub scenes: Vec<String>,
}

/// Everything a training run needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Network widths.
    pub model: ModelSection,
    /// Training voxel (= the pyramid's first_subsampling_dl) in metres. 3DMatch: 0.025; 0.05 fits 2 CPU cores.
    pub voxel: f32,
    /// At most this many points per cloud after voxelisation (random subset per step).
    pub max_points: usize,
    /// GT point-correspondence radius tau_p for the coarse weights (reference overlap_radius 0.0375 at 0.025).
    pub overlap_radius: Option<f32>,
    /// Fine GT radius for B~. Default: the paper's single tau_p (= overlap_radius); the reference code uses
    /// its `pos_margin` instead (0.1 m at 0.025, i.e. 4 voxels: set `fine_radius = 0.2` at a 0.05 voxel).
    pub fine_radius: Option<f32>,
    /// Coarse node pairs sampled per step for the fine loss (reference corr_sel 128).
    pub corr_sel: usize,
    /// Sample with replacement (numpy's default in the reference) or up to corr_sel without.
    pub corr_replace: bool,
    /// lambda in L = L_c + lambda L_f (paper: 1).
    pub lambda: f32,
    /// Optimiser.
    pub optimizer: OptimizerKind,
    /// Initial learning rate (reference 3e-4 train yaml, 1e-4 test yaml).
    pub lr: f64,
    /// Adam beta_1.
    pub beta1: f32,
    /// Adam beta_2 (reference 0.99).
    pub beta2: f32,
    /// Adam epsilon (torch 1e-8).
    pub epsilon: f32,
    /// L2 weight decay (reference 1e-6).
    pub weight_decay: f32,
    /// Exponential decay factor per epoch-equivalent (reference 0.95).
    pub lr_decay: f64,
    /// Steps per epoch-equivalent.
    pub steps_per_epoch: u64,
    /// Total steps.
    pub steps: u64,
    /// Checkpoint every N steps (0 = only at the end).
    pub checkpoint_every: u64,
    /// Validate every N steps (0 = never).
    pub validate_every: u64,
    /// Pairs used for validation: the first of the training source, or spread over `validate_scenes`.
    pub validate_pairs: usize,
    /// Scenes of a `fragments` source validated on instead of training pairs (never trained on: they must
    /// not be among the source's scenes).
    pub validate_scenes: Vec<String>,
    /// RANSAC iterations during validation (the benchmark uses 50k).
    pub validate_ransac_iters: usize,
    /// Random rotation augmentation.
    pub rotate: bool,
    /// Noise amplitude in metres (reference augment_noise 0.005).
    pub noise: f32,
    /// Noise model.
    pub noise_kind: NoiseKind,
    /// Seed of the model init, the data order and every random choice of a step.
    pub seed: u64,
    /// Crop pairs: distance of the two ball centres as a fraction of the crop radius, (min, max). The
    /// default (0.3, 0.8) gives overlaps of about 0.4-0.8; up to 1.3 reaches 3DLoMatch's 0.1-0.3.
    pub crop_offset: [f32; 2],
    /// Synthetic pairs: accepted overlap range (min, max) (3DMatch trains on > 0.3).
    pub synth_overlap: [f64; 2],
    /// Crop sources (`--source crops | mixed`): `None` crops the target cloud of every pair of the folder (what
    /// runs did before this field existed); `Some(names)` crops every distinct cloud of the folder except the
    /// named ones (file names without extension), which stay unseen for evaluation.
    pub crop_hold_out: Option<Vec<String>>,
    /// Where the pairs come from (`None` in configs written before it was stored).
    pub source: Option<SourceSpec>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            model: ModelSection::default(),
            voxel: 0.05,
            max_points: 6000,
            overlap_radius: None,
            fine_radius: None,
            corr_sel: 128,
            corr_replace: true,
            lambda: 1.0,
            optimizer: OptimizerKind::Adam,
            lr: 3e-4,
            beta1: 0.9,
            beta2: 0.99,
            epsilon: 1e-8,
            weight_decay: 1e-6,
            lr_decay: 0.95,
            steps_per_epoch: 500,
            steps: 2000,
            checkpoint_every: 100,
            validate_every: 200,
            validate_pairs: 4,
            validate_scenes: Vec::new(),
            validate_ransac_iters: 10_000,
            rotate: true,
            noise: 0.005,
            noise_kind: NoiseKind::Gaussian,
            seed: 0,
            crop_offset: {
                let o = CropSettings::default().offset;
                [o.0, o.1]
            },
            synth_overlap: {
                let o = PairSettings::default().overlap_range;
                [o.0, o.1]
            },
            crop_hold_out: None,
            source: None,
        }
    }
}

impl TrainConfig {
    /// Reads a TOML file (missing fields take the defaults).
    pub fn from_toml_file(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        toml::from_str(&text).map_err(|e| TrainError::Config(format!("{}: {e}", path.display())))
    }

    /// A small network for tests and quick experiments.
    pub fn tiny() -> Self {
        Self {
            model: ModelSection {
                first_feats_dim: 32,
                gnn_feats_dim: 64,
                final_feats_dim: 16,
                patch_size: 32,
                sinkhorn_iters: 20,
            },
            ..Self::default()
        }
    }

    /// Scale from the reference voxel (0.025 m) to ours.
    fn scale(&self) -> f32 {
        self.voxel / 0.025
    }

    /// tau_p for the coarse weights.
    pub fn overlap_radius(&self) -> f32 {
        self.overlap_radius.unwrap_or(0.0375 * self.scale())
    }

    /// tau_p for B~ (the paper uses the same tau_p as for W').
    pub fn fine_radius(&self) -> f32 {
        self.fine_radius.unwrap_or_else(|| self.overlap_radius())
    }

    /// The network configuration.
    pub fn model_config(&self) -> ModelConfig {
        let m = &self.model;
        ModelConfig {
            first_subsampling_dl: self.voxel,
            first_feats_dim: m.first_feats_dim,
            gnn_feats_dim: m.gnn_feats_dim,
            final_feats_dim: m.final_feats_dim,
            patch_size: m.patch_size,
            sinkhorn_iters: m.sinkhorn_iters,
            ..ModelConfig::default()
        }
    }

    /// The pyramid geometry.
    pub fn pyramid(&self) -> PyramidSettings {
        PyramidSettings { first_subsampling_dl: self.voxel, ..PyramidSettings::default() }
    }

    /// Learning rate at `step`: lr * decay^(step / steps_per_epoch).
    pub fn lr_at(&self, step: u64) -> f64 {
        self.lr * self.lr_decay.powi((step / self.steps_per_epoch.max(1)) as i32)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), TrainError> {
        let bad = |m: &str| Err(TrainError::Config(m.to_string()));
        if !(self.voxel > 0.0 && self.voxel.is_finite()) {
            return bad("voxel must be positive");
        }
        if self.max_points < 100 {
            return bad("max_points must be at least 100");
        }
        if self.corr_sel == 0 || self.model.patch_size == 0 {
            return bad("corr_sel and model.patch_size must be positive");
        }
        if self.lr.is_nan() || self.lr <= 0.0 || !(self.lr_decay > 0.0 && self.lr_decay <= 1.0) {
            return bad("lr must be positive and lr_decay in (0, 1]");
        }
        if !self.model.first_feats_dim.is_multiple_of(2)
            || !self.model.gnn_feats_dim.is_multiple_of(4)
            || !self.model.final_feats_dim.is_multiple_of(4)
        {
            return bad("first_feats_dim must be even, gnn_feats_dim and final_feats_dim multiples of 4 (4 heads)");
        }
        let [c0, c1] = self.crop_offset;
        if !(c0 >= 0.0 && c0 <= c1 && c1 < 2.0) {
            return bad("crop_offset must satisfy 0 <= min <= max < 2 (at 2 the balls no longer meet)");
        }
        let [o0, o1] = self.synth_overlap;
        if !(o0 > 0.0 && o0 <= o1 && o1 <= 1.0) {
            return bad("synth_overlap must satisfy 0 < min <= max <= 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_round_trip_and_partial_files() {
        let c = TrainConfig::default();
        let text = toml::to_string(&c).expect("serialise");
        let back: TrainConfig = toml::from_str(&text).expect("parse");
        assert_eq!(back, c);
        let partial: TrainConfig = toml::from_str("voxel = 0.08\n[model]\npatch_size = 16\n").expect("parse");
        assert_eq!(partial.model.patch_size, 16);
        assert!((partial.overlap_radius() - 0.12).abs() < 1e-6);
        assert!(toml::from_str::<TrainConfig>("nope = 1").is_err());
        // Configs stored before the overlap ranges existed read back with the old ranges.
        let old: TrainConfig = toml::from_str("seed = 7\n").expect("parse");
        assert_eq!((old.crop_offset, old.synth_overlap), ([0.3, 0.8], [0.3, 0.8]));
        assert_eq!(old.crop_hold_out, None, "old configs crop the target of every pair, as before");
        let held = TrainConfig { crop_hold_out: Some(vec!["x".into()]), ..TrainConfig::default() };
        assert_eq!(toml::from_str::<TrainConfig>(&toml::to_string(&held).expect("serialise")).expect("parse"), held);
        let low = TrainConfig { crop_offset: [0.3, 2.5], ..TrainConfig::default() };
        assert!(low.validate().is_err());
        assert!((c.lr_at(1000) - 3e-4 * 0.95f64.powi(2)).abs() < 1e-12);
    }
}
