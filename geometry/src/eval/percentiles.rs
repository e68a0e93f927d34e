//! Latency percentiles by nearest rank: the one definition the service's status, the client's summaries and
//! the benches share.

/// Percentiles of one sample, in the sample's unit.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Percentiles {
    /// Sample size.
    pub n: usize,
    /// Median (the lower one of an even sample).
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest value.
    pub max: f64,
}

impl Percentiles {
    /// Of `values` (any order): the `q`-th percentile is the smallest value with at least `q n` values at
    /// or below it. All zero when empty.
    ///
    /// ```
    /// use cofinet_geometry::eval::Percentiles;
    /// let p = Percentiles::of(&[3.0, 1.0, 2.0, 4.0]);
    /// assert_eq!((p.n, p.p50, p.p99, p.max), (4, 2.0, 4.0, 4.0));
    /// ```
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Self { n: v.len(), p50: rank(0.50), p90: rank(0.90), p99: rank(0.99), max: v[v.len() - 1] }
    }

    /// The median of `values`, `None` when empty.
    pub fn median(values: &[f64]) -> Option<f64> {
        (!values.is_empty()).then(|| Self::of(values).p50)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Ordered, taken from the sample, and each percentile has that share of the sample at or below it.
        #[test]
        fn percentiles_are_ordered_sample_values(v in prop::collection::vec(-1e6f64..1e6, 1..200)) {
            let p = Percentiles::of(&v);
            prop_assert!(p.p50 <= p.p90 && p.p90 <= p.p99 && p.p99 <= p.max);
            for (q, x) in [(0.5, p.p50), (0.9, p.p90), (0.99, p.p99)] {
                prop_assert!(v.contains(&x));
                let at_or_below = v.iter().filter(|&&y| y <= x).count() as f64;
                prop_assert!(at_or_below >= q * v.len() as f64);
            }
        }
    }

    #[test]
    fn empty_and_single() {
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
        assert_eq!(Percentiles::median(&[]), None);
        assert_eq!(Percentiles::median(&[7.0]), Some(7.0));
    }
}
