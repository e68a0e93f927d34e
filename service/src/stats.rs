//! Counters and latency percentiles for the status service.

use cofinet_protocol::{StageStats, StageTimings};
use std::collections::VecDeque;

/// Samples kept per series.
const WINDOW: usize = 1024;

/// A sliding window of latencies.
#[derive(Debug, Default, Clone)]
struct Series(VecDeque<u64>);

impl Series {
    fn push(&mut self, v: u64) {
        if self.0.len() == WINDOW {
            self.0.pop_front();
        }
        self.0.push_back(v);
    }

    fn stats(&self) -> StageStats {
        let v: Vec<f64> = self.0.iter().map(|&x| x as f64).collect();
        let p = cofinet_geometry::eval::Percentiles::of(&v);
        StageStats { p50_us: p.p50 as u64, p99_us: p.p99 as u64 }
    }
}

/// What the service has done so far.
///
/// ```
/// use cofinet_daemon::Stats;
/// let mut s = Stats::default();
/// for t in [10, 20, 30] {
///     s.record_ok(&cofinet_protocol::StageTimings { total: t, ..Default::default() }, 1, t);
/// }
/// assert_eq!(s.stage_stats()[10].p50_us, 20);
/// ```
#[derive(Debug, Default, Clone)]
pub struct Stats {
    /// Answered Ok.
    pub ok: u64,
    /// Answered with another status.
    pub failed: u64,
    /// Of the failed, answered Busy.
    pub busy: u64,
    stages: [Series; 11],
    queue: Series,
    service: Series,
}

impl Stats {
    /// Records a successful registration.
    pub fn record_ok(&mut self, timings: &StageTimings, queue_us: u64, service_us: u64) {
        self.ok += 1;
        for (series, v) in self.stages.iter_mut().zip(timings.as_array()) {
            series.push(v);
        }
        self.queue.push(queue_us);
        self.service.push(service_us);
    }

    /// Records a failure.
    pub fn record_failure(&mut self, busy: bool) {
        self.failed += 1;
        self.busy += u64::from(busy);
    }

    /// p50 / p99 per engine stage.
    pub fn stage_stats(&self) -> [StageStats; 11] {
        std::array::from_fn(|i| self.stages[i].stats())
    }

    /// p50 / p99 of the queue wait.
    pub fn queue_stats(&self) -> StageStats {
        self.queue.stats()
    }

    /// p50 / p99 from receipt to response.
    pub fn service_stats(&self) -> StageStats {
        self.service.stats()
    }
}
