//! Errors of the training crate.

use std::path::PathBuf;

/// Why data could not be produced.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file could not be read or parsed.
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    /// The synthetic generator failed.
    #[error("synthetic pair {index}: {message}")]
    Synthetic { index: u64, message: String },
    /// The source holds nothing usable.
    #[error("empty pair source: {0}")]
    Empty(String),
}

/// Why training or evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Data loading.
    #[error(transparent)]
    Data(#[from] DataError),
    /// A pair is unusable for a training step (too few nodes, no overlap); the trainer skips it.
    #[error("pair skipped: {0}")]
    Skip(String),
    /// Configuration problem.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// Weights in/out.
    #[error(transparent)]
    Weights(#[from] cofinet_network::checkpoint::CheckpointError),
    /// Optimizer state in/out.
    #[error("optimizer state {path}: {message}")]
    Optimizer { path: PathBuf, message: String },
    /// Other I/O (logs, checkpoints, plots).
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    /// A kd-tree could not be built.
    #[error("kd-tree: {0}")]
    Tree(String),
    /// Registration failed during validation or evaluation.
    #[error(transparent)]
    Registration(#[from] cofinet_registrar::RegistrarError),
}

impl TrainError {
    /// An I/O error at `path`.
    pub fn io(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> Self {
        Self::Io { path: path.into(), message: e.to_string() }
    }
}
