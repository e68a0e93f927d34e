//! # cofinet-train
//!
//! Training for the CoFiNet port: the paper's losses (section "Loss Functions"), the ground truth they need,
//! training-time coarse sampling, augmentation, pair sources, a CPU trainer with checkpoints / resume /
//! validation, and evaluation on a folder of pairs. Data flow of one step:
//!
//! pair -> voxelise, cap, augment -> pyramid -> GT correspondences -> W' (coarse weights) -> sampled node
//! pairs -> patches -> B~ (fine targets) -> forward -> L = L_c + lambda L_f -> Adam.

pub mod ablation;
pub mod augment;
pub mod calibrate;
pub mod checkpoint;
pub mod config;
pub mod correspondences;
pub mod data;
pub mod error;
pub mod eval;
pub mod fine_targets;
pub mod log;
pub mod loss;
pub mod memory;
pub mod overlap;
pub mod run;
pub mod sampling;
pub mod step;
pub mod trainer;
pub mod validate;

pub use config::TrainConfig;
pub use error::TrainError;
pub use trainer::Trainer;
