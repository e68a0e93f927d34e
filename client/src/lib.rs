//! Thin client for the cofinet registration service (no network, no burn: only iceoryx2). Without its default
//! `cli` feature the library depends on the protocol, iceoryx2 and thiserror alone.
//!
//! ```no_run
//! use cofinet_ipc_client::{Client, ClientOptions, RegisterOptions};
//! let mut client = Client::connect(ClientOptions::default())?;
//! // Two scans in metres, e.g. from the sensor driver.
//! let src: Vec<[f32; 3]> = (0..5000).map(|i| [(i % 70) as f32 * 0.05, (i / 70) as f32 * 0.05, 0.0]).collect();
//! let tgt: Vec<[f32; 3]> = src.iter().map(|p| [p[0] + 0.1, p[1], p[2]]).collect();
//! let r = client.register(&src, &tgt, &RegisterOptions { icp: Some(true), ..Default::default() })?;
//! println!("T = {:?}, inliers = {}", r.transform, r.inliers);
//! # Ok::<(), cofinet_ipc_client::ClientError>(())
//! ```

#[cfg(feature = "cli")]
pub mod batch;
#[cfg(feature = "cli")]
pub mod choice;
#[cfg(feature = "cli")]
pub mod cli;
mod client;
mod connection;
mod error;
#[cfg(feature = "cli")]
pub mod odometry;
mod options;
#[cfg(feature = "cli")]
pub mod picture;
#[cfg(feature = "cli")]
pub mod pool;
mod registration;
pub mod spawn;
mod status;
mod writer;

pub use client::{Client, MAX_RESENDS};
pub use cofinet_protocol::{
    Correspondence, Estimator, MatchSource, PoseSource, Preset, RegisterOptions, StageTimings, StatusCode,
};
pub use error::ClientError;
pub use options::ClientOptions;
pub use registration::Registration;
pub use status::ServiceStatus;
pub use writer::PointWriter;
