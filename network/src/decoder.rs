//! The decoder (Sec. 3.2, node decoding): nearest upsampling, concatenation with the encoder skip
//! features, unary layers down to the dense descriptor width.

use crate::inputs::PyramidTensors;
use crate::layers::{Unary, gather_rows};
use burn::prelude::*;

/// Decoder unaries from coarse to fine (torch `decoder.decoder_blocks.{1,3,5}`; 0, 2, 4 are upsamples).
#[derive(Module, Debug)]
pub struct Decoder {
    /// [768 -> 128, 384 -> 64, 192 -> 32]; the last has no norm and no activation.
    pub decoder_blocks: Vec<Unary>,
}

/// Decoder outputs, coarse to fine.
#[derive(Debug, Clone)]
pub struct DecoderOutput {
    /// Output of each unary, from level L-2 down to level 0; the last one is the dense descriptor (N_0, c).
    pub levels: Vec<Tensor<2>>,
}

impl Decoder {
    /// nodes (N_{L-1}, b) after attention; skips[l] (N_l, C_l) from the encoder.
    pub fn forward(&self, nodes: Tensor<2>, skips: &[Tensor<2>], p: &PyramidTensors) -> DecoderOutput {
        let mut x = nodes;
        let mut levels = Vec::new();
        for (i, unary) in self.decoder_blocks.iter().enumerate() {
            let l = skips.len() - 1 - i;
            // Step 1: every level-l point takes its nearest next-level feature (shadow -> zeros).
            let up = gather_rows(x, p.upsamples[l].clone(), 0.0).squeeze_dim::<2>(1); // (N_l, C)
            // Step 2: concatenate [upsampled, skip] and apply the unary.
            x = unary.forward(Tensor::cat(vec![up, skips[l].clone()], 1));
            levels.push(x.clone());
        }
        DecoderOutput { levels }
    }
}
