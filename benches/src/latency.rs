//! Latency percentiles (nearest rank) of a sample.

use serde_json::{Value, json};

/// Percentiles of one latency sample, in the sample's unit.
#[derive(Debug, Clone, Copy, Default)]
pub struct Percentiles {
    /// Sample size.
    pub n: usize,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest value.
    pub max: f64,
}

impl Percentiles {
    /// Of `values` (any order); all zero when empty.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Self { n: v.len(), p50: rank(0.50), p90: rank(0.90), p99: rank(0.99), max: v[v.len() - 1] }
    }

    /// `[p50, p90, p99, max]` as JSON numbers, scaled by `scale`.
    pub fn cells(&self, scale: f64) -> Vec<Value> {
        [self.p50, self.p90, self.p99, self.max].iter().map(|x| json!(x * scale)).collect()
    }
}

/// Sorted copy (for CDF plots).
pub fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}
