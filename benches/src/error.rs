//! Errors of the latency harness, with what was being done.

use cofinet_ipc_client::ClientError;

/// Why a benchmark could not finish.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Input data could not be read or made.
    #[error("input data: {0}")]
    Data(String),
    /// An I/O call failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The service client failed.
    #[error("{what}: {source}")]
    Client {
        /// What was being done.
        what: String,
        /// The client's error.
        source: ClientError,
    },
    /// A child (service, echo server, producer) misbehaved.
    #[error("{0}")]
    Child(String),
    /// The service could not be configured or run.
    #[error("service: {0}")]
    Service(String),
    /// The plot could not be drawn.
    #[error("plot: {0}")]
    Plot(String),
}

/// `.map_err(io("connecting"))`.
pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> BenchError {
    let what = what.into();
    move |source| BenchError::Io { what, source }
}

/// `.map_err(client("registering"))`.
pub fn client(what: impl Into<String>) -> impl FnOnce(ClientError) -> BenchError {
    let what = what.into();
    move |source| BenchError::Client { what, source }
}

impl From<String> for BenchError {
    fn from(s: String) -> Self {
        Self::Data(s)
    }
}
