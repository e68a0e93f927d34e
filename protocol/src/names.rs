//! Versioned service names.

use iceoryx2::prelude::ServiceName;

/// Environment variable that overrides the service name prefix (default `cofinet`), so that several
/// services (parallel tests, two deployments) can share one machine.
pub const SERVICE_PREFIX_ENV: &str = "COFINET_SERVICE_PREFIX";

/// A name iceoryx2 refused.
#[derive(Debug, thiserror::Error)]
#[error("invalid iceoryx2 name {name:?}: {reason}")]
pub struct NameError {
    /// The rejected name.
    pub name: String,
    /// iceoryx2's reason.
    pub reason: String,
}

/// The four iceoryx2 services of one deployment, all under one prefix.
///
/// ```
/// use cofinet_protocol::ServiceNames;
/// let n = ServiceNames::new("cofinet");
/// assert_eq!(n.register, "cofinet/register/v5");
/// assert_eq!(n.status, "cofinet/status/v5");
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// The prefix the names were built from.
    pub prefix: String,
    /// Request-response: registrations.
    pub register: String,
    /// Request-response: status and readiness.
    pub status: String,
    /// Event: clients wake the service after sending.
    pub wake: String,
    /// Event: the service wakes the one client it answered.
    pub reply: String,
}

impl ServiceNames {
    /// Names under `prefix`.
    pub fn new(prefix: &str) -> Self {
        let v = crate::PROTOCOL_VERSION;
        Self {
            prefix: prefix.to_owned(),
            register: format!("{prefix}/register/v{v}"),
            status: format!("{prefix}/status/v{v}"),
            wake: format!("{prefix}/wake/v{v}"),
            reply: format!("{prefix}/reply/v{v}"),
        }
    }

    /// Names under `prefix`, or under `$COFINET_SERVICE_PREFIX`, or under `cofinet`.
    pub fn resolve(prefix: Option<&str>) -> Self {
        match prefix {
            Some(p) => Self::new(p),
            None => Self::new(&std::env::var(SERVICE_PREFIX_ENV).unwrap_or_else(|_| "cofinet".into())),
        }
    }

    /// Converts one of the names for iceoryx2.
    pub fn iox(name: &str) -> Result<ServiceName, NameError> {
        ServiceName::new(name).map_err(|e| NameError { name: name.to_owned(), reason: format!("{e:?}") })
    }
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self::new("cofinet")
    }
}
