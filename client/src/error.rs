//! Client errors.

use cofinet_protocol::StatusCode;
use std::time::Duration;

/// Why a call failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// No service serves the name (not started, or stopped and cleaned up).
    #[error("no cofinet service is running on {service}")]
    NotRunning {
        /// The register service name.
        service: String,
    },
    /// The service already serves as many clients as it was configured for (`limits.max_clients`).
    #[error(
        "the service {service} already serves its maximum of {max} clients (limits.max_clients in its configuration); close another client or raise the limit"
    )]
    TooManyClients {
        /// The register service name.
        service: String,
        /// The service's limit.
        max: usize,
    },
    /// No answer within the timeout (the service is overloaded, hung, or was killed).
    #[error("no answer from {service} within {after:?} (is the service alive?)")]
    Timeout {
        /// The service name.
        service: String,
        /// The timeout.
        after: Duration,
    },
    /// The service disconnected while the request was pending.
    #[error("the service {service} went away while the request was pending")]
    Disconnected {
        /// The service name.
        service: String,
    },
    /// The request's channel kept closing while the service went on answering: the request was sent
    /// again on the same port each time ([`crate::Client::register`]), and closed every time.
    #[error("the request's channel closed {times} times while {service} kept answering")]
    ChannelClosed {
        /// The service name.
        service: String,
        /// How many sends closed.
        times: u32,
    },
    /// The service answered with a failure status.
    #[error("service answered {code}: {message}")]
    Rejected {
        /// The status.
        code: StatusCode,
        /// The service's detail (which check failed, the engine's error).
        message: String,
        /// The request's id.
        request_id: u64,
    },
    /// The request cannot be expressed on the wire (e.g. more than `u32::MAX` points).
    #[error("invalid request: {0}")]
    Input(String),
    /// The service's answer does not follow the protocol.
    #[error("protocol error: {0}")]
    Protocol(String),
    /// A name or setting was refused.
    #[error(transparent)]
    Name(#[from] cofinet_protocol::NameError),
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] cofinet_protocol::IpcError),
}

impl ClientError {
    /// The service's status code, when it answered.
    pub fn status(&self) -> Option<StatusCode> {
        match self {
            Self::Rejected { code, .. } => Some(*code),
            _ => None,
        }
    }
}

/// `.map_err(ipc("loaning the request"))`.
pub(crate) fn ipc<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> ClientError {
    move |e| cofinet_protocol::IpcError::new(what, &e).into()
}
