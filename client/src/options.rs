//! How a [`Client`](crate::Client) connects.

use std::time::Duration;

/// Connection settings.
///
/// ```
/// let o = cofinet_ipc_client::ClientOptions::default().with_timeout(std::time::Duration::from_secs(5));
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
    /// Poll for the answer (yielding the core between polls) for up to this long plus twice the last round
    /// trip (at most four times this) before sleeping on the reply event, but only while this client's
    /// last round trip was shorter than four times this: fast
    /// answers (small clouds, a GPU) then skip one cross-process wake-up (tens of microseconds); a client of a
    /// CPU model (hundreds of milliseconds) spins once, on its first request. Zero: always sleep.
    pub spin: Duration,
}

impl Default for ClientOptions {
    fn default() -> Self {
        Self {
            prefix: None,
            timeout: Duration::from_secs(60),
            iox_prefix: None,
            initial_points: 65_536,
            spin: Duration::from_millis(2),
        }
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
