//! The paper's losses: L_c = -sum W' log S' / sum W' (coarse) and L_f = -sum B~ log S~ / sum B~ (fine), with
//! 0 log 0 = 0 (the log matrices are finite, so zero weights contribute exactly 0 and no gradient).

use crate::overlap::CoarseWeights;
use burn::prelude::*;

/// -sum(w * log_p) / w_sum, a (1) tensor.
pub fn weighted_nll<const D: usize>(log_p: Tensor<D>, w: Tensor<D>, w_sum: f32) -> Tensor<1> {
    (w * log_p).sum().neg() / w_sum as f64
}

/// Coarse loss from the (n+1, m+1) log confidence matrix; `None` when W' is all zero.
pub fn coarse_loss(log_ot: Tensor<2>, w: &CoarseWeights) -> Option<Tensor<1>> {
    let sum = w.sum();
    if sum <= 0.0 {
        return None;
    }
    let device = log_ot.device();
    let wt = Tensor::<2>::from_data(TensorData::new(w.w.clone(), [w.n + 1, w.m + 1]), &device); // (n+1, m+1)
    Some(weighted_nll(log_ot, wt, sum))
}

/// Fine loss from the (K, k+1, k+1) log matrices and B~ (same layout); `None` when B~ is all zero.
pub fn fine_loss(log_ot: Tensor<3>, b: &[f32]) -> Option<Tensor<1>> {
    let sum: f32 = b.iter().sum();
    if sum <= 0.0 {
        return None;
    }
    let dims = log_ot.dims();
    let device = log_ot.device();
    let bt = Tensor::<3>::from_data(TensorData::new(b.to_vec(), dims), &device); // (K, k+1, k+1)
    Some(weighted_nll(log_ot, bt, sum))
}

/// The host value of a one-element tensor (NaN if it cannot be read).
pub fn scalar(t: &Tensor<1>) -> f32 {
    t.clone().into_data().try_into_vec_as::<f32>().ok().and_then(|v| v.first().copied()).unwrap_or(f32::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cofinet_network::sinkhorn::{coarse_log_ot, fine_log_ot};

    fn matrix(n: usize, f: impl Fn(usize, usize) -> f32) -> Vec<f32> {
        (0..n * n).map(|e| f(e / n, e % n)).collect()
    }

    #[test]
    fn coarse_loss_is_minimal_for_perfect_matches() {
        let dev = Device::flex();
        let n = 4;
        // W' = identity on the real block (full overlap of node i with node i), slack 0.
        let mut w = vec![0f32; (n + 1) * (n + 1)];
        (0..n).for_each(|i| w[i * (n + 1) + i] = 1.0);
        let w = CoarseWeights { n, m: n, w };
        let loss = |scores: Vec<f32>| {
            let s = Tensor::<2>::from_data(TensorData::new(scores, [n, n]), &dev);
            let log_ot = coarse_log_ot(s, Tensor::from_data([0.0f32], &dev), 100);
            scalar(&coarse_loss(log_ot, &w).expect("weights"))
        };
        // Perfect: confident diagonal -> S'(i, i) -> 1, loss -> 0 (the minimum of a NLL with unit rows).
        let perfect = loss(matrix(n, |i, j| if i == j { 20.0 } else { -20.0 }));
        let uniform = loss(vec![0.0; n * n]);
        let swapped = loss(matrix(n, |i, j| if i == n - 1 - j { 20.0 } else { -20.0 }));
        assert!(perfect.abs() < 2e-2, "perfect {perfect}"); // 0 in the limit; 100 Sinkhorn iterations get close
        assert!(uniform > 1.0 && swapped > uniform, "uniform {uniform} swapped {swapped}");
    }

    #[test]
    fn fine_loss_is_minimal_for_perfect_matches_and_ignores_padding() {
        let dev = Device::flex();
        let k = 3;
        let w = k + 1;
        // B~: slots 0, 1 match their twins, slot 2 of src is padding (row zero), tgt slot 2 unmatched -> slack row.
        let mut b = vec![0f32; w * w];
        b[0] = 1.0;
        b[w + 1] = 1.0;
        b[k * w + 2] = 1.0;
        let loss = |scores: Vec<f32>| {
            let s = Tensor::<3>::from_data(TensorData::new(scores, [1, k, k]), &dev);
            scalar(&fine_loss(fine_log_ot(s, 100), &b).expect("targets"))
        };
        let perfect = loss(matrix(k, |i, j| if i == j && i < 2 { 20.0 } else { -20.0 }));
        let swapped = loss(matrix(k, |i, j| if i + j == 1 { 20.0 } else { -20.0 }));
        assert!(perfect.abs() < 2e-2, "perfect {perfect}"); // 0 in the limit; 100 Sinkhorn iterations get close
        assert!(swapped > 5.0, "swapped {swapped}");
        assert!(fine_loss(Tensor::zeros([1, w, w], &dev), &vec![0.0; w * w]).is_none());
    }
}
