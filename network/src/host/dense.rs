//! Row-major feature matrices on the host and the dense operations of the CPU inference path: matmul
//! (gemm), the InstanceNorm over stacked rows with its LeakyReLU fused, and the residual sum. The encoder
//! runs its blocks on these so each layer writes one buffer instead of one per tensor operation.

use burn::prelude::*;
use rayon::prelude::*;

/// A (N, C) feature matrix, row-major, on the host.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Rows {
    /// N * C values.
    pub data: Vec<f32>,
    /// C.
    pub width: usize,
}

impl Rows {
    /// The rows of a (N, C) tensor, read back to the host.
    pub fn from_tensor(t: Tensor<2>) -> Self {
        let [_, width] = t.dims();
        Self { data: crate::readback::to_host(t), width }
    }

    /// A (N, C) tensor of these rows.
    pub fn into_tensor(self, device: &Device) -> Tensor<2> {
        let n = self.len();
        Tensor::from_data(TensorData::new(self.data, [n, self.width]), device)
    }

    /// N.
    pub fn len(&self) -> usize {
        self.data.len() / self.width.max(1)
    }
}

/// How the right-hand side of [`matmul`] is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RhsLayout {
    /// (K, N) row-major.
    RowMajor,
    /// Its transpose, (N, K) row-major (a torch `nn.Linear` weight).
    Transposed,
}

/// Products of at least this many multiply-adds are split over the rayon threads.
const PARALLEL_MULTIPLY_ADDS: usize = 1 << 21;

/// dst (M, N) = lhs (M, K) x rhs (K, N), all row-major except `rhs` as `layout` says; large products are
/// split over the rayon threads.
pub(crate) fn matmul(dst: &mut [f32], lhs: &[f32], k: usize, rhs: &[f32], n: usize, layout: RhsLayout) {
    product(dst, lhs, k, rhs, n, layout, true);
}

/// [`matmul`] on the calling thread alone, for products computed many at a time in parallel jobs.
pub(crate) fn matmul_serial(dst: &mut [f32], lhs: &[f32], k: usize, rhs: &[f32], n: usize, layout: RhsLayout) {
    product(dst, lhs, k, rhs, n, layout, false);
}

fn product(dst: &mut [f32], lhs: &[f32], k: usize, rhs: &[f32], n: usize, layout: RhsLayout, may_split: bool) {
    let m = lhs.len() / k.max(1);
    assert!(lhs.len() == m * k && dst.len() == m * n && rhs.len() == k * n, "matmul: inconsistent shapes");
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        dst.fill(0.0);
        return;
    }
    let (rhs_cs, rhs_rs) = match layout {
        RhsLayout::RowMajor => (1, n as isize),
        RhsLayout::Transposed => (k as isize, 1),
    };
    let parallelism = if may_split && m * n * k >= PARALLEL_MULTIPLY_ADDS {
        gemm::Parallelism::Rayon(0)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the three buffers hold exactly M * N, M * K and K * N values (asserted above), and the strides
    // address them row-major (lhs, dst) or as `layout` says (rhs); dst does not alias the inputs (&mut).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.as_ptr(),
            1,
            k as isize,
            rhs.as_ptr(),
            rhs_cs,
            rhs_rs,
            0.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

/// x (N, C_in) W^T for a torch-layout weight W (C_out, C_in): (N, C_out).
pub(crate) fn linear(x: &Rows, weight: &[f32], c_out: usize) -> Rows {
    let mut data = vec![0.0f32; x.len() * c_out];
    matmul(&mut data, &x.data, x.width, weight, c_out, RhsLayout::Transposed);
    Rows { data, width: c_out }
}

/// Rows per parallel block of the column statistics: float32 sums within a block, float64 across blocks,
/// so the error grows with the block size instead of N (close to torch's pairwise reductions).
const NORM_BLOCK_ROWS: usize = 256;

/// Column sums of x (N, C), or of its squared deviations from `centre`: (C,) in float64.
fn column_sums(x: &[f32], c: usize, centre: Option<&[f32]>) -> Vec<f64> {
    x.par_chunks(c * NORM_BLOCK_ROWS)
        .map(|block| {
            let mut sums = vec![0.0f32; c];
            for row in block.chunks_exact(c) {
                match centre {
                    None => sums.iter_mut().zip(row).for_each(|(s, &v)| *s += v),
                    Some(mean) => sums.iter_mut().zip(row).zip(mean).for_each(|((s, &v), &m)| {
                        let d = v - m;
                        *s += d * d;
                    }),
                }
            }
            sums.into_iter().map(f64::from).collect::<Vec<f64>>()
        })
        .reduce(
            || vec![0.0f64; c],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        )
}

/// InstanceNorm over the N stacked rows of x, in place: (x - mean) / sqrt(var + eps) per column (biased
/// variance), then LeakyReLU with `slope` where one is given.
pub(crate) fn norm_rows(x: &mut Rows, eps: f64, slope: Option<f32>) {
    let (c, n) = (x.width, x.len());
    if c == 0 || n == 0 {
        return;
    }
    let mean: Vec<f32> = column_sums(&x.data, c, None).into_iter().map(|s| (s / n as f64) as f32).collect();
    let std: Vec<f32> =
        column_sums(&x.data, c, Some(&mean)).into_iter().map(|s| ((s / n as f64) as f32 + eps as f32).sqrt()).collect();
    x.data.par_chunks_mut(c * NORM_BLOCK_ROWS).for_each(|block| {
        for row in block.chunks_exact_mut(c) {
            for ((v, &m), &s) in row.iter_mut().zip(&mean).zip(&std) {
                *v = (*v - m) / s;
            }
            if let Some(a) = slope {
                leaky_in_place(row, a);
            }
        }
    });
}

/// LeakyReLU with `slope`, in place.
pub(crate) fn leaky_in_place(x: &mut [f32], slope: f32) {
    x.iter_mut().for_each(|v| *v = if *v < 0.0 { *v * slope } else { *v });
}

/// y = LeakyReLU(y + shortcut), in place.
pub(crate) fn residual_leaky(y: &mut Rows, shortcut: &Rows, slope: f32) {
    assert_eq!(y.data.len(), shortcut.data.len(), "residual: shapes differ");
    y.data.par_chunks_mut(1 << 14).zip(shortcut.data.par_chunks(1 << 14)).for_each(|(a, b)| {
        a.iter_mut().zip(b).for_each(|(v, &s)| *v += s);
        leaky_in_place(a, slope);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn values(n: usize, seed: usize) -> Vec<f32> {
        (0..n).map(|i| (((i * 7919 + seed * 104_729) % 1000) as f32 - 500.0) * 0.003).collect()
    }

    /// gemm's product equals the naive triple loop, in both layouts of the right-hand side.
    #[test]
    fn matmul_matches_the_definition() {
        let (m, k, n) = (37, 19, 23);
        let (lhs, rhs) = (values(m * k, 1), values(k * n, 2));
        let rhs_t: Vec<f32> = (0..n * k).map(|i| rhs[(i % k) * n + i / k]).collect(); // (N, K)
        for (r, layout) in [(&rhs, RhsLayout::RowMajor), (&rhs_t, RhsLayout::Transposed)] {
            let mut dst = vec![f32::NAN; m * n];
            matmul(&mut dst, &lhs, k, r, n, layout);
            for i in 0..m {
                for j in 0..n {
                    let want: f32 = (0..k).map(|p| lhs[i * k + p] * rhs[p * n + j]).sum();
                    assert!((dst[i * n + j] - want).abs() < 1e-4, "({i}, {j}): {} vs {want}", dst[i * n + j]);
                }
            }
        }
    }

    /// The fused norm equals the tensor operations it replaces (InstanceNorm over rows, then LeakyReLU).
    #[test]
    fn norm_rows_matches_the_tensor_version() {
        let device = Device::flex();
        let (n, c) = (1000, 6);
        let data: Vec<f32> = values(n * c, 3).iter().enumerate().map(|(i, v)| v + (i % c) as f32).collect();
        let x = Tensor::<2>::from_data(TensorData::new(data.clone(), [n, c]), &device);
        let want = crate::readback::to_host(crate::layers::leaky(crate::layers::instance_norm_rows(x)));
        let mut rows = Rows { data, width: c };
        norm_rows(&mut rows, crate::layers::NORM_EPS, Some(crate::layers::LEAKY_SLOPE as f32));
        let worst = rows.data.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "largest difference {worst}");
        assert!(rows.data.iter().any(|v| *v < 0.0) && rows.data.iter().any(|v| *v > 1.0), "both signs occur");
    }
}
