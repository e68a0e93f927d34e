//! The status service's messages.

use crate::{FixedText, PROTOCOL_VERSION};
use iceoryx2::prelude::ZeroCopySend;

/// A status query. `reply_to` works as in [`RequestHeader`](crate::RequestHeader).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("cofinet::StatusRequest")]
#[repr(C)]
pub struct StatusRequest {
    /// Must equal [`PROTOCOL_VERSION`].
    pub version: u32,
    /// Padding, keep 0.
    pub reserved: u32,
    /// Listener id to wake with the answer; 0: none.
    pub reply_to: u128,
}

impl StatusRequest {
    /// A query for the current protocol version.
    pub fn new(reply_to: u128) -> Self {
        Self { version: PROTOCOL_VERSION, reserved: 0, reply_to }
    }
}

/// Median and 99th percentile of one stage over the recent requests, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct StageStats {
    /// Median.
    pub p50_us: u64,
    /// 99th percentile.
    pub p99_us: u64,
}

/// What the service says about itself: liveness (it answered at all), readiness (`ready`), counters
/// and latency percentiles in the order of [`STAGE_NAMES`](crate::STAGE_NAMES) plus queue wait and
/// service time.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cofinet::StatusReport")]
#[repr(C)]
pub struct StatusReport {
    /// The service's protocol version.
    pub version: u32,
    /// 1 when the engine is loaded and requests are accepted; 0 while starting or draining.
    pub ready: u32,
    /// Process id of the service.
    pub pid: u32,
    /// Requests now queued or running.
    pub queue_depth: u32,
    /// The configured queue limit.
    pub queue_capacity: u32,
    /// The configured point limit per cloud.
    pub max_points: u32,
    /// Seconds since start.
    pub uptime_s: f64,
    /// Requests answered Ok.
    pub requests_ok: u64,
    /// Requests answered with any other status.
    pub requests_failed: u64,
    /// Of the failed, answered Busy.
    pub requests_busy: u64,
    /// Engine name (`echo`, `model`, ...).
    pub engine: FixedText<32>,
    /// Device the engine runs on.
    pub device: FixedText<64>,
    /// Weights file, or a description.
    pub weights: FixedText<256>,
    /// Percentiles per engine stage (field order of `StageTimings`).
    pub stages: [StageStats; 11],
    /// Percentiles of the queue wait.
    pub queue: StageStats,
    /// Percentiles of the time from receipt to response.
    pub service: StageStats,
}

impl Default for StatusReport {
    fn default() -> Self {
        Self {
            version: PROTOCOL_VERSION,
            ready: 0,
            pid: 0,
            queue_depth: 0,
            queue_capacity: 0,
            max_points: 0,
            uptime_s: 0.0,
            requests_ok: 0,
            requests_failed: 0,
            requests_busy: 0,
            engine: FixedText::default(),
            device: FixedText::default(),
            weights: FixedText::default(),
            stages: [StageStats::default(); 11],
            queue: StageStats::default(),
            service: StageStats::default(),
        }
    }
}
