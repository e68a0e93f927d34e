//! # cofinet-network
//!
//! The CoFiNet network (Yu et al., NeurIPS 2021, Sec. 3) in burn, computing what the official PyTorch code
//! computes; [`network`] holds its parameters and its forward pass. Data flow, top to bottom:
//!
//! points -> [`cofinet_geometry::cloud::Pyramid`] -> [`encoder`] -> [`attention`] + [`sinkhorn`] (coarse) ->
//! [`coarse`] selection (tau_c, tau_m) -> [`decoder`] -> [`patches`] -> local attention + fine Sinkhorn ->
//! [`fine`] correspondences (c_global). The pose from them is `cofinet-registrar`'s.

pub mod attention;
pub mod backend;
pub mod checkpoint;
pub mod coarse;
pub mod config;
pub mod decoder;
pub mod encoder;
pub mod fine;
pub mod host;
pub mod inputs;
pub mod kpconv;
pub mod layers;
pub mod network;
pub mod patches;
pub mod pipeline;
pub mod readback;
pub mod sinkhorn;

pub use crate::network::CoFiNet;
pub use config::ModelConfig;
