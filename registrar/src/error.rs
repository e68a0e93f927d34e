//! Why a registration could not be done: bad input, unloadable weights, or an estimator failure that is
//! not an answer (a pair that simply does not register comes back as a [`crate::Verdict`] instead).

use cofinet_geometry::registration::RegistrationError;
use cofinet_network::checkpoint::CheckpointError;

/// Why a registration could not be done.
#[derive(Debug, thiserror::Error)]
pub enum RegistrarError {
    /// The input failed a check; the message says which and what to change.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The weights could not be loaded.
    #[error(transparent)]
    Weights(#[from] CheckpointError),
    /// The pose estimator failed for a reason other than the pair (invalid settings, non-finite values).
    #[error("pose estimation failed: {0}")]
    Pose(#[from] RegistrationError),
}
