//! The host (CPU inference) KPConv: influences, neighbour aggregation and kernel weights fused in blocks of
//! queries, with an AVX2 + FMA build of the aggregation picked at run time. The burn module is
//! `crate::kpconv::KPConv`, which calls this on the CPU without autodiff.

use crate::host::dense::{RhsLayout, Rows, matmul};
use crate::host::wide_lanes;
use crate::kpconv::Neighborhood;
use rayon::prelude::*;

/// Queries per block of the host path: the block's (rows, K * C) aggregation buffer stays near 4 MiB, so it
/// is reused from the heap instead of being mapped and unmapped by the allocator at every layer.
pub(crate) fn block_rows(k: usize, c: usize) -> usize {
    ((4 << 20) / (k * c * 4).max(1)).clamp(64, 8192)
}

/// The host (inference) KPConv: for each block of queries, the influence-weighted neighbour sums per kernel
/// point (influences computed on the fly, zero ones skipped), one matmul with the kernel weights written
/// straight into the output rows, and the division by max(1, #neighbours whose feature sum is > 0).
/// x (N, C) on the supports; `weights` (K * C, C_out) row-major; returns (M, C_out).
pub(crate) fn conv_host(
    hood: &Neighborhood<'_>,
    kernel: &[[f32; 3]],
    sigma: f32,
    x: &Rows,
    weights: &[f32],
    c_out: usize,
) -> Rows {
    let (neighbors, c, k) = (hood.neighbors, x.width, kernel.len());
    let kc = k * c;
    let positive: Vec<bool> = x.data.chunks_exact(c.max(1)).map(|row| row.iter().sum::<f32>() > 0.0).collect();
    let kp = &KernelPoints::new(kernel);
    let rows = block_rows(k, c);
    let wide = wide_lanes();
    let mut out = vec![0.0f32; neighbors.rows * c_out];
    let mut acc = vec![0.0f32; rows.min(neighbors.rows) * kc];
    for start in (0..neighbors.rows).step_by(rows) {
        let end = (start + rows).min(neighbors.rows);
        // Step 1: aggregation of the block, (r, K * C), and its normalisers.
        let acc = &mut acc[..(end - start) * kc];
        acc.fill(0.0);
        let counts: Vec<f32> = acc
            .par_chunks_mut(kc.max(1))
            .enumerate()
            .map(|(i, acc)| {
                let m = start + i;
                let query = Query { q: hood.queries[m], row: neighbors.row(m), shadow: neighbors.shadow };
                if wide {
                    // SAFETY: `wide` is true only where the CPU has AVX2 and FMA.
                    #[cfg(target_arch = "x86_64")]
                    return unsafe { aggregate_avx2(&query, hood.supports, &x.data, c, kp, sigma, &positive, acc) };
                }
                aggregate(&query, hood.supports, &x.data, c, kp, sigma, &positive, acc)
            })
            .collect();
        // Step 2: kernel weights, (r, K * C) x (K * C, C_out), into the block's output rows; the normaliser.
        let y = &mut out[start * c_out..end * c_out];
        matmul(y, acc, kc, weights, c_out, RhsLayout::RowMajor);
        y.par_chunks_mut(c_out.max(1)).zip(&counts).for_each(|(row, &n)| row.iter_mut().for_each(|v| *v /= n));
    }
    Rows { data: out, width: c_out }
}

/// One query of the host KPConv: its position, its neighbour row and the shadow index.
pub(crate) struct Query<'a> {
    pub q: [f32; 3],
    pub row: &'a [u32],
    pub shadow: u32,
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
    kp: &KernelPoints,
    sigma: f32,
    positive: &[bool],
    acc: &mut [f32],
) -> f32 {
    aggregate(query, s_points, x, c, kp, sigma, positive, acc)
}

/// Kernel points in structure-of-arrays form, padded to whole blocks of [`KernelPoints::BLOCK`] with points
/// that no neighbour reaches, so the influences of one neighbour on a block are computed lane by lane.
pub(crate) struct KernelPoints {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
}

impl KernelPoints {
    /// Kernel points per block of influences: two 256-bit lanes of f32.
    pub const BLOCK: usize = 16;
    /// Coordinate of the padding points (metres): no kernel reaches that far.
    const PAD: f32 = 1e6;

    /// The (K, 3) kernel points.
    pub fn new(kp: &[[f32; 3]]) -> Self {
        let padded = kp.len().div_ceil(Self::BLOCK) * Self::BLOCK;
        let axis = |a: usize| (0..padded).map(|i| kp.get(i).map_or(Self::PAD, |p| p[a])).collect();
        Self { x: axis(0), y: axis(1), z: axis(2) }
    }
}

/// The influence-weighted neighbour sums of one query into `acc` (K * C): for each neighbour and each kernel
/// point within sigma, acc[k] += (1 - |y - k| / sigma) * x[neighbour]. The influences of a neighbour on a
/// block of kernel points are computed together (lanes), then each non-zero one adds the neighbour's
/// feature row. Returns max(1, #neighbours whose feature sum is > 0), the normaliser.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn aggregate(
    query: &Query<'_>,
    s_points: &[[f32; 3]],
    x: &[f32],
    c: usize,
    kp: &KernelPoints,
    sigma: f32,
    positive: &[bool],
    acc: &mut [f32],
) -> f32 {
    const B: usize = KernelPoints::BLOCK;
    let q = query.q;
    let sigma2 = sigma * sigma;
    let k = acc.len() / c.max(1);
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
        for (block, ((bx, by), bz)) in
            kp.x.chunks_exact(B).zip(kp.y.chunks_exact(B)).zip(kp.z.chunks_exact(B)).enumerate()
        {
            // Influences of this neighbour on the block, lane by lane: (B,), and the lanes within sigma.
            let mut w = [0.0f32; B];
            let mut hits = 0u32;
            for l in 0..B {
                let d = [y[0] - bx[l], y[1] - by[l], y[2] - bz[l]];
                let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                w[l] = if d2 < sigma2 { 1.0 - d2.sqrt() / sigma } else { 0.0 };
                hits |= u32::from(d2 < sigma2) << l;
            }
            let base = block * B;
            if c == 1 {
                // One channel: every kernel point of the block at once, without a branch per lane.
                let lanes = B.min(k.saturating_sub(base));
                for (a, &wl) in acc[base..base + lanes].iter_mut().zip(&w) {
                    *a += wl * row[0];
                }
                continue;
            }
            // Wider rows: only the kernel points within sigma add the row (one branch per hit, not per lane).
            while hits != 0 {
                let l = hits.trailing_zeros() as usize;
                hits &= hits - 1;
                let kk = base + l;
                if kk >= k {
                    break;
                }
                for (a, &v) in acc[kk * c..(kk + 1) * c].iter_mut().zip(row) {
                    *a += w[l] * v;
                }
            }
        }
    }
    n.max(1) as f32
}
