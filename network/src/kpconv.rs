//! The rigid KPConv operator (linear influence, sum aggregation) with Predator's positive-feature normaliser.

use crate::host::dense::Rows;
use crate::host::kpconv::conv_host;
use crate::layers::{device_rows, gather_rows, host_fast_path, uniform_param};
use crate::readback::to_host;
use burn::module::Param;
use burn::prelude::*;
use cofinet_geometry::cloud::Neighbors;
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

    /// The (K, 3) kernel points on the host (the CPU path only: the device path keeps them on the device).
    fn kernel_points_host(&self) -> Vec<[f32; 3]> {
        let kp = to_host(self.kernel_points.val());
        kp.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    }

    /// x (N, C_in) on the supports of `hood` -> (M, C_out) on its queries. On the CPU without autodiff,
    /// influences, aggregation and the kernel weights run fused in blocks of queries on the host (no (M, H, K)
    /// or (M, K, C) buffer); otherwise everything stays on the device, in row chunks (see [`device_rows`]).
    pub fn forward(&self, hood: &Neighborhood<'_>, x: Tensor<2>) -> Tensor<2> {
        let [k, c_in, c_out] = self.weights.dims();
        let device = x.device();
        if host_fast_path(&device) {
            return self.forward_host(hood, &Rows::from_tensor(x)).into_tensor(&device);
        }
        let weights = self.weights.val().reshape([k * c_in, c_out]); // (K * C_in, C_out)
        let [_, h] = hood.index.dims();
        self.forward_device(hood, x, weights, device_rows((h * (3 * k).max(c_in)).max(k * c_in)))
    }

    /// The host version (see [`conv_host`]): x (N, C_in) on the supports -> (M, C_out) on the queries.
    pub(crate) fn forward_host(&self, hood: &Neighborhood<'_>, x: &Rows) -> Rows {
        let [_, _, c_out] = self.weights.dims();
        let weights = to_host(self.weights.val()); // (K * C_in, C_out)
        conv_host(hood, &self.kernel_points_host(), self.sigma, x, &weights, c_out)
    }

    /// The device path in chunks of `rows` queries: influences, gathered features (r, H, C_in), their
    /// influence-weighted sums (r, K * C_in) and the kernel weights, one chunk at a time.
    fn forward_device(&self, hood: &Neighborhood<'_>, x: Tensor<2>, weights: Tensor<2>, rows: usize) -> Tensor<2> {
        let [m, h] = hood.index.dims();
        let [k, c_in, _] = self.weights.dims();
        let chunks = (0..m)
            .step_by(rows.max(1))
            .map(|start| {
                let end = (start + rows).min(m);
                let index = hood.index.clone().slice([start..end, 0..h]); // (r, H)
                let queries = hood.query_points.clone().slice([start..end, 0..3]); // (r, 3)
                let influence = self.influence_device(queries, hood.support_points.clone(), index.clone()); // (r, H, K)
                let nx = gather_rows(x.clone(), index, 0.0); // (r, H, C_in)
                // The normaliser: neighbours with a positive feature sum, at least 1.
                let count = nx.clone().sum_dim(2).greater_elem(0.0).float().sum_dim(1).reshape([end - start, 1]);
                let weighted = influence.swap_dims(1, 2).matmul(nx).reshape([end - start, k * c_in]); // (r, K * C_in)
                weighted.matmul(weights.clone()) / count.clamp_min(1.0) // (r, C_out)
            })
            .collect();
        Tensor::cat(chunks, 0) // (M, C_out)
    }

    /// Kernel-point influences on the device for a chunk of queries (r, 3) with their neighbour indices
    /// (r, H) into the supports (N, 3): max(0, 1 - |(s_h - q) - k| / sigma), (r, H, K). Shadow slots gather a
    /// point [`SHADOW_COORD`] metres away, whose influence is 0. Points carry no gradient.
    fn influence_device(&self, queries: Tensor<2>, supports: Tensor<2>, index: Tensor<2, Int>) -> Tensor<3> {
        let [r, h] = index.dims();
        let [k, _] = self.kernel_points.dims();
        let neighbours = gather_rows(supports, index, SHADOW_COORD); // (r, H, 3)
        let offsets = neighbours - queries.unsqueeze_dim::<3>(1); // (r, H, 3)
        let kernel = self.kernel_points.val().reshape([1, 1, k, 3]); // (1, 1, K, 3)
        let d = offsets.unsqueeze_dim::<4>(2) - kernel; // (r, H, K, 3)
        let dist = d.powi_scalar(2).sum_dim(3).sqrt().reshape([r, h, k]); // (r, H, K)
        (dist.div_scalar(self.sigma).neg() + 1.0).clamp_min(0.0)
    }
}

/// Coordinate of the shadow support point on the device path (as the reference's shadow points): far enough
/// from every real point that no kernel point reaches it.
const SHADOW_COORD: f32 = 1e6;

/// The queries, supports and (M, H) neighbour matrix of one convolution or pooling, on the host (for the
/// CPU kernels) and on the device: queries (M, 3), supports (N, 3), indices (M, H) with shadow N.
#[derive(Debug, Clone)]
pub struct Neighborhood<'a> {
    /// Query points, host.
    pub queries: &'a [[f32; 3]],
    /// Support points, host.
    pub supports: &'a [[f32; 3]],
    /// Neighbour matrix, host.
    pub neighbors: &'a Neighbors,
    /// (M, 3) query points, device.
    pub query_points: Tensor<2>,
    /// (N, 3) support points, device.
    pub support_points: Tensor<2>,
    /// (M, H) neighbour indices, device.
    pub index: Tensor<2, Int>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::kpconv::{KernelPoints, Query, aggregate, aggregate_avx2};
    use crate::host::wide_lanes;
    use rand::SeedableRng;

    /// The fused host path and the chunked device path give the same convolution.
    #[test]
    fn host_and_chunked_device_paths_agree() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (n, c) = (40usize, 5usize);
        let pts: Vec<[f32; 3]> =
            (0..n).map(|i| [(i % 7) as f32 * 0.02, (i / 7) as f32 * 0.02, (i % 3) as f32 * 0.01]).collect();
        let nb = cofinet_geometry::cloud::batch_radius_neighbors(&pts, &pts, &[n], &[n], 0.0625, 12);
        let kp = Tensor::<2>::from_data(
            TensorData::new((0..45).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.008).collect::<Vec<f32>>(), [15, 3]),
            &device,
        );
        let conv = KPConv::new(&mut rng, kp, c, 3, 0.05);
        let x: Vec<f32> = (0..n * c).map(|i| ((i * 13 % 17) as f32 - 8.0) * 0.1).collect();
        let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [n, c]), &device);
        let idx = Tensor::<2, Int>::from_data(
            TensorData::new(nb.data.iter().map(|&v| v as i32).collect::<Vec<i32>>(), [nb.rows, nb.cols]),
            &device,
        );
        let weights = conv.weights.val().reshape([15 * c, 3]);
        let hood = Neighborhood {
            queries: &pts,
            supports: &pts,
            neighbors: &nb,
            query_points: crate::inputs::points_tensor(&pts, &device),
            support_points: crate::inputs::points_tensor(&pts, &device),
            index: idx,
        };
        let host = conv.forward_host(&hood, &Rows { data: x.clone(), width: c }).data;
        // Device path (influences on the device too) with 7-row chunks: several chunks, one partial.
        let dev: Vec<f32> =
            conv.forward_device(&hood, xt, weights, 7).into_data().try_into_vec_as::<f32>().expect("f32");
        assert!(nb.data.contains(&nb.shadow), "the case has shadow slots");
        assert_eq!(host.len(), n * 3);
        assert!(host.iter().any(|v| v.abs() > 1e-3), "the test case has non-zero outputs");
        for (a, b) in host.iter().zip(&dev) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    /// The AVX2 build of the aggregation gives bit-identical sums and normalisers (same operations, same
    /// order; Rust never fuses a multiply and an add on its own). Skips, saying so, without AVX2 + FMA.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn wide_aggregation_is_bit_identical() {
        if !wide_lanes() {
            eprintln!("skipped: this CPU has no AVX2 + FMA");
            return;
        }
        let (n, c) = (60usize, 37usize); // an odd width exercises the loop tails
        let pts: Vec<[f32; 3]> =
            (0..n).map(|i| [(i % 5) as f32 * 0.017, (i / 5) as f32 * 0.013, (i * 7 % 11) as f32 * 0.009]).collect();
        let nb = cofinet_geometry::cloud::batch_radius_neighbors(&pts, &pts, &[n], &[n], 0.06, 20);
        let kp: Vec<[f32; 3]> = (0..15)
            .map(|i| {
                [((i * 7 % 11) as f32 - 5.0) * 0.008, ((i * 3 % 7) as f32 - 3.0) * 0.01, ((i % 4) as f32 - 1.5) * 0.01]
            })
            .collect();
        let kp = KernelPoints::new(&kp);
        let x: Vec<f32> = (0..n * c).map(|i| ((i * 13 % 17) as f32 - 8.0) * 0.1).collect();
        let positive: Vec<bool> = x.chunks_exact(c).map(|r| r.iter().sum::<f32>() > 0.0).collect();
        let mut nonzero = 0;
        for m in 0..n {
            let query = Query { q: pts[m], row: nb.row(m), shadow: nb.shadow };
            let (mut a, mut b) = (vec![0.0f32; 15 * c], vec![0.0f32; 15 * c]);
            let na = aggregate(&query, &pts, &x, c, &kp, 0.05, &positive, &mut a);
            // SAFETY: checked above that the CPU has AVX2 and FMA.
            let nb_ = unsafe { aggregate_avx2(&query, &pts, &x, c, &kp, 0.05, &positive, &mut b) };
            assert_eq!(na, nb_);
            assert!(a.iter().zip(&b).all(|(u, v)| u.to_bits() == v.to_bits()), "query {m} differs");
            nonzero += a.iter().filter(|v| **v != 0.0).count();
        }
        assert!(nonzero > 100, "the case has non-zero sums ({nonzero})");
    }
}
