//! The rigid KPConv operator (linear influence, sum aggregation) with Predator's positive-feature normaliser.

use crate::layers::{gather_rows, host_fast_path, uniform_param};
use cofinet::geometry::Neighbors;
use rayon::prelude::*;
use burn::module::Param;
use burn::prelude::*;
use rand_chacha::ChaCha8Rng;

/// One KPConv layer.
#[derive(Module, Debug)]
pub struct KPConv {
    /// (K, C_in, C_out) kernel weights.
    pub weights: Param<Tensor<3>>,
    /// (K, 3) kernel point offsets in metres, loaded from the checkpoint (not trainable).
    pub kernel_points: Param<Tensor<2>>,
    /// Influence radius sigma of each kernel point (metres).
    pub sigma: f32,
}

impl KPConv {
    /// Random weights and the given kernel points (K, 3), already scaled to metres.
    pub fn new(rng: &mut ChaCha8Rng, kernel_points: Tensor<2>, c_in: usize, c_out: usize, sigma: f32) -> Self {
        let [k, _] = kernel_points.dims();
        let device = kernel_points.device();
        let bound = 1.0 / ((k * c_in) as f32).sqrt();
        Self {
            weights: uniform_param(rng, [k, c_in, c_out], bound, &device),
            kernel_points: Param::from_tensor(kernel_points).set_require_grad(false),
            sigma,
        }
    }

    /// Kernel-point influences on the host: for query m, neighbour slot h and kernel point k,
    /// max(0, 1 - |(s_h - q_m) - k| / sigma), zero for shadow slots. Points and kernel points carry no
    /// gradient, so this needs no autodiff. Returns (M * H * K) values, row-major.
    fn influence(&self, q_points: &[[f32; 3]], s_points: &[[f32; 3]], neighbors: &Neighbors) -> Vec<f32> {
        let kp: Vec<f32> = self.kernel_points.val().into_data().try_into_vec_as::<f32>().unwrap_or_default();
        let k = kp.len() / 3;
        let (h, shadow, sigma) = (neighbors.cols, neighbors.shadow, self.sigma);
        let mut out = vec![0.0f32; neighbors.rows * h * k];
        out.par_chunks_mut(h * k).enumerate().for_each(|(m, row)| {
            let q = q_points[m];
            for (slot, &j) in neighbors.row(m).iter().enumerate() {
                if j == shadow {
                    continue;
                }
                let s = s_points[j as usize];
                let y = [s[0] - q[0], s[1] - q[1], s[2] - q[2]];
                for (kk, w) in row[slot * k..(slot + 1) * k].iter_mut().enumerate() {
                    let d = [y[0] - kp[3 * kk], y[1] - kp[3 * kk + 1], y[2] - kp[3 * kk + 2]];
                    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    *w = (1.0 - dist / sigma).max(0.0);
                }
            }
        });
        out
    }

    /// Queries (M) among supports (N) with the (M, H) neighbour matrix (host copy and device copy, shadow N);
    /// x (N, C_in) -> (M, C_out). On the CPU without autodiff the neighbour aggregation runs as one fused
    /// host loop that skips zero influences; otherwise as gathers and batched matmuls on the device.
    pub fn forward(&self, q_points: &[[f32; 3]], s_points: &[[f32; 3]], neighbors: &Neighbors, neighbor_index: Tensor<2, Int>, x: Tensor<2>) -> Tensor<2> {
        let [m, h] = neighbor_index.dims();
        let [k, c_in, c_out] = self.weights.dims();
        let device = x.device();
        // Step 1: influence of every kernel point on every neighbour (host, no gradient).
        let influence = self.influence(q_points, s_points, neighbors); // (M, H, K)
        // Step 2: per kernel point, the influence-weighted sum of neighbour features, and the normaliser.
        let (weighted, count) = if host_fast_path(&device) {
            let host_x: Vec<f32> = x.into_data().try_into_vec_as::<f32>().unwrap_or_default();
            let (w, n) = aggregate_host(&influence, neighbors, k, &host_x, c_in);
            (Tensor::<2>::from_data(TensorData::new(w, [m, k * c_in]), &device), Tensor::<2>::from_data(TensorData::new(n, [m, 1]), &device))
        } else {
            let influence = Tensor::<3>::from_data(TensorData::new(influence, [m, h, k]), &device); // (M, H, K)
            let nx = gather_rows(x, neighbor_index, 0.0); // (M, H, C_in)
            let count = nx.clone().sum_dim(2).greater_elem(0.0).float().sum_dim(1).reshape([m, 1]).clamp_min(1.0); // (M, 1)
            (influence.swap_dims(1, 2).matmul(nx).reshape([m, k * c_in]), count) // (M, K * C_in)
        };
        // Step 3: the kernel weights, divided by the number of neighbours with a positive feature sum.
        weighted.matmul(self.weights.val().reshape([k * c_in, c_out])) / count // (M, C_out)
    }
}

/// Host version of step 2: for every query, sum_h influence[h, k] * x[neighbour h] per kernel point k
/// (zero influences skipped), and max(1, #neighbours whose feature sum is > 0). Returns (M * K * C) and (M).
fn aggregate_host(influence: &[f32], neighbors: &Neighbors, k: usize, x: &[f32], c: usize) -> (Vec<f32>, Vec<f32>) {
    let positive: Vec<bool> = x.chunks_exact(c).map(|row| row.iter().sum::<f32>() > 0.0).collect();
    let (h, shadow) = (neighbors.cols, neighbors.shadow);
    let mut out = vec![0.0f32; neighbors.rows * k * c];
    let count: Vec<f32> = out
        .par_chunks_mut(k * c)
        .enumerate()
        .map(|(m, acc)| {
            let mut n = 0usize;
            for (slot, &j) in neighbors.row(m).iter().enumerate() {
                if j == shadow {
                    continue;
                }
                let j = j as usize;
                n += positive[j] as usize;
                let row = &x[j * c..(j + 1) * c];
                for (kk, &w) in influence[(m * h + slot) * k..(m * h + slot + 1) * k].iter().enumerate() {
                    if w != 0.0 {
                        for (a, &v) in acc[kk * c..(kk + 1) * c].iter_mut().zip(row) {
                            *a += w * v;
                        }
                    }
                }
            }
            n.max(1) as f32
        })
        .collect();
    (out, count)
}
