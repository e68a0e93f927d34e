//! Log-domain optimal transport: the coarse SuperGlue-style solver with a learnable slack (dustbin) score and
//! marginals, and the fine RPM-Net-style normalisation with a fixed zero slack row and column.

use burn::prelude::*;

/// Numerically stable log-sum-exp along `dim`, keeping the dimension.
pub fn logsumexp<const D: usize>(x: Tensor<D>, dim: usize) -> Tensor<D> {
    let m = x.clone().max_dim(dim).detach();
    (x - m.clone()).exp().sum_dim(dim).log() + m
}

/// Coarse OT (ARCHITECTURE.md section 5). scores (n, m), bin_score (1) -> log matrix (n+1, m+1) shifted by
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

/// Fine OT (ARCHITECTURE.md section 9). scores (K, k, k), muted entries already set -> log matrix
/// (K, k+1, k+1). Slack row, column and corner are 0; rows 0..k are normalised over all k+1 columns, then
/// columns 0..k over all k+1 rows, `iters` times; the slack row and column are never normalised themselves.
pub fn fine_log_ot(scores: Tensor<3>, iters: usize) -> Tensor<3> {
    let [b, k, _] = scores.dims();
    let device = scores.device();
    // Step 1: zero slack column and row.
    let z = Tensor::cat(vec![scores, Tensor::zeros([b, k, 1], &device)], 2); // (K, k, k+1)
    let z = Tensor::cat(vec![z, Tensor::zeros([b, 1, k + 1], &device)], 1); // (K, k+1, k+1)
    let rows = z.clone().slice([0..b, 0..k, 0..k + 1]); // (K, k, k+1)
    let cols = z.clone().slice([0..b, 0..k + 1, 0..k]); // (K, k+1, k)
    // Step 2: potentials; the slack row's u and the slack column's v stay 0.
    let zero_u = Tensor::<3>::zeros([b, 1, 1], &device);
    let mut u = Tensor::<3>::zeros([b, k + 1, 1], &device);
    let mut v = Tensor::<3>::zeros([b, 1, k + 1], &device);
    for _ in 0..iters {
        let ur = -logsumexp(rows.clone() + v.clone(), 2); // (K, k, 1)
        u = Tensor::cat(vec![ur, zero_u.clone()], 1);
        let vc = -logsumexp(cols.clone() + u.clone(), 1); // (K, 1, k)
        v = Tensor::cat(vec![vc, zero_u.clone()], 2);
    }
    z + u + v
}
