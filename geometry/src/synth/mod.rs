//! Synthetic indoor scenes and registration pairs (3DMatch-style, metres).
//!
//! A procedural [`Scene`] (walls, furniture, clutter) is scanned by a simulated
//! [`DepthCamera`]; a few nearby views are fused into a fragment in the sensor
//! frame of its first view, and [`make_pair`] returns two such fragments with a
//! known ground-truth motion (`tgt = gt * src`) and a controlled overlap.
//! Everything is deterministic in a `u64` seed.

mod camera;
mod furniture;
mod overlap;
mod pair;
mod pose;
mod primitives;
mod room;
mod scene;
mod sequence;

pub use camera::DepthCamera;
pub use overlap::overlap_ratio;
pub use pair::{PairSettings, SyntheticPair, make_pair};
pub use pose::camera_pose;
pub use primitives::{Cylinder, OrientedBox, Plane, Primitive, Rect};
pub use room::RoomSettings;
pub use scene::Scene;
pub use sequence::{Sequence, SequenceSettings, make_sequence};

use rand::{Rng, RngExt};

/// Errors of the synthetic data generators.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    /// A settings value is out of its valid range.
    #[error("invalid settings: {0}")]
    InvalidSettings(String),
    /// No pose within the requested overlap range was found.
    #[error("overlap range {min:.3}..{max:.3} not reached in {tries} tries (closest {best:.3})")]
    OverlapUnreachable {
        /// Requested minimum overlap.
        min: f64,
        /// Requested maximum overlap.
        max: f64,
        /// Number of poses tried.
        tries: usize,
        /// Overlap of the try closest to the range (NaN if none was scanned).
        best: f64,
    },
    /// No free camera position (inside the room, away from objects) was found.
    #[error("no free camera viewpoint found in {0} tries")]
    NoViewpoint(usize),
    /// The scans came back (nearly) empty.
    #[error("scan returned only {0} points")]
    EmptyScan(usize),
    /// The nearest-neighbour index could not be built.
    #[error("kd-tree construction failed: {0}")]
    KdTree(String),
}

/// Result type of this module.
pub type Result<T> = std::result::Result<T, SynthError>;

/// Uniform sample in `lo..hi` (returns `lo` when the range is empty; never panics).
fn uniform<R: Rng + ?Sized>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// Checks `min <= r.0 <= r.1 <= max` with finite values.
fn check_range(name: &str, r: (f64, f64), min: f64, max: f64) -> Result<()> {
    let ok = r.0.is_finite() && r.1.is_finite() && min <= r.0 && r.0 <= r.1 && r.1 <= max;
    if ok {
        Ok(())
    } else {
        Err(SynthError::InvalidSettings(format!("{name} = {r:?} must satisfy {min} <= min <= max <= {max}")))
    }
}
