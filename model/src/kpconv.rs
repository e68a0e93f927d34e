//! The rigid KPConv operator (linear influence, sum aggregation) with Predator's positive-feature normaliser.

use crate::host::kpconv::conv_host;
use crate::layers::{gather_rows, host_fast_path, uniform_param};
use burn::module::Param;
use burn::prelude::*;
use cofinet::geometry::Neighbors;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Largest gathered neighbour-feature buffer of the device path, bytes.
const CHUNK_BYTES: usize = 64 << 20;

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
        let kp = self.kernel_points_host();
        let k = kp.len();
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
                for (w, p) in row[slot * k..(slot + 1) * k].iter_mut().zip(&kp) {
                    let d = [y[0] - p[0], y[1] - p[1], y[2] - p[2]];
                    let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    *w = (1.0 - dist / sigma).max(0.0);
                }
            }
        });
        out
    }

    /// The (K, 3) kernel points on the host.
    fn kernel_points_host(&self) -> Vec<[f32; 3]> {
        let kp: Vec<f32> = self.kernel_points.val().into_data().try_into_vec_as::<f32>().unwrap_or_default();
        kp.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    }

    /// Queries (M) among supports (N) with the (M, H) neighbour matrix (host copy and device copy, shadow N);
    /// x (N, C_in) -> (M, C_out). On the CPU without autodiff, influences, aggregation and the kernel
    /// weights run fused in blocks of queries (no (M, H, K) or (M, K, C) buffer); otherwise as gathers and
    /// batched matmuls on the device.
    pub fn forward(
        &self,
        q_points: &[[f32; 3]],
        s_points: &[[f32; 3]],
        neighbors: &Neighbors,
        neighbor_index: Tensor<2, Int>,
        x: Tensor<2>,
    ) -> Tensor<2> {
        let [m, h] = neighbor_index.dims();
        let [k, c_in, c_out] = self.weights.dims();
        let device = x.device();
        let weights = self.weights.val().reshape([k * c_in, c_out]); // (K * C_in, C_out)
        if host_fast_path(&device) {
            let host_x: Vec<f32> = x.into_data().try_into_vec_as::<f32>().unwrap_or_default();
            let kp = self.kernel_points_host();
            return conv_host(q_points, s_points, neighbors, &kp, self.sigma, &host_x, c_in, weights);
        }
        // Step 1: influence of every kernel point on every neighbour (host, no gradient).
        let influence = self.influence(q_points, s_points, neighbors); // (M, H, K)
        // Step 2: per kernel point, the influence-weighted sum of neighbour features, and the normaliser, in
        // row chunks so no gathered buffer exceeds ~64 MiB (wgpu refuses single buffers over 128 MiB).
        let rows = (CHUNK_BYTES / (h * c_in.max(k) * 4).max(1)).max(1);
        let (weighted, count) = aggregate_device(
            Tensor::<3>::from_data(TensorData::new(influence, [m, h, k]), &device),
            x,
            neighbor_index,
            rows,
        );
        // Step 3: the kernel weights, divided by the number of neighbours with a positive feature sum.
        weighted.matmul(weights) / count // (M, C_out)
    }
}

/// Device version of step 2 in chunks of `rows` queries: influence (M, H, K), x (N, C), index (M, H) ->
/// weighted (M, K * C) and the normaliser (M, 1).
fn aggregate_device(influence: Tensor<3>, x: Tensor<2>, index: Tensor<2, Int>, rows: usize) -> (Tensor<2>, Tensor<2>) {
    let [m, h, k] = influence.dims();
    let [_, c] = x.dims();
    let mut weighted = Vec::new();
    let mut counts = Vec::new();
    for start in (0..m).step_by(rows.max(1)) {
        let end = (start + rows).min(m);
        let nx = gather_rows(x.clone(), index.clone().slice([start..end, 0..h]), 0.0); // (r, H, C)
        counts
            .push(nx.clone().sum_dim(2).greater_elem(0.0).float().sum_dim(1).reshape([end - start, 1]).clamp_min(1.0)); // (r, 1)
        let infl = influence.clone().slice([start..end, 0..h, 0..k]); // (r, H, K)
        weighted.push(infl.swap_dims(1, 2).matmul(nx).reshape([end - start, k * c])); // (r, K * C)
    }
    (Tensor::cat(weighted, 0), Tensor::cat(counts, 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::kpconv::{Query, aggregate, aggregate_avx2, wide_lanes};
    use rand::SeedableRng;

    /// The fused host path and the chunked device path give the same convolution.
    #[test]
    fn host_and_chunked_device_paths_agree() {
        let device = Device::flex();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (n, c) = (40usize, 5usize);
        let pts: Vec<[f32; 3]> =
            (0..n).map(|i| [(i % 7) as f32 * 0.02, (i / 7) as f32 * 0.02, (i % 3) as f32 * 0.01]).collect();
        let nb = cofinet::geometry::batch_radius_neighbors(&pts, &pts, &[n], &[n], 0.0625, 12);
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
        let host: Vec<f32> = conv_host(&pts, &pts, &nb, &conv.kernel_points_host(), conv.sigma, &x, c, weights.clone())
            .into_data()
            .try_into_vec_as::<f32>()
            .expect("f32");
        // Device path with 7-row chunks (several chunks, one partial).
        let it = Tensor::<3>::from_data(TensorData::new(conv.influence(&pts, &pts, &nb), [n, nb.cols, 15]), &device);
        let (dw, dn) = aggregate_device(it, xt, idx, 7);
        let dev: Vec<f32> = (dw.matmul(weights) / dn).into_data().try_into_vec_as::<f32>().expect("f32");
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
        let nb = cofinet::geometry::batch_radius_neighbors(&pts, &pts, &[n], &[n], 0.06, 20);
        let kp: Vec<[f32; 3]> = (0..15)
            .map(|i| {
                [((i * 7 % 11) as f32 - 5.0) * 0.008, ((i * 3 % 7) as f32 - 3.0) * 0.01, ((i % 4) as f32 - 1.5) * 0.01]
            })
            .collect();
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
