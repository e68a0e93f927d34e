//! Attention as the reference computes it (Sec. 3.1, attentional feature aggregation): interleaved heads,
//! scale 1/sqrt(d_head), a conv-IN-ReLU-conv MLP on [x; message] returning a residual delta, and the
//! self / cross (sequential) / self pattern shared by the coarse nodes and the local patches.

use crate::host::attention::{multi_head, norm_relu};
use crate::host::dense::Rows;
use crate::layers::{Conv1x1, Conv1x1Config, NORM_EPS, host_fast_path, instance_norm};
use burn::prelude::*;
use burn::tensor::activation::relu;
use burn::tensor::module::attention;
use burn::tensor::ops::AttentionModuleOptions;
use rand_chacha::ChaCha8Rng;

/// Number of heads of every attention module.
pub const HEADS: usize = 4;

/// Multi-head attention projections (torch `attn.proj.{0,1,2}` = q, k, v and `attn.merge`).
#[derive(Module, Debug)]
pub struct MultiHeadedAttention {
    /// q, k, v projections.
    pub proj: Vec<Conv1x1>,
    /// Output projection.
    pub merge: Conv1x1,
}

/// The two 1x1 convs of the message MLP (torch `mlp.0` and `mlp.3`; IN and ReLU between them).
#[derive(Module, Debug)]
pub struct MessageMlp {
    /// 2b -> 2b.
    pub conv1: Conv1x1,
    /// 2b -> b.
    pub conv2: Conv1x1,
}

/// One attentional propagation module A(x, s) -> delta.
#[derive(Module, Debug)]
pub struct AttentionalPropagation {
    /// The attention.
    pub attn: MultiHeadedAttention,
    /// The message MLP.
    pub mlp: MessageMlp,
}

/// (B, N, C) with interleaved heads (channel c = pos * H + head) -> (B, H, N, C / H).
fn split_heads(x: Tensor<3>) -> Tensor<4> {
    let [b, n, c] = x.dims();
    x.reshape([b, n, c / HEADS, HEADS]).permute([0, 3, 1, 2])
}

/// Inverse of [`split_heads`].
fn merge_heads(x: Tensor<4>) -> Tensor<3> {
    let [b, h, n, d] = x.dims();
    x.permute([0, 2, 3, 1]).reshape([b, n, d * h])
}

impl AttentionalPropagation {
    /// Random init for width `b`; like the reference, q/k/v/merge start with the values of one conv, as
    /// four independent parameters.
    pub fn new(rng: &mut ChaCha8Rng, width: usize, device: &Device) -> Self {
        let base = Conv1x1Config::new(width, width).init(rng, device);
        Self {
            attn: MultiHeadedAttention {
                proj: vec![base.deep_copy(), base.deep_copy(), base.deep_copy()],
                merge: base,
            },
            mlp: MessageMlp {
                conv1: Conv1x1Config::new(2 * width, 2 * width).init(rng, device),
                conv2: Conv1x1Config::new(2 * width, width).with_zero_bias(true).init(rng, device),
            },
        }
    }

    /// x (B, N, b) attends to s (B, M, b) -> delta (B, N, b). IN runs over the N axis of each batch item.
    pub fn forward(&self, x: Tensor<3>, s: Tensor<3>) -> Tensor<3> {
        // Step 1: projections and interleaved heads.
        let q = split_heads(self.attn.proj[0].forward(x.clone())); // (B, H, N, d)
        let k = split_heads(self.attn.proj[1].forward(s.clone())); // (B, H, M, d)
        let v = split_heads(self.attn.proj[2].forward(s)); // (B, H, M, d)
        // Step 2: softmax(q k^T / sqrt(d)) v, heads re-interleaved, merged.
        let message = attention(q, k, v, None, None, AttentionModuleOptions::default());
        let message = self.attn.merge.forward(merge_heads(message)); // (B, N, b)
        // Step 3: delta = conv2(relu(IN(conv1([x; message])))).
        let h = self.mlp.conv1.forward(Tensor::cat(vec![x, message], 2)); // (B, N, 2b)
        self.mlp.conv2.forward(relu(instance_norm(h, 1)))
    }

    /// The host version of [`AttentionalPropagation::forward`] on the rows of `batch` items: x (B * N, b)
    /// attends to s (B * M, b) -> delta (B * N, b).
    pub(crate) fn forward_host(&self, x: &Rows, s: &Rows, batch: usize) -> Rows {
        // Step 1: projections; softmax(q k^T / sqrt(d)) v per item and head; merge.
        let q = self.attn.proj[0].forward_host(x); // (B N, b)
        let k = self.attn.proj[1].forward_host(s); // (B M, b)
        let v = self.attn.proj[2].forward_host(s); // (B M, b)
        let message = self.attn.merge.forward_host(&multi_head(&q, &k, &v, batch, HEADS)); // (B N, b)
        // Step 2: delta = conv2(relu(IN(conv1([x; message])))).
        let mut cat =
            Rows { data: Vec::with_capacity(x.data.len() + message.data.len()), width: x.width + message.width };
        for (a, m) in x.data.chunks_exact(x.width).zip(message.data.chunks_exact(message.width)) {
            cat.data.extend_from_slice(a);
            cat.data.extend_from_slice(m);
        }
        let mut h = self.mlp.conv1.forward_host(&cat); // (B N, 2b)
        norm_relu(&mut h, batch, NORM_EPS);
        self.mlp.conv2.forward_host(&h)
    }
}

/// Self / cross / self attention with a final projection, weights shared between the two sides.
#[derive(Debug, Clone)]
pub struct AttentionOutput {
    /// src after each of the three steps and after the final projection.
    pub src: [Tensor<3>; 4],
    /// tgt after each of the three steps and after the final projection.
    pub tgt: [Tensor<3>; 4],
}

/// The modules of one self / cross / self stack (the coarse nodes' or the local patches'), borrowed from
/// the network; weights are shared between the two sides.
#[derive(Debug, Clone, Copy)]
pub struct SelfCrossSelf<'a> {
    /// Self-attention before the cross step.
    pub sattn1: &'a AttentionalPropagation,
    /// Cross-attention.
    pub cattn: &'a AttentionalPropagation,
    /// Self-attention after the cross step.
    pub sattn2: &'a AttentionalPropagation,
    /// Final projection.
    pub final_proj: &'a Conv1x1,
}

impl SelfCrossSelf<'_> {
    /// Runs the reference's order: S += A1(S,S); T += A1(T,T); S += Ac(S,T); T += Ac(T,S_new); S += A2(S,S);
    /// T += A2(T,T); then the final projection on both. s (B, N, b), t (B, M, b).
    pub fn forward(self, s: Tensor<3>, t: Tensor<3>) -> AttentionOutput {
        if host_fast_path(&s.device()) {
            return self.forward_host(s, t);
        }
        let Self { sattn1, cattn, sattn2, final_proj } = self;
        let s1 = s.clone() + sattn1.forward(s.clone(), s);
        let t1 = t.clone() + sattn1.forward(t.clone(), t);
        let s2 = s1.clone() + cattn.forward(s1.clone(), t1.clone());
        let t2 = t1.clone() + cattn.forward(t1.clone(), s2.clone());
        let s3 = s2.clone() + sattn2.forward(s2.clone(), s2.clone());
        let t3 = t2.clone() + sattn2.forward(t2.clone(), t2.clone());
        let s4 = final_proj.forward(s3.clone());
        let t4 = final_proj.forward(t3.clone());
        AttentionOutput { src: [s1, s2, s3, s4], tgt: [t1, t2, t3, t4] }
    }

    /// [`SelfCrossSelf::forward`] on the host: the same steps on row-major buffers, the eight results made
    /// tensors at the end.
    fn forward_host(self, s: Tensor<3>, t: Tensor<3>) -> AttentionOutput {
        let Self { sattn1, cattn, sattn2, final_proj } = self;
        let device = s.device();
        let ([batch, n, width], [_, m, _]) = (s.dims(), t.dims());
        let rows = |x: Tensor<3>, len: usize| Rows::from_tensor(x.reshape([batch * len, width]));
        let step = |x: &Rows, module: &AttentionalPropagation, source: &Rows| {
            let mut y = module.forward_host(x, source, batch);
            y.data.iter_mut().zip(&x.data).for_each(|(v, &x)| *v += x);
            y
        };
        let (s0, t0) = (rows(s, n), rows(t, m));
        let s1 = step(&s0, sattn1, &s0);
        let t1 = step(&t0, sattn1, &t0);
        let s2 = step(&s1, cattn, &t1);
        let t2 = step(&t1, cattn, &s2);
        let s3 = step(&s2, sattn2, &s2);
        let t3 = step(&t2, sattn2, &t2);
        let (s4, t4) = (final_proj.forward_host(&s3), final_proj.forward_host(&t3));
        let tensors = |x: [Rows; 4], len: usize| x.map(|r| r.into_tensor(&device).reshape([batch, len, width]));
        AttentionOutput { src: tensors([s1, s2, s3, s4], n), tgt: tensors([t1, t2, t3, t4], m) }
    }
}
