//! Errors that stop the service.

/// Why the service could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// Invalid configuration.
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
    /// The engine could not be built.
    #[error(transparent)]
    Engine(#[from] crate::engine::EngineError),
    /// A service name or iceoryx2 setting was refused.
    #[error(transparent)]
    Name(#[from] cofinet_protocol::NameError),
    /// iceoryx2 failed (node, service, port or waitset creation, or the event loop).
    #[error(transparent)]
    Ipc(#[from] cofinet_protocol::IpcError),
    /// A thread could not be started.
    #[error("cannot start worker threads: {0}")]
    Thread(#[from] std::io::Error),
}

impl ServiceError {
    /// Wraps an iceoryx2 error with what was being done.
    pub(crate) fn ipc(what: &'static str) -> impl FnOnce(&dyn std::fmt::Debug) -> Self {
        move |e| cofinet_protocol::IpcError::new(what, e).into()
    }
}

/// Shorthand: `.map_err(ipc_err("creating the node"))`.
pub(crate) fn ipc_err<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> ServiceError {
    move |e| ServiceError::ipc(what)(&e)
}
