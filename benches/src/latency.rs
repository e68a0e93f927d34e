//! Latency samples for the tables and plots (percentiles: [`cofinet_geometry::eval::Percentiles`]).

use serde_json::{Value, json};

pub use cofinet_geometry::eval::Percentiles;

/// `[p50, p90, p99, max]` of `p` as JSON numbers, scaled by `scale`.
pub fn cells(p: &Percentiles, scale: f64) -> Vec<Value> {
    [p.p50, p.p90, p.p99, p.max].iter().map(|x| json!(x * scale)).collect()
}

/// Sorted copy (for CDF plots).
pub fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}
