//! The host (CPU inference) KPConv: influences, neighbour aggregation and kernel weights fused in blocks of
//! queries, with an AVX2 + FMA build of the aggregation picked at run time. The burn module is
//! `crate::kpconv::KPConv`, which calls this on the CPU without autodiff.

use burn::prelude::*;
use cofinet::geometry::Neighbors;
use rayon::prelude::*;

/// Queries per block of the host path: the block's (rows, K * C) aggregation buffer stays near 4 MiB, so it
/// is reused from the heap instead of being mapped and unmapped by the allocator at every layer.
pub(crate) fn block_rows(k: usize, c: usize) -> usize {
    ((4 << 20) / (k * c * 4).max(1)).clamp(64, 8192)
}

/// The host (inference) KPConv: for each block of queries, the influence-weighted neighbour sums per kernel
/// point (influences computed on the fly, zero ones skipped), one matmul with the kernel weights, and the
/// division by max(1, #neighbours whose feature sum is > 0). x is (N, C) row-major; returns (M, C_out).
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv_host(
    q_points: &[[f32; 3]],
    s_points: &[[f32; 3]],
    neighbors: &Neighbors,
    kp: &[[f32; 3]],
    sigma: f32,
    x: &[f32],
    c: usize,
    weights: Tensor<2>,
) -> Tensor<2> {
    let device = weights.device();
    let [kc, c_out] = weights.dims();
    let k = kp.len();
    let positive: Vec<bool> = x.chunks_exact(c.max(1)).map(|row| row.iter().sum::<f32>() > 0.0).collect();
    let rows = block_rows(k, c);
    let wide = wide_lanes();
    let mut out: Vec<f32> = Vec::with_capacity(neighbors.rows * c_out);
    for start in (0..neighbors.rows).step_by(rows) {
        let end = (start + rows).min(neighbors.rows);
        // Step 1: aggregation of the block, (r, K * C), and its normalisers.
        let mut acc = vec![0.0f32; (end - start) * kc];
        let counts: Vec<f32> = acc
            .par_chunks_mut(kc)
            .enumerate()
            .map(|(i, acc)| {
                let m = start + i;
                let query = Query { q: q_points[m], row: neighbors.row(m), shadow: neighbors.shadow };
                if wide {
                    // SAFETY: `wide` is true only where the CPU has AVX2 and FMA.
                    #[cfg(target_arch = "x86_64")]
                    return unsafe { aggregate_avx2(&query, s_points, x, c, kp, sigma, &positive, acc) };
                }
                aggregate(&query, s_points, x, c, kp, sigma, &positive, acc)
            })
            .collect();
        // Step 2: kernel weights, (r, K * C) x (K * C, C_out), then the normaliser.
        let y = Tensor::<2>::from_data(TensorData::new(acc, [end - start, kc]), &device).matmul(weights.clone());
        let y = crate::readback::to_host(y);
        out.extend(y.chunks_exact(c_out).zip(&counts).flat_map(|(row, &n)| row.iter().map(move |v| v / n)));
    }
    Tensor::from_data(TensorData::new(out, [neighbors.rows, c_out]), &device)
}

/// One query of the host KPConv: its position, its neighbour row and the shadow index.
pub(crate) struct Query<'a> {
    pub q: [f32; 3],
    pub row: &'a [u32],
    pub shadow: u32,
}

/// Whether the aggregation may use 256-bit lanes (AVX2 + FMA, detected at run time; the crate is built for
/// baseline x86-64, whose 128-bit lanes halve the throughput of the per-channel sums).
pub(crate) fn wide_lanes() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`aggregate`] compiled for AVX2 + FMA (the same operations in the same order, so the same result).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn aggregate_avx2(
    query: &Query<'_>,
    s_points: &[[f32; 3]],
    x: &[f32],
    c: usize,
    kp: &[[f32; 3]],
    sigma: f32,
    positive: &[bool],
    acc: &mut [f32],
) -> f32 {
    aggregate(query, s_points, x, c, kp, sigma, positive, acc)
}

/// The influence-weighted neighbour sums of one query into `acc` (K * C): for each neighbour and each kernel
/// point within sigma, acc[k] += (1 - |y - k| / sigma) * x[neighbour]. Returns max(1, #neighbours whose
/// feature sum is > 0), the normaliser.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn aggregate(
    query: &Query<'_>,
    s_points: &[[f32; 3]],
    x: &[f32],
    c: usize,
    kp: &[[f32; 3]],
    sigma: f32,
    positive: &[bool],
    acc: &mut [f32],
) -> f32 {
    let q = query.q;
    let sigma2 = sigma * sigma;
    let mut n = 0usize;
    for &j in query.row {
        if j == query.shadow {
            continue;
        }
        let j = j as usize;
        n += positive[j] as usize;
        let s = s_points[j];
        let y = [s[0] - q[0], s[1] - q[1], s[2] - q[2]];
        let row = &x[j * c..(j + 1) * c];
        for (kk, p) in kp.iter().enumerate() {
            let d = [y[0] - p[0], y[1] - p[1], y[2] - p[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if d2 >= sigma2 {
                continue;
            }
            let w = 1.0 - d2.sqrt() / sigma;
            for (a, &v) in acc[kk * c..(kk + 1) * c].iter_mut().zip(row) {
                *a += w * v;
            }
        }
    }
    n.max(1) as f32
}
