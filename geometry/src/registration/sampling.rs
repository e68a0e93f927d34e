//! Confidence-weighted sampling of correspondences without replacement.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Draws `n` distinct indices with probability proportional to `weights`,
/// with the distribution of numpy's `choice(len, n, replace=False, p=w/sum(w))`
/// (sequential draws, each renormalised over the remaining items).
///
/// Uses Efraimidis–Spirakis keys `ln(u) / w` (the `n` largest keys are such a
/// sequential draw); indices are returned in draw order. Deterministic from `seed`.
/// Non-finite or non-positive weights are never drawn before positive ones
/// (ties broken by index). If `n >= weights.len()` all indices `0..len` are returned.
pub fn weighted_sample_without_replacement(weights: &[f32], n: usize, seed: u64) -> Vec<usize> {
    if n >= weights.len() {
        return (0..weights.len()).collect();
    }
    // One key per item: larger is drawn earlier.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut keyed: Vec<(f64, usize)> = weights
        .iter()
        .enumerate()
        .map(|(i, &w)| {
            let u = 1.0 - rng.random::<f64>();
            let key = if w.is_finite() && w > 0.0 { u.ln() / w as f64 } else { f64::NEG_INFINITY };
            (key, i)
        })
        .collect();
    // Partial selection of the n largest, then order them.
    let order = |a: &(f64, usize), b: &(f64, usize)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
    if n > 0 {
        keyed.select_nth_unstable_by(n - 1, order);
    }
    keyed.truncate(n);
    keyed.sort_unstable_by(order);
    keyed.into_iter().map(|(_, i)| i).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distinct_deterministic_and_complete() {
        let w: Vec<f32> = (0..100).map(|i| (i % 7) as f32 + 0.5).collect();
        let a = weighted_sample_without_replacement(&w, 30, 1);
        assert_eq!(a, weighted_sample_without_replacement(&w, 30, 1));
        let mut s = a.clone();
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), 30);
        assert_eq!(weighted_sample_without_replacement(&w, 500, 1), (0..100).collect::<Vec<_>>());
        assert!(weighted_sample_without_replacement(&w, 0, 1).is_empty());
    }

    #[test]
    fn follows_weights() {
        // Zero weights only appear after all positive ones.
        let w = [0.0, 1.0, 0.0, 2.0, 0.0];
        let mut s = weighted_sample_without_replacement(&w, 2, 3);
        s.sort_unstable();
        assert_eq!(s, vec![1, 3]);
        // First draw frequency matches p = w / sum(w) (item 1 has p = 0.75).
        let w = [1.0, 3.0];
        let hits = (0..4000).filter(|&seed| weighted_sample_without_replacement(&w, 1, seed)[0] == 1).count();
        assert!((hits as f64 / 4000.0 - 0.75).abs() < 0.03, "{hits}");
    }
}
