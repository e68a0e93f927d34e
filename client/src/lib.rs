//! Thin client for the cofinet registration service (no network, no burn: only iceoryx2).
//!
//! ```no_run
//! use cofinet_client::{Client, ClientOptions, RegisterOptions};
//! let mut client = Client::connect(ClientOptions::default())?;
//! let src = cofinet::io::read_points("src.ply").expect("readable");
//! let tgt = cofinet::io::read_points("tgt.ply").expect("readable");
//! let r = client.register(&src, &tgt, &RegisterOptions { icp: Some(true), ..Default::default() })?;
//! println!("T = {:?}, inliers = {}", r.transform, r.inliers);
//! # Ok::<(), cofinet_client::ClientError>(())
//! ```

pub mod cli;
mod client;
mod connection;
mod error;
mod options;
mod registration;
pub mod spawn;
mod status;
mod writer;

pub use client::Client;
pub use cofinet_protocol::{Correspondence, Preset, RegisterOptions, StageTimings, StatusCode};
pub use error::ClientError;
pub use options::ClientOptions;
pub use registration::Registration;
pub use status::ServiceStatus;
pub use writer::PointWriter;
