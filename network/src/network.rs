//! The CoFiNet network: parameters laid out as the official state dict, and its forward pass stage by stage.

use crate::attention::{AttentionOutput, AttentionalPropagation, SelfCrossSelf};
use crate::config::ModelConfig;
use crate::decoder::{Decoder, DecoderOutput};
use crate::encoder::{Encoder, EncoderBlock, EncoderOutput};
use crate::fine::PatchPairs;
use crate::host::sinkhorn::{coarse_log_ot_host, fine_log_ot_host};
use crate::inputs::PyramidTensors;
use crate::layers::{Conv1x1, Conv1x1Config, UnaryConfig, constant_param, host_fast_path, select_rows};
use crate::readback::to_host;
use crate::sinkhorn::{coarse_log_ot, fine_log_ot};
use burn::module::Param;
use burn::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The network. Field names follow the official state dict (`encoder.encoder_blocks.0.KPConv.weights`, ...).
#[derive(Module, Debug)]
pub struct CoFiNet {
    /// KPConv encoder and bottleneck.
    pub encoder: Encoder,
    /// Decoder to dense descriptors.
    pub decoder: Decoder,
    /// Coarse self-attention before the cross step.
    pub sattn1: AttentionalPropagation,
    /// Coarse cross-attention.
    pub cattn: AttentionalPropagation,
    /// Coarse self-attention after the cross step.
    pub sattn2: AttentionalPropagation,
    /// Coarse final projection.
    pub final_proj: Conv1x1,
    /// Local (patch) self-attention before the cross step.
    pub l_sattn1: AttentionalPropagation,
    /// Local cross-attention.
    pub l_cattn: AttentionalPropagation,
    /// Local self-attention after the cross step.
    pub l_sattn2: AttentionalPropagation,
    /// Local final projection.
    pub l_final_proj: Conv1x1,
    /// Learnable coarse slack score (init 1.0).
    pub bin_score: Param<Tensor<1>>,
    /// The reference's unused fine slack score (the fine slack is a constant 0).
    pub l_bin_score: Param<Tensor<1>>,
}

/// Coarse stage outputs.
#[derive(Debug, Clone)]
pub struct CoarseOutput {
    /// Node features through the attention steps, (1, n, b) and (1, m, b).
    pub attention: AttentionOutput,
    /// <S_i, T_j> / sqrt(b), (n, m).
    pub scores: Tensor<2>,
    /// Log OT matrix with slack, (n+1, m+1).
    pub log_ot: Tensor<2>,
}

/// Local stage outputs.
#[derive(Debug, Clone)]
pub struct LocalOutput {
    /// Patch features through the local attention, (K, k, c) each.
    pub attention: AttentionOutput,
    /// Fine log OT matrices with slack, (K, k+1, k+1).
    pub log_ot: Tensor<3>,
}

/// The unit-radius 15-point "center" disposition: one point at the origin, the rest spread on a sphere of
/// radius 0.66 (a Fibonacci lattice). Used only for freshly initialised models; checkpoints carry their own.
fn unit_kernel(k: usize) -> Vec<[f32; 3]> {
    let mut pts = vec![[0.0f32; 3]];
    let n = k - 1;
    let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - z * z).sqrt();
        let a = golden * i as f32;
        pts.push([0.66 * r * a.cos(), 0.66 * r * a.sin(), 0.66 * z]);
    }
    pts
}

/// A layer's kernel points: the disposition plus N(0, 0.01^2) noise, rotated about z, scaled by `radius`.
fn layer_kernel(rng: &mut ChaCha8Rng, k: usize, radius: f32, device: &Device) -> Tensor<2> {
    let theta: f32 = rng.random_range(0.0..std::f32::consts::TAU);
    let (s, c) = theta.sin_cos();
    let mut flat = Vec::with_capacity(k * 3);
    for (i, p) in unit_kernel(k).into_iter().enumerate() {
        let noise: [f32; 3] =
            if i == 0 { [0.0; 3] } else { std::array::from_fn(|_| rng.random_range(-0.017f32..0.017)) };
        let q = [p[0] + noise[0], p[1] + noise[1], p[2] + noise[2]];
        flat.extend([radius * (c * q[0] - s * q[1]), radius * (s * q[0] + c * q[1]), radius * q[2]]);
    }
    Tensor::from_data(TensorData::new(flat, [k, 3]), device)
}

impl CoFiNet {
    /// A freshly initialised network (seeded): the starting point for training.
    pub fn new(config: &ModelConfig, seed: u64, device: &Device) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let rng = &mut rng;
        let encoder_blocks = config
            .encoder_blocks()
            .into_iter()
            .map(|b| {
                let kp = layer_kernel(rng, config.num_kernel_points, config.radius(b.level), device);
                EncoderBlock::new(rng, b.kind, b.level, b.c_in, b.c_out, kp, config.sigma(b.level))
            })
            .collect();
        let n_dec = config.num_levels - 1;
        let decoder_blocks = config
            .decoder_blocks()
            .into_iter()
            .enumerate()
            .map(|(i, (c_in, c_out))| {
                let last = i + 1 == n_dec;
                UnaryConfig::new(c_in, c_out).with_norm(!last).with_relu(!last).init(rng, device)
            })
            .collect();
        let (b, c) = (config.gnn_feats_dim, config.final_feats_dim);
        Self {
            encoder: Encoder {
                encoder_blocks,
                bottle: Conv1x1Config::new(config.encoder_out_dim(), b).init(rng, device),
                epsilon: constant_param([1], -5.0, device),
            },
            decoder: Decoder { decoder_blocks },
            sattn1: AttentionalPropagation::new(rng, b, device),
            cattn: AttentionalPropagation::new(rng, b, device),
            sattn2: AttentionalPropagation::new(rng, b, device),
            final_proj: Conv1x1Config::new(b, b).init(rng, device),
            l_sattn1: AttentionalPropagation::new(rng, c, device),
            l_cattn: AttentionalPropagation::new(rng, c, device),
            l_sattn2: AttentionalPropagation::new(rng, c, device),
            l_final_proj: Conv1x1Config::new(c, c).init(rng, device),
            bin_score: constant_param([1], 1.0, device),
            l_bin_score: constant_param([1], 1.0, device),
        }
    }

    /// The coarse nodes' self / cross / self attention.
    pub fn coarse_attention(&self) -> SelfCrossSelf<'_> {
        SelfCrossSelf { sattn1: &self.sattn1, cattn: &self.cattn, sattn2: &self.sattn2, final_proj: &self.final_proj }
    }

    /// The local patches' self / cross / self attention.
    pub fn local_attention(&self) -> SelfCrossSelf<'_> {
        SelfCrossSelf {
            sattn1: &self.l_sattn1,
            cattn: &self.l_cattn,
            sattn2: &self.l_sattn2,
            final_proj: &self.l_final_proj,
        }
    }

    /// Encoder on the stacked pyramid.
    pub fn encode(&self, p: &PyramidTensors) -> EncoderOutput {
        self.encoder.forward(p)
    }

    /// Coarse attention, similarity and Sinkhorn on the stacked bottleneck features (N_nodes, b).
    pub fn coarse(&self, nodes: Tensor<2>, n_src: usize, sinkhorn_iters: usize) -> CoarseOutput {
        let [n, b] = nodes.dims();
        // Step 1: split src / tgt nodes, self / cross / self attention.
        let s = nodes.clone().slice([0..n_src, 0..b]).unsqueeze::<3>(); // (1, n', b)
        let t = nodes.slice([n_src..n, 0..b]).unsqueeze::<3>(); // (1, m', b)
        let attention = self.coarse_attention().forward(s, t);
        // Step 2: similarity and optimal transport with the learnable slack.
        let s = attention.src[3].clone().squeeze_dim::<2>(0);
        let t = attention.tgt[3].clone().squeeze_dim::<2>(0);
        let scores = s.matmul(t.transpose()) / (b as f64).sqrt(); // (n', m')
        let log_ot = if host_fast_path(&scores.device()) {
            let device = scores.device();
            let [n, m] = scores.dims();
            let host = to_host(scores.clone());
            let bin = to_host(self.bin_score.val()).first().copied().unwrap_or(1.0);
            Tensor::from_data(
                TensorData::new(coarse_log_ot_host(&host, n, m, bin, sinkhorn_iters), [n + 1, m + 1]),
                &device,
            )
        } else {
            coarse_log_ot(scores.clone(), self.bin_score.val(), sinkhorn_iters)
        };
        CoarseOutput { attention, scores, log_ot }
    }

    /// Decoder from the attended node features (stacked, after final_proj) to dense descriptors.
    pub fn decode(&self, coarse: &CoarseOutput, skips: &[Tensor<2>], p: &PyramidTensors) -> DecoderOutput {
        let s = coarse.attention.src[3].clone().squeeze_dim::<2>(0);
        let t = coarse.attention.tgt[3].clone().squeeze_dim::<2>(0);
        self.decoder.forward(Tensor::cat(vec![s, t], 0), skips, p)
    }

    /// Local attention and fine Sinkhorn on the patches of the selected coarse pairs. `dense` is the
    /// stacked (N_0, c) descriptor matrix, `n_src` the number of src level-0 points.
    pub fn local(&self, dense: Tensor<2>, n_src: usize, patches: &PatchPairs, sinkhorn_iters: usize) -> LocalOutput {
        let device = dense.device();
        let (kk, k) = (patches.len(), patches.k);
        let [_, c] = dense.dims();
        // Step 1: gather the patch descriptors (padding slots carry point 0's feature).
        let gather = |ids: &[i64], offset: usize| {
            let idx: Vec<i32> = ids.iter().map(|&i| (i as usize + offset) as i32).collect();
            let idx = Tensor::<1, Int>::from_data(TensorData::new(idx, [ids.len()]), &device);
            select_rows(dense.clone(), idx).reshape([kk, k, c]) // (K, k, c)
        };
        let s = gather(&patches.src_ids, 0);
        let t = gather(&patches.tgt_ids, n_src);
        // Step 2: local self / cross / self attention (no masking, as the reference).
        let attention = self.local_attention().forward(s, t);
        // Step 3: scores, muted padding, fine OT with zero slack.
        let scores = attention.src[3].clone().matmul(attention.tgt[3].clone().swap_dims(1, 2)) / (c as f64).sqrt(); // (K, k, k)
        let mask = Tensor::<3, Bool>::from_data(TensorData::new(patches.score_mask(), [kk, k, k]), &device);
        let scores = scores.mask_fill(mask, -1e6);
        let log_ot = if host_fast_path(&device) {
            let host = to_host(scores);
            Tensor::from_data(TensorData::new(fine_log_ot_host(&host, k, sinkhorn_iters), [kk, k + 1, k + 1]), &device)
        } else {
            fine_log_ot(scores, sinkhorn_iters)
        };
        LocalOutput { attention, log_ot }
    }
}
