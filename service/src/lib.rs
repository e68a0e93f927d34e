//! The cofinet registration daemon.
//!
//! [`run`] serves registrations over iceoryx2 (see `cofinet-protocol` for the wire format) until SIGINT /
//! SIGTERM or an idle timeout. The event-loop thread checks each request's header and length ([`validate`])
//! and queues a view of its shared memory ([`clouds`]); the pipeline ([`pipeline`]) copies the points out
//! once, checks the copy and registers it with an [`engine::Engine`] on its own threads. The engine is
//! chosen by [`engine::build`].

mod cleanup;
pub mod cli;
pub mod clouds;
mod config;
mod dead_node_watch;
pub mod engine;
mod error;
mod fault_guard;
pub mod pipeline;
mod server;
mod shared_read;
mod stats;
#[cfg(test)]
mod test_support;
pub mod validate;

pub use cleanup::remove_dead_nodes;
pub use config::{Config, ConfigError, Limits};
pub use dead_node_watch::{DeadNodeWatch, Pace};
pub use error::ServiceError;
pub use server::{RunSummary, StopReason, run};
pub use stats::Stats;
