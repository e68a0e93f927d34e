#![allow(non_snake_case)] // the official key `KPConv` names a field
//! The KPConv encoder (Sec. 3.1, point encoding; the Appendix's architecture): a simple block, then resnet
//! bottleneck blocks with a strided block between levels, and the 1x1 bottleneck down to the coarse width.

use crate::host::dense::{self, Rows};
use crate::inputs::PyramidTensors;
use crate::kpconv::KPConv;
use crate::layers::{
    Conv1x1, LEAKY_SLOPE, NORM_EPS, Unary, UnaryConfig, host_fast_path, instance_norm_rows, leaky, max_pool,
    max_pool_host,
};
use burn::module::Param;
use burn::prelude::*;
use rand_chacha::ChaCha8Rng;
use std::borrow::Cow;

/// What a block does with its level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BlockKind {
    /// KPConv -> IN -> LeakyReLU.
    Simple,
    /// Bottleneck resnet block within a level.
    Resnet,
    /// Bottleneck resnet block from level l to l+1 (queries = next-level points, max-pool shortcut).
    Strided,
}

/// One encoder block. `unary1`/`unary2`/`unary_shortcut` are absent where the reference has none.
#[derive(Module, Debug)]
#[allow(non_snake_case)]
pub struct EncoderBlock {
    /// The point convolution (torch key `KPConv`).
    pub KPConv: KPConv,
    /// Input reduction to out/4 (resnet blocks).
    pub unary1: Option<Unary>,
    /// Expansion back to out (resnet blocks, no activation).
    pub unary2: Option<Unary>,
    /// Shortcut projection where in != out (non-strided resnet blocks).
    pub unary_shortcut: Option<Unary>,
    /// Pyramid level of the block's input.
    pub level: usize,
    /// 0 = simple, 1 = resnet, 2 = strided (stored as a number: modules hold plain constants).
    pub kind: usize,
}

impl EncoderBlock {
    /// A block of `kind` at `level` mapping `c_in` to `c_out` channels, with the layer's kernel points (K, 3).
    pub fn new(
        rng: &mut ChaCha8Rng,
        kind: BlockKind,
        level: usize,
        c_in: usize,
        c_out: usize,
        kernel_points: Tensor<2>,
        sigma: f32,
    ) -> Self {
        let device = kernel_points.device();
        match kind {
            BlockKind::Simple => Self {
                KPConv: KPConv::new(rng, kernel_points, c_in, c_out, sigma),
                unary1: None,
                unary2: None,
                unary_shortcut: None,
                level,
                kind: 0,
            },
            BlockKind::Resnet | BlockKind::Strided => {
                let mid = c_out / 4;
                let shortcut = (kind == BlockKind::Resnet && c_in != c_out)
                    .then(|| UnaryConfig::new(c_in, c_out).with_relu(false).init(rng, &device));
                Self {
                    unary1: Some(UnaryConfig::new(c_in, mid).init(rng, &device)),
                    KPConv: KPConv::new(rng, kernel_points, mid, mid, sigma),
                    unary2: Some(UnaryConfig::new(mid, c_out).with_relu(false).init(rng, &device)),
                    unary_shortcut: shortcut,
                    level,
                    kind: if kind == BlockKind::Resnet { 1 } else { 2 },
                }
            }
        }
    }

    /// Features of this block's input level (N_l, C_in) -> output (N_l or N_{l+1}, C_out).
    pub fn forward(&self, x: Tensor<2>, p: &PyramidTensors) -> Tensor<2> {
        let l = self.level;
        if self.kind == 0 {
            let y = self.KPConv.forward(&p.conv(l), x);
            return leaky(instance_norm_rows(y));
        }
        let strided = self.kind == 2;
        // Step 1: queries and neighbourhoods (next level and pools when strided).
        let hood = if strided { p.pool(l) } else { p.conv(l) };
        // Step 2: reduce, convolve, expand.
        let mut y = x.clone();
        if let Some(u) = &self.unary1 {
            y = u.forward(y);
        }
        y = self.KPConv.forward(&hood, y);
        y = leaky(instance_norm_rows(y));
        if let Some(u) = &self.unary2 {
            y = u.forward(y);
        }
        // Step 3: shortcut (max-pool over the pooling neighbourhood, shadow rows count as 0) and residual.
        let shortcut = if strided {
            max_pool(x, hood.neighbors, hood.index)
        } else if let Some(u) = &self.unary_shortcut {
            u.forward(x)
        } else {
            x
        };
        leaky(y + shortcut)
    }

    /// The host version of [`EncoderBlock::forward`] (the CPU without autodiff): the same steps on host
    /// rows, each layer writing one buffer.
    fn forward_host(&self, x: &Rows, p: &PyramidTensors) -> Rows {
        let (l, slope) = (self.level, LEAKY_SLOPE as f32);
        if self.kind == 0 {
            let mut y = self.KPConv.forward_host(&p.conv(l), x);
            dense::norm_rows(&mut y, NORM_EPS, Some(slope));
            return y;
        }
        let strided = self.kind == 2;
        // Step 1: queries and neighbourhoods (next level and pools when strided).
        let hood = if strided { p.pool(l) } else { p.conv(l) };
        // Step 2: reduce, convolve, expand.
        let reduced = self.unary1.as_ref().map(|u| u.forward_host(x));
        let mut y = self.KPConv.forward_host(&hood, reduced.as_ref().unwrap_or(x));
        dense::norm_rows(&mut y, NORM_EPS, Some(slope));
        if let Some(u) = &self.unary2 {
            y = u.forward_host(&y);
        }
        // Step 3: shortcut and residual.
        let shortcut = if strided {
            Cow::Owned(max_pool_host(x, hood.neighbors))
        } else if let Some(u) = &self.unary_shortcut {
            Cow::Owned(u.forward_host(x))
        } else {
            Cow::Borrowed(x)
        };
        dense::residual_leaky(&mut y, &shortcut, slope);
        y
    }
}

/// The encoder of the 3DMatch architecture plus the bottleneck.
#[derive(Module, Debug)]
pub struct Encoder {
    /// Blocks 0..7 (torch `encoder.encoder_blocks.i`).
    pub encoder_blocks: Vec<EncoderBlock>,
    /// 1x1 conv from the last block width to the coarse width, with bias (torch `encoder.bottle`).
    pub bottle: Conv1x1,
    /// An unused scalar of the reference (kept so checkpoints round-trip exactly).
    pub epsilon: Param<Tensor<1>>,
}

/// Encoder outputs: skip features for the decoder and the bottleneck node features.
#[derive(Debug, Clone)]
pub struct EncoderOutput {
    /// Skip features of levels 0..L-2 (last block of each level before the strided block), (N_l, C_l).
    pub skips: Vec<Tensor<2>>,
    /// Output of every block, for parity tests.
    pub blocks: Vec<Tensor<2>>,
    /// (N_nodes, C_coarse) bottleneck output, src nodes first.
    pub nodes: Tensor<2>,
}

impl Encoder {
    /// Runs all blocks on the stacked pyramid with the all-ones input feature. On the CPU without autodiff
    /// the blocks run on host rows, and only their outputs become tensors.
    pub fn forward(&self, p: &PyramidTensors) -> EncoderOutput {
        let n0 = p.points[0].dims()[0];
        if host_fast_path(&p.points[0].device()) {
            return self.forward_host(p, n0);
        }
        let mut x = Tensor::ones([n0, 1], &p.points[0].device()); // (N_0, 1)
        let mut skips = Vec::new();
        let mut blocks = Vec::new();
        for (i, block) in self.encoder_blocks.iter().enumerate() {
            x = block.forward(x, p);
            blocks.push(x.clone());
            if self.closes_level(i) {
                skips.push(x.clone());
            }
        }
        let nodes = self.bottle.forward(x);
        EncoderOutput { skips, blocks, nodes }
    }

    /// Whether block `i` closes its level (the next block is strided): its output is that level's skip
    /// feature.
    fn closes_level(&self, i: usize) -> bool {
        self.encoder_blocks.get(i + 1).is_some_and(|b| b.kind == 2)
    }

    fn forward_host(&self, p: &PyramidTensors, n0: usize) -> EncoderOutput {
        let device = p.points[0].device();
        let ones = Rows { data: vec![1.0; n0], width: 1 }; // (N_0, 1)
        let mut outputs: Vec<Rows> = Vec::with_capacity(self.encoder_blocks.len());
        for block in &self.encoder_blocks {
            let y = block.forward_host(outputs.last().unwrap_or(&ones), p);
            outputs.push(y);
        }
        let blocks: Vec<Tensor<2>> = outputs.into_iter().map(|rows| rows.into_tensor(&device)).collect();
        let skips = (0..blocks.len()).filter(|&i| self.closes_level(i)).map(|i| blocks[i].clone()).collect();
        let last = blocks.last().cloned().unwrap_or_else(|| Tensor::ones([n0, 1], &device));
        let nodes = self.bottle.forward(last);
        EncoderOutput { skips, blocks, nodes }
    }
}
