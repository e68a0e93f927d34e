//! The rigid KPConv operator (linear influence, sum aggregation) with Predator's positive-feature normaliser.

use crate::layers::{gather_rows, uniform_param};
use burn::module::Param;
use burn::prelude::*;
use rand_chacha::ChaCha8Rng;

/// Coordinate of the virtual shadow support point (far from everything, so its influence is 0).
const SHADOW_COORD: f32 = 1e6;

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

    /// q_points (M, 3), s_points (N, 3), neighbors (M, H) with shadow N, x (N, C_in) -> (M, C_out).
    pub fn forward(&self, q_points: Tensor<2>, s_points: Tensor<2>, neighbors: Tensor<2, Int>, x: Tensor<2>) -> Tensor<2> {
        let [m, h] = neighbors.dims();
        let [k, c_in, c_out] = self.weights.dims();
        // Step 1: neighbour offsets relative to each query point.
        let offsets = gather_rows(s_points, neighbors.clone(), SHADOW_COORD) - q_points.unsqueeze_dim::<3>(1); // (M, H, 3)
        // Step 2: linear influence of every kernel point on every neighbour.
        let kp = self.kernel_points.val().reshape([1, 1, k, 3]);
        let d2 = (offsets.unsqueeze_dim::<4>(2) - kp).powi_scalar(2).sum_dim(3).squeeze_dim::<3>(3); // (M, H, K)
        let influence = (-(d2.sqrt() / self.sigma as f64) + 1.0).clamp_min(0.0); // (M, H, K)
        // Step 3: neighbour features, weighted per kernel point, then the kernel weights.
        let nx = gather_rows(x, neighbors, 0.0); // (M, H, C_in)
        let weighted = influence.swap_dims(1, 2).matmul(nx.clone()); // (M, K, C_in)
        let out = weighted.reshape([m, k * c_in]).matmul(self.weights.val().reshape([k * c_in, c_out])); // (M, C_out)
        // Step 4: divide by the number of neighbours whose feature sum is positive (at least 1).
        let count = nx.sum_dim(2).greater_elem(0.0).float().sum_dim(1).reshape([m, 1]).clamp_min(1.0); // (M, 1)
        let _ = h;
        out / count
    }
}
