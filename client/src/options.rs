//! How a [`Client`](crate::Client) connects.

use std::time::Duration;

/// Connection settings.
///
/// ```
/// let o = cofinet_client::ClientOptions::default().with_timeout(std::time::Duration::from_secs(5));
/// assert_eq!(o.timeout.as_secs(), 5);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct ClientOptions {
    /// Service name prefix; `None`: `$COFINET_SERVICE_PREFIX` or `cofinet`.
    pub prefix: Option<String>,
    /// Longest wait for one answer.
    pub timeout: Duration,
    /// iceoryx2 file prefix; `None`: `$COFINET_IOX2_PREFIX` or iceoryx2's default. Only processes with
    /// the same prefix see each other (tests use it for isolation).
    pub iox_prefix: Option<String>,
    /// Points per request the shared-memory pool is first sized for (it grows by powers of two).
    pub initial_points: usize,
}

impl Default for ClientOptions {
    fn default() -> Self {
        Self { prefix: None, timeout: Duration::from_secs(60), iox_prefix: None, initial_points: 65_536 }
    }
}

impl ClientOptions {
    /// With another prefix.
    pub fn with_prefix(mut self, prefix: impl Into<String>) -> Self {
        self.prefix = Some(prefix.into());
        self
    }

    /// With another timeout.
    pub fn with_timeout(mut self, timeout: Duration) -> Self {
        self.timeout = timeout;
        self
    }
}
