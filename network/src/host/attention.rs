//! The host (CPU inference) attention on row-major buffers: softmax(q k^T / sqrt(d)) v for every batch item
//! and head, and the InstanceNorm + ReLU of the message MLP. `crate::attention::AttentionalPropagation`
//! calls them on the CPU without autodiff.

use crate::host::dense::{RhsLayout, Rows, matmul_serial};
use crate::host::softmax::softmax_rows;
use rayon::prelude::*;

/// One head's rows and its scores, reused by the jobs of one thread.
#[derive(Default)]
struct Scratch {
    q: Vec<f32>,
    k: Vec<f32>,
    v: Vec<f32>,
    scores: Vec<f32>,
}

/// Head `h` of the rows of x (rows, C) with interleaved heads (channel p * H + h is position p of head h),
/// as a contiguous (rows, C / H) matrix in `dst`.
fn head_of(x: &[f32], c: usize, heads: usize, h: usize, dst: &mut Vec<f32>) {
    dst.clear();
    dst.extend(x.chunks_exact(c).flat_map(|row| row[h..].iter().step_by(heads).copied()));
}

/// Multi-head attention of each batch item's N queries over its own M keys: q (B * N, C), k and v
/// (B * M, C), heads interleaved in the channels -> the messages (B * N, C), heads interleaved again.
pub(crate) fn multi_head(q: &Rows, k: &Rows, v: &Rows, batch: usize, heads: usize) -> Rows {
    let c = q.width;
    let d = c / heads;
    assert!(batch > 0 && heads > 0 && d * heads == c, "multi_head: {c} channels in {heads} heads");
    assert!(k.width == c && v.width == c && k.len() == v.len(), "multi_head: keys and values differ in shape");
    let (n, m) = (q.len() / batch, k.len() / batch);
    let mut messages = vec![0.0f32; batch * n * c];
    if n == 0 || m == 0 {
        return Rows { data: messages, width: c };
    }
    // Step 1: one job per (batch item, head): scores (N, M), softmax over M, output (N, d).
    let scale = 1.0 / (d as f32).sqrt();
    let outputs: Vec<Vec<f32>> = (0..batch * heads)
        .into_par_iter()
        .map_init(Scratch::default, |s, job| {
            let (b, h) = (job / heads, job % heads);
            head_of(&q.data[b * n * c..(b + 1) * n * c], c, heads, h, &mut s.q); // (N, d)
            head_of(&k.data[b * m * c..(b + 1) * m * c], c, heads, h, &mut s.k); // (M, d)
            head_of(&v.data[b * m * c..(b + 1) * m * c], c, heads, h, &mut s.v); // (M, d)
            s.scores.resize(n * m, 0.0);
            matmul_serial(&mut s.scores, &s.q, d, &s.k, m, RhsLayout::Transposed); // (N, M)
            softmax_rows(&mut s.scores, m, scale);
            let mut out = vec![0.0f32; n * d];
            matmul_serial(&mut out, &s.scores, m, &s.v, d, RhsLayout::RowMajor); // (N, d)
            out
        })
        .collect();
    // Step 2: the heads back into interleaved channels.
    messages.par_chunks_mut(n * c).enumerate().for_each(|(b, item)| {
        for (h, out) in outputs[b * heads..(b + 1) * heads].iter().enumerate() {
            for (row, head_row) in item.chunks_exact_mut(c).zip(out.chunks_exact(d)) {
                for (p, &value) in head_row.iter().enumerate() {
                    row[p * heads + h] = value;
                }
            }
        }
    });
    Rows { data: messages, width: c }
}

/// InstanceNorm over the N rows of each of the `batch` items of x (B * N, C) (per channel, biased variance,
/// statistics in float64), then ReLU, in place.
pub(crate) fn norm_relu(x: &mut Rows, batch: usize, eps: f64) {
    let c = x.width;
    let n = x.len() / batch.max(1);
    if c == 0 || n == 0 {
        return;
    }
    x.data.par_chunks_mut(n * c).for_each(|item| {
        let mut mean = vec![0.0f64; c];
        for row in item.chunks_exact(c) {
            mean.iter_mut().zip(row).for_each(|(s, &v)| *s += f64::from(v));
        }
        mean.iter_mut().for_each(|s| *s /= n as f64);
        let mut var = vec![0.0f64; c];
        for row in item.chunks_exact(c) {
            var.iter_mut().zip(row).zip(&mean).for_each(|((s, &v), &mu)| *s += (f64::from(v) - mu).powi(2));
        }
        let mean: Vec<f32> = mean.into_iter().map(|s| s as f32).collect();
        let inv_std: Vec<f32> = var.into_iter().map(|s| (1.0 / (s / n as f64 + eps).sqrt()) as f32).collect();
        for row in item.chunks_exact_mut(c) {
            for ((v, &mu), &inv) in row.iter_mut().zip(&mean).zip(&inv_std) {
                *v = ((*v - mu) * inv).max(0.0);
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::prelude::*;
    use burn::tensor::module::attention;
    use burn::tensor::ops::AttentionModuleOptions;

    fn values(n: usize, seed: usize) -> Vec<f32> {
        (0..n).map(|i| (((i * 7919 + seed * 104_729) % 1000) as f32 - 500.0) * 0.004).collect()
    }

    fn split_heads(x: &[f32], b: usize, n: usize, c: usize, heads: usize, device: &Device) -> Tensor<4> {
        Tensor::<3>::from_data(TensorData::new(x.to_vec(), [b, n, c]), device)
            .reshape([b, n, c / heads, heads])
            .permute([0, 3, 1, 2])
    }

    /// The host attention equals burn's attention on the same interleaved heads.
    #[test]
    fn multi_head_matches_the_tensor_attention() {
        let device = Device::flex();
        for (b, n, m, c) in [(3, 17, 23, 16), (1, 40, 9, 32)] {
            let heads = 4;
            let (q, k, v) = (values(b * n * c, 1), values(b * m * c, 2), values(b * m * c, 3));
            let want = attention(
                split_heads(&q, b, n, c, heads, &device),
                split_heads(&k, b, m, c, heads, &device),
                split_heads(&v, b, m, c, heads, &device),
                None,
                None,
                AttentionModuleOptions::default(),
            )
            .permute([0, 2, 3, 1])
            .reshape([b * n, c]);
            let want = crate::readback::to_host(want);
            let rows = |data: Vec<f32>| Rows { data, width: c };
            let ours = multi_head(&rows(q), &rows(k), &rows(v), b, heads);
            let worst = ours.data.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "(B, N, M, C) = ({b}, {n}, {m}, {c}): largest difference {worst}");
        }
    }

    /// The fused norm equals the tensor InstanceNorm over the node axis followed by ReLU.
    #[test]
    fn norm_relu_matches_the_tensor_version() {
        let device = Device::flex();
        let (b, n, c) = (3, 50, 8);
        let data: Vec<f32> = values(b * n * c, 4).iter().enumerate().map(|(i, v)| v + (i % c) as f32).collect();
        let x = Tensor::<3>::from_data(TensorData::new(data.clone(), [b, n, c]), &device);
        let want = crate::readback::to_host(burn::tensor::activation::relu(crate::layers::instance_norm(x, 1)));
        let mut rows = Rows { data, width: c };
        norm_relu(&mut rows, b, crate::layers::NORM_EPS);
        let worst = rows.data.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "largest difference {worst}");
        assert!(rows.data.contains(&0.0) && rows.data.iter().any(|v| *v > 1.0), "ReLU clips and keeps");
    }
}
