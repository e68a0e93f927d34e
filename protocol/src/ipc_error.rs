//! An iceoryx2 failure with what was being done, the one shape the service's and the client's errors share.

/// iceoryx2 refused an operation (node, service, port, loan, send or wait).
///
/// ```
/// use cofinet_protocol::IpcError;
/// let e = IpcError::new("creating the node", &"NodeCreationFailure");
/// assert_eq!(e.to_string(), "iceoryx2: creating the node: \"NodeCreationFailure\"");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("iceoryx2: {what}: {detail}")]
pub struct IpcError {
    /// What was being done.
    pub what: &'static str,
    /// iceoryx2's error.
    pub detail: String,
}

impl IpcError {
    /// Wraps iceoryx2's error `e` (its `Debug` form names the variant).
    pub fn new(what: &'static str, e: &dyn std::fmt::Debug) -> Self {
        Self { what, detail: format!("{e:?}") }
    }
}
