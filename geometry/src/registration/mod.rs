//! Pose estimation from putative correspondences: weighted Kabsch fit, deterministic parallel RANSAC,
//! cliques of the pairwise-consistency graph, ICP, and confidence-weighted correspondence sampling.
//!
//! Transforms map source into target: `tgt = T * src`.

pub mod clique;
pub mod consistency;
pub mod icp;
pub mod kabsch;
pub mod ransac;
pub mod sampling;
mod scoring;
#[cfg(test)]
mod test_scenes;

pub use clique::{CliqueResult, CliqueSettings, Hypothesis, clique_pose};
pub use consistency::ConsistencyGraph;
pub use icp::{IcpMetric, IcpResult, IcpSettings, IcpTarget, icp};
pub use kabsch::kabsch;
pub use ransac::{RansacResult, RansacSettings, ransac};
pub use sampling::weighted_sample_without_replacement;

/// Errors of the registration routines; none of them panics on bad input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// Fewer correspondences than the estimator needs.
    #[error("too few correspondences: {found}, need at least {required}")]
    TooFewCorrespondences { found: usize, required: usize },
    /// Source and target (or weights) slices differ in length.
    #[error("length mismatch: {left} vs {right}")]
    LengthMismatch { left: usize, right: usize },
    /// A coordinate or weight is NaN or infinite.
    #[error("non-finite input value")]
    NonFinite,
    /// A weight is negative.
    #[error("negative weight")]
    NegativeWeight,
    /// All weights are zero.
    #[error("all weights are zero")]
    ZeroWeights,
    /// The point sets are degenerate (coincident or collinear): the rotation is not determined.
    #[error("degenerate point configuration (collinear or coincident points)")]
    Degenerate,
    /// A setting is out of range.
    #[error("invalid settings: {0}")]
    InvalidSettings(&'static str),
    /// No RANSAC hypothesis passed the checkers and the fit.
    #[error("no valid RANSAC hypothesis")]
    NoValidHypothesis,
}
