//! One training step's inputs and forward loss: pyramid, ground truth (W', sampled pairs, patches, B~), then
//! the network and L = L_c + lambda L_f.

use crate::config::TrainConfig;
use crate::correspondences::ground_truth_correspondences;
use crate::data::TrainPair;
use crate::error::TrainError;
use crate::fine_targets::fine_targets;
use crate::loss::{coarse_loss, fine_loss, scalar};
use crate::overlap::{CoarseWeights, coarse_weights};
use crate::sampling::sample_pairs;
use burn::prelude::*;
use cofinet_geometry::cloud::Pyramid;
use cofinet_network::CoFiNet;
use cofinet_network::fine::PatchPairs;
use cofinet_network::inputs::PyramidTensors;
use cofinet_network::patches::{build_patches, point_to_node};
use nalgebra::Isometry3;
use rand_chacha::ChaCha8Rng;

/// Everything the forward loss needs, computed on the CPU.
#[derive(Debug, Clone)]
pub struct StepInputs {
    /// The KPConv pyramid of the (prepared) pair.
    pub pyramid: Pyramid,
    /// Ground truth of the pair.
    pub gt: Isometry3<f64>,
    /// W', (n+1, m+1).
    pub weights: CoarseWeights,
    /// Patches of the sampled node pairs, (K, k).
    pub patches: PatchPairs,
    /// B~, (K, k+1, k+1).
    pub fine: Vec<f32>,
    /// Number of GT point correspondences.
    pub num_correspondences: usize,
}

/// Builds the inputs of one step from an already voxelised / augmented pair.
pub fn build_inputs(pair: &TrainPair, cfg: &TrainConfig, rng: &mut ChaCha8Rng) -> Result<StepInputs, TrainError> {
    // Step 1: pyramid; nodes are its last level.
    let pyramid = Pyramid::build(&pair.src, &pair.tgt, &cfg.pyramid());
    let (l0, nodes) = (&pyramid.levels[0], pyramid.nodes());
    let [n, m] = nodes.lengths;
    if n < 2 || m < 2 {
        return Err(TrainError::Skip(format!("{}: {n} src / {m} tgt nodes", pair.name)));
    }
    // Step 2: point-to-node groups and GT correspondences within tau_p.
    let (src0, tgt0) = (l0.src_points(), l0.tgt_points());
    let src_p2n = point_to_node(src0, nodes.src_points());
    let tgt_p2n = point_to_node(tgt0, nodes.tgt_points());
    let corr = ground_truth_correspondences(src0, tgt0, &pair.gt, cfg.overlap_radius())?;
    if corr.is_empty() {
        return Err(TrainError::Skip(format!("{}: no GT correspondence within {} m", pair.name, cfg.overlap_radius())));
    }
    // Step 3: W', sampled node pairs, truncated patches and B~.
    let weights = coarse_weights(&src_p2n, &tgt_p2n, n, m, &corr);
    let pairs = sample_pairs(&weights, cfg.corr_sel, cfg.corr_replace, rng);
    let k = cfg.model.patch_size;
    let src_patches = build_patches(&src_p2n, n, k, rng);
    let tgt_patches = build_patches(&tgt_p2n, m, k, rng);
    let patches = PatchPairs::gather(&pairs, &src_patches, &tgt_patches, k);
    let fine = fine_targets(&patches, src0, tgt0, &pair.gt, cfg.fine_radius());
    Ok(StepInputs { gt: pair.gt, weights, patches, fine, num_correspondences: corr.len(), pyramid })
}

/// The loss tensor and its parts.
#[derive(Debug, Clone)]
pub struct Losses {
    /// L_c + lambda L_f, (1).
    pub total: Tensor<1>,
    /// L_c.
    pub coarse: f32,
    /// L_f (None when no patch pair was sampled or B~ is empty).
    pub fine: Option<f32>,
}

/// Forward pass and loss on `device` (an autodiff device for training).
pub fn forward_loss(
    model: &CoFiNet,
    inputs: &StepInputs,
    cfg: &TrainConfig,
    device: &Device,
) -> Result<Losses, TrainError> {
    let iters = cfg.model.sinkhorn_iters;
    // Step 1: encoder and coarse OT -> L_c.
    let p = PyramidTensors::upload(&inputs.pyramid, device);
    let enc = model.encode(&p);
    let n_src_nodes = inputs.weights.n;
    let coarse = model.coarse(enc.nodes.clone(), n_src_nodes, iters);
    let lc =
        coarse_loss(coarse.log_ot.clone(), &inputs.weights).ok_or_else(|| TrainError::Skip("W' is all zero".into()))?;
    let coarse_value = scalar(&lc);
    // Step 2: decoder and local OT on the sampled patches -> L_f.
    let lf = if inputs.patches.is_empty() {
        None
    } else {
        let dec = model.decode(&coarse, &enc.skips, &p);
        let dense = dec.levels.last().cloned().ok_or_else(|| TrainError::Config("decoder produced no level".into()))?; // (N_0, c)
        let local = model.local(dense, p.lengths[0][0], &inputs.patches, iters);
        fine_loss(local.log_ot, &inputs.fine)
    };
    // Step 3: total.
    let fine_value = lf.as_ref().map(scalar);
    let total = match lf {
        Some(lf) => lc + lf * cfg.lambda as f64,
        None => lc,
    };
    Ok(Losses { total, coarse: coarse_value, fine: fine_value })
}
