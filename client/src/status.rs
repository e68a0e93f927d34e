//! The service's self-description.

use cofinet_protocol::{STAGE_NAMES, StageStats, StatusReport};
use std::time::Duration;

/// Decoded [`StatusReport`].
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceStatus {
    /// Accepting requests (engine loaded, not draining).
    pub ready: bool,
    /// Process id of the service.
    pub pid: u32,
    /// Time since start.
    pub uptime: Duration,
    /// Engine name.
    pub engine: String,
    /// Engine device.
    pub device: String,
    /// Engine weights.
    pub weights: String,
    /// Requests answered Ok.
    pub requests_ok: u64,
    /// Requests answered otherwise.
    pub requests_failed: u64,
    /// Of those, Busy.
    pub requests_busy: u64,
    /// Requests queued or running now.
    pub queue_depth: u32,
    /// Queue limit.
    pub queue_capacity: u32,
    /// Point limit per cloud.
    pub max_points: u32,
    /// `(stage, p50, p99)` in microseconds, engine stages then `queue` and `service`.
    pub latencies_us: Vec<(&'static str, u64, u64)>,
}

impl From<&StatusReport> for ServiceStatus {
    fn from(r: &StatusReport) -> Self {
        let row = |name, s: &StageStats| (name, s.p50_us, s.p99_us);
        let mut latencies_us: Vec<_> = STAGE_NAMES.iter().zip(&r.stages).map(|(n, s)| row(*n, s)).collect();
        latencies_us.push(row("queue", &r.queue));
        latencies_us.push(row("service", &r.service));
        Self {
            ready: r.ready != 0,
            pid: r.pid,
            uptime: Duration::try_from_secs_f64(r.uptime_s).unwrap_or_default(),
            engine: r.engine.as_str().to_owned(),
            device: r.device.as_str().to_owned(),
            weights: r.weights.as_str().to_owned(),
            requests_ok: r.requests_ok,
            requests_failed: r.requests_failed,
            requests_busy: r.requests_busy,
            queue_depth: r.queue_depth,
            queue_capacity: r.queue_capacity,
            max_points: r.max_points,
            latencies_us,
        }
    }
}
