//! Network hyper-parameters (Appendix, network architectures and implementation details) and the encoder layer list they imply.

use crate::encoder::BlockKind;

/// The architecture and test-time constants of a CoFiNet model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelConfig {
    /// Pyramid levels (the last one holds the coarse nodes).
    pub num_levels: usize,
    /// Base cell size in metres (level-l radius = conv_radius * dl * 2^l).
    pub first_subsampling_dl: f32,
    /// Neighbour radius in cell units.
    pub conv_radius: f32,
    /// Kernel-point influence radius in cell units (sigma = r * kp_extent / conv_radius).
    pub kp_extent: f32,
    /// Kernel points per KPConv.
    pub num_kernel_points: usize,
    /// Width of the first resnet level; levels double it.
    pub first_feats_dim: usize,
    /// Coarse (bottleneck / attention) width b.
    pub gnn_feats_dim: usize,
    /// Dense descriptor width c.
    pub final_feats_dim: usize,
    /// Sinkhorn iterations of both solvers.
    pub sinkhorn_iters: usize,
    /// Patch size k.
    pub patch_size: usize,
}

impl Default for ModelConfig {
    /// The 3DMatch model (`tdmatch_full`).
    fn default() -> Self {
        Self {
            num_levels: 4,
            first_subsampling_dl: 0.025,
            conv_radius: 2.5,
            kp_extent: 2.0,
            num_kernel_points: 15,
            first_feats_dim: 128,
            gnn_feats_dim: 256,
            final_feats_dim: 32,
            sinkhorn_iters: 100,
            patch_size: 64,
        }
    }
}

/// One encoder layer: kind, input level, widths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BlockSpec {
    /// Simple, resnet or strided.
    pub kind: BlockKind,
    /// Level of the block's input points.
    pub level: usize,
    /// Input width.
    pub c_in: usize,
    /// Output width.
    pub c_out: usize,
}

impl ModelConfig {
    /// Neighbour radius of level `l` in metres.
    pub fn radius(&self, l: usize) -> f32 {
        self.conv_radius * self.first_subsampling_dl * (1u32 << l) as f32
    }

    /// Kernel influence radius sigma of level `l` in metres.
    pub fn sigma(&self, l: usize) -> f32 {
        self.radius(l) * self.kp_extent / self.conv_radius
    }

    /// `simple, resnetb, (resnetb_strided, resnetb) x (L-1)`, widths doubling per level.
    pub fn encoder_blocks(&self) -> Vec<BlockSpec> {
        let f = self.first_feats_dim;
        let mut blocks = vec![
            BlockSpec { kind: BlockKind::Simple, level: 0, c_in: 1, c_out: f / 2 },
            BlockSpec { kind: BlockKind::Resnet, level: 0, c_in: f / 2, c_out: f },
        ];
        for l in 1..self.num_levels {
            let c_prev = f << (l - 1);
            blocks.push(BlockSpec { kind: BlockKind::Strided, level: l - 1, c_in: c_prev, c_out: c_prev });
            blocks.push(BlockSpec { kind: BlockKind::Resnet, level: l, c_in: c_prev, c_out: f << l });
        }
        blocks
    }

    /// Decoder unaries (c_in, c_out) from coarse to fine: [upsampled; skip] -> skip / 4, the last -> c.
    pub fn decoder_blocks(&self) -> Vec<(usize, usize)> {
        let mut c_up = self.gnn_feats_dim;
        (0..self.num_levels - 1)
            .rev()
            .map(|l| {
                let skip = self.first_feats_dim << l;
                let out = if l == 0 { self.final_feats_dim } else { skip / 4 };
                let spec = (c_up + skip, out);
                c_up = out;
                spec
            })
            .collect()
    }

    /// Width of the last encoder block (input of the bottleneck).
    pub fn encoder_out_dim(&self) -> usize {
        self.first_feats_dim << (self.num_levels - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layer_list_matches_the_3dmatch_model() {
        let c = ModelConfig::default();
        let widths: Vec<(usize, usize)> = c.encoder_blocks().iter().map(|b| (b.c_in, b.c_out)).collect();
        assert_eq!(
            widths,
            vec![(1, 64), (64, 128), (128, 128), (128, 256), (256, 256), (256, 512), (512, 512), (512, 1024)]
        );
        assert_eq!(c.decoder_blocks(), vec![(768, 128), (384, 64), (192, 32)]);
        assert!((c.sigma(0) - 0.05).abs() < 1e-7);
        assert!((c.radius(3) - 0.5).abs() < 1e-7);
    }
}
