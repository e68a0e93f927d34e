//! Coarse correspondence selection (Sec. 3.1, correspondence proposal): every real entry of the confidence matrix
//! above tau_c, with tau_c lowered step by step until at least tau_m pairs are found.

/// Selected node pairs in row-major order.
#[derive(Debug, Clone, PartialEq)]
pub struct CoarsePairs {
    /// Src node index (local to the src cloud) of each pair.
    pub src: Vec<usize>,
    /// Tgt node index (local to the tgt cloud) of each pair.
    pub tgt: Vec<usize>,
    /// Coarse confidence C_ij of each pair.
    pub conf: Vec<f32>,
    /// The tau_c finally used.
    pub tau: f64,
    /// How many thresholds were evaluated (1 = the first try succeeded).
    pub evaluations: usize,
}

impl CoarsePairs {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.src.len()
    }

    /// Whether no pair was selected.
    pub fn is_empty(&self) -> bool {
        self.src.is_empty()
    }
}

/// Selects pairs from the (n+1, m+1) row-major confidence matrix `conf` (slack row/column last). The
/// threshold starts at `tau_c` and drops by `step` (repeated float64 subtraction, compared in float32,
/// strict `>`) while fewer than `tau_m` real entries pass; it stops early if every real entry already passes.
pub fn select_pairs(conf: &[f32], n: usize, m: usize, tau_c: f64, tau_m: usize, step: f64) -> CoarsePairs {
    let at = |i: usize, j: usize| conf[i * (m + 1) + j];
    // Real entries sorted descending: the count above a threshold is a binary search.
    let mut sorted: Vec<f32> = (0..n).flat_map(|i| (0..m).map(move |j| at(i, j))).collect();
    sorted.sort_unstable_by(|a, b| b.total_cmp(a));
    let count_above = |tau: f32| sorted.partition_point(|&c| c > tau);
    // Step 1: lower tau until at least tau_m pairs pass (or all of them do).
    let mut tau = tau_c;
    let mut evaluations = 1;
    let mut count = count_above(tau as f32);
    while count < tau_m && count < n * m && step > 0.0 {
        tau -= step;
        evaluations += 1;
        count = count_above(tau as f32);
    }
    // Step 2: collect the pairs in row-major order.
    let mut pairs = CoarsePairs {
        src: Vec::with_capacity(count),
        tgt: Vec::with_capacity(count),
        conf: Vec::with_capacity(count),
        tau,
        evaluations,
    };
    for i in 0..n {
        for j in 0..m {
            let c = at(i, j);
            if c > tau as f32 {
                pairs.src.push(i);
                pairs.tgt.push(j);
                pairs.conf.push(c);
            }
        }
    }
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowers_tau_until_enough_pairs() {
        // 3 x 3 real block plus slack: values 0.1..0.9; asking for 4 pairs needs tau < 0.6.
        let mut conf = vec![0.0f32; 16];
        let vals = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9];
        for i in 0..3 {
            for j in 0..3 {
                conf[i * 4 + j] = vals[i * 3 + j];
            }
        }
        let p = select_pairs(&conf, 3, 3, 0.85, 4, 0.01);
        assert_eq!(p.len(), 4);
        assert_eq!((p.src[0], p.tgt[0]), (1, 2)); // row-major: 0.6 first
        assert!(p.tau < 0.6 && p.tau >= 0.49);
        assert_eq!(p.evaluations, 1 + ((0.85 - p.tau) / 0.01).round() as usize);
    }

    #[test]
    fn first_try_and_all_pass_stop() {
        let conf = vec![0.9f32; 9];
        let p = select_pairs(&conf, 2, 2, 0.2, 200, 0.001);
        assert_eq!(p.len(), 4);
        assert_eq!(p.evaluations, 1);
    }
}
