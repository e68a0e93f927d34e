//! The words a registration and the wire share, one type each, without transport: the preset, which
//! correspondences feed the estimator ([`MatchSource`]), the [`Estimator`], where a pose came from
//! ([`PoseSource`]), a [`Correspondence`] and the [`StageTimings`] of one registration.
//!
//! The registrar computes with them; `cofinet-protocol` carries them (the choices as their `u32` codes,
//! correspondences and timings in its own `#[repr(C)]` types) and converts at its edge.
//!
//! ```
//! use cofinet_vocab::{MatchSource, Preset};
//! assert_eq!("light".parse(), Ok(Preset::IndoorLight));
//! assert_eq!(MatchSource::Both.name(), "both");
//! ```

mod correspondence;
mod estimator;
mod match_source;
mod pose_source;
mod preset;
mod timings;
mod wire_enum;

pub use correspondence::Correspondence;
pub use estimator::Estimator;
pub use match_source::MatchSource;
pub use pose_source::PoseSource;
pub use preset::Preset;
pub use timings::{STAGE_NAMES, StageTimings};
pub use wire_enum::UnknownName;
