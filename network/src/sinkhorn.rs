//! Log-domain optimal transport: the coarse SuperGlue-style solver with a learnable slack (dustbin) score and
//! marginals, and the fine RPM-Net-style normalisation with a fixed zero slack row and column.

use burn::prelude::*;

/// Numerically stable log-sum-exp along `dim`, keeping the dimension.
pub fn logsumexp<const D: usize>(x: Tensor<D>, dim: usize) -> Tensor<D> {
    let m = x.clone().max_dim(dim).detach();
    (x - m.clone()).exp().sum_dim(dim).log() + m
}

/// Coarse OT (Sec. 3.1, Eq. 1: the slack-augmented Sinkhorn). scores (n, m), bin_score (1) -> log matrix (n+1, m+1) shifted by
/// +log(n+m), so that exp of a real row (slack column included) sums to about 1.
pub fn coarse_log_ot(scores: Tensor<2>, bin_score: Tensor<1>, iters: usize) -> Tensor<2> {
    let [n, m] = scores.dims();
    let device = scores.device();
    // Step 1: augment with the slack row, slack column and corner, all equal to bin_score.
    let col = bin_score.clone().reshape([1, 1]).expand([n, 1]);
    let row = bin_score.reshape([1, 1]).expand([1, m + 1]);
    let z = Tensor::cat(vec![Tensor::cat(vec![scores, col], 1), row], 0); // (n+1, m+1)
    // Step 2: SuperGlue marginals in log space.
    let norm = -((n + m) as f32).ln();
    let mut mu = vec![norm; n + 1];
    mu[n] = (m as f32).ln() + norm;
    let mut nu = vec![norm; m + 1];
    nu[m] = (n as f32).ln() + norm;
    let log_mu = Tensor::<2>::from_data(TensorData::new(mu, [n + 1, 1]), &device);
    let log_nu = Tensor::<2>::from_data(TensorData::new(nu, [1, m + 1]), &device);
    // Step 3: alternate the row and column potentials.
    let mut u = Tensor::<2>::zeros([n + 1, 1], &device);
    let mut v = Tensor::<2>::zeros([1, m + 1], &device);
    for _ in 0..iters {
        u = log_mu.clone() - logsumexp(z.clone() + v.clone(), 1);
        v = log_nu.clone() - logsumexp(z.clone() + u.clone(), 0);
    }
    z + u + v - norm
}

/// Scores above this are clamped in [`fine_log_ot`]: exp(80) times a patch's 64 entries stays inside
/// float32, and a score that large has saturated its row and column already.
const MAX_SCORE: f32 = 80.0;

/// Fine OT (paper, figure 3 b.1-b.3). scores (K, k, k), muted entries already set -> log matrix
/// (K, k+1, k+1). Slack row, column and corner are 0; rows 0..k are normalised over all k+1 columns, then
/// columns 0..k over all k+1 rows, `iters` times; the slack row and column are never normalised themselves.
///
/// With the slack potentials fixed at 0, the log-domain updates u = -log(1 + sum_b exp(S + v)) and
/// v = -log(1 + sum_a exp(S + u)) are scalings of E = exp(S): U = 1 / (1 + E V), V = 1 / (1 + E^T U).
/// Each iteration is then two batched matrix-vector products and two reciprocals of (K, k, 1) vectors,
/// instead of exponentials and logarithms of the whole (K, k, k+1) matrix, which makes the forward and,
/// above all, the backward pass of training several times cheaper. The slack terms keep every sum >= 1,
/// so U and V stay in (0, 1]; scores are clamped at [`MAX_SCORE`] so E cannot overflow, and muted
/// entries (-1e6) give E = 0.
pub fn fine_log_ot(scores: Tensor<3>, iters: usize) -> Tensor<3> {
    let [b, k, _] = scores.dims();
    let device = scores.device();
    // Step 1: the exponentials, once.
    let scores = scores.clamp_max(MAX_SCORE);
    let e = scores.clone().exp(); // (K, k, k)
    let et = e.clone().swap_dims(1, 2); // (K, k, k)
    // Step 2: alternate the scalings, from v = 0.
    let mut v = Tensor::<3>::ones([b, k, 1], &device); // (K, k, 1)
    let mut u = Tensor::<3>::ones([b, k, 1], &device);
    for _ in 0..iters {
        u = (e.clone().matmul(v) + 1.0).recip(); // (K, k, 1)
        v = (et.clone().matmul(u.clone()) + 1.0).recip(); // (K, k, 1)
    }
    // Step 3: log P = S + u + v on the real block, u on the slack column, v on the slack row, 0 in the corner.
    let log_u = u.log(); // (K, k, 1)
    let log_v = v.log().swap_dims(1, 2); // (K, 1, k)
    let top = Tensor::cat(vec![scores + log_u.clone() + log_v.clone(), log_u], 2); // (K, k, k+1)
    let bottom = Tensor::cat(vec![log_v, Tensor::zeros([b, 1, 1], &device)], 2); // (K, 1, k+1)
    Tensor::cat(vec![top, bottom], 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::sinkhorn::{coarse_log_ot_host, fine_log_ot_host};

    #[test]
    fn host_fine_sinkhorn_matches_the_tensor_version() {
        let device = Device::flex();
        let (kk, k) = (3, 5);
        let mut scores: Vec<f32> = (0..kk * k * k).map(|i| ((i * 37 % 23) as f32 - 11.0) * 0.7).collect();
        scores[7] = -1e6; // a muted entry
        let t = Tensor::<3>::from_data(TensorData::new(scores.clone(), [kk, k, k]), &device);
        let a: Vec<f32> = fine_log_ot(t, 100).into_data().try_into_vec_as::<f32>().expect("f32");
        let b = fine_log_ot_host(&scores, k, 100);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + x.abs()) || (*x < -1e5 && *y < -1e5), "{x} vs {y}");
        }
    }

    /// Scores near the range of exp in float32 (up to 75) and a fully muted row agree with the float64 host
    /// version; scores far beyond it (150) still give finite values.
    #[test]
    fn tensor_fine_sinkhorn_is_stable_for_large_scores() {
        let device = Device::flex();
        let (kk, k) = (2, 6);
        for (amplitude, check) in [(9.0f32, true), (18.0, false)] {
            let mut scores: Vec<f32> = (0..kk * k * k).map(|i| ((i * 29 % 17) as f32 - 8.0) * amplitude).collect();
            for s in &mut scores[k..2 * k] {
                *s = -1e6; // row 1 of patch 0 muted
            }
            let t = Tensor::<3>::from_data(TensorData::new(scores.clone(), [kk, k, k]), &device);
            let a: Vec<f32> = fine_log_ot(t, 100).into_data().try_into_vec_as::<f32>().expect("f32");
            let b = fine_log_ot_host(&scores, k, 100);
            for (x, y) in a.iter().zip(&b) {
                assert!(x.is_finite(), "amplitude {amplitude}: {x}");
                assert!(!check || (x - y).abs() <= 1e-3 * (1.0 + y.abs()) || (*x < -1e5 && *y < -1e5), "{x} vs {y}");
            }
        }
    }

    #[test]
    fn host_coarse_sinkhorn_matches_the_tensor_version() {
        let device = Device::flex();
        let (n, m) = (6, 9);
        let scores: Vec<f32> = (0..n * m).map(|i| ((i * 53 % 31) as f32 - 15.0) * 0.3).collect();
        let t = Tensor::<2>::from_data(TensorData::new(scores.clone(), [n, m]), &device);
        let bin = Tensor::<1>::from_data(TensorData::new(vec![1.0f32], [1]), &device);
        let a: Vec<f32> = coarse_log_ot(t, bin, 100).into_data().try_into_vec_as::<f32>().expect("f32");
        let b = coarse_log_ot_host(&scores, n, m, 1.0, 100);
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-4 * (1.0 + x.abs()), "{x} vs {y}");
        }
    }

    #[test]
    fn fine_rows_and_columns_are_normalised() {
        let k = 4;
        let scores: Vec<f32> = (0..k * k).map(|i| (i as f32 * 0.9).sin() * 5.0).collect();
        let out = fine_log_ot_host(&scores, k, 200);
        let w = k + 1;
        // After the final column step every real column sums to 1 over all rows.
        for b in 0..k {
            let s: f32 = (0..w).map(|a| out[a * w + b].exp()).sum();
            assert!((s - 1.0).abs() < 1e-4, "column {b} sums to {s}");
        }
    }
}
