//! # cofinet-model
//!
//! The CoFiNet network (NeurIPS 2021) in burn, computing what the official PyTorch code computes
//! (see `../shared/reference/cofinet/ARCHITECTURE.md`). Data flow, top to bottom:
//!
//! points -> [`cofinet::geometry::Pyramid`] -> [`encoder`] -> [`attention`] + [`sinkhorn`] (coarse) ->
//! [`coarse`] selection (tau_c, tau_m) -> [`decoder`] -> [`patches`] -> local attention + fine Sinkhorn ->
//! [`fine`] correspondences (c_global) -> pose.

pub mod attention;
pub mod backend;
pub mod checkpoint;
pub mod coarse;
pub mod cofinet;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod fine;
pub mod host;
pub mod inputs;
pub mod kpconv;
pub mod layers;
pub mod patches;
pub mod pipeline;
pub mod readback;
pub mod registrar;
pub mod sinkhorn;

pub use crate::cofinet::CoFiNet;
pub use config::ModelConfig;
