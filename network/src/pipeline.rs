//! One forward pass from raw points to point correspondences, stage by stage with timings:
//! pyramid -> encoder -> coarse attention + OT -> tau_c selection -> decoder -> patches -> fine matches.

use crate::coarse::{CoarsePairs, select_pairs};
use crate::fine::{FineMatches, PatchPairs, extract};
use crate::inputs::PyramidTensors;
use crate::network::CoFiNet;
use crate::patches::{build_patches, point_to_node};
use crate::readback::to_host;
use burn::prelude::*;
use cofinet_geometry::cloud::{Pyramid, PyramidSettings};
/// The stage times, in the one shape the service sends them in.
pub use cofinet_vocab::StageTimings;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Most level-0 points (both clouds together) the device path takes: its full-size tensors are (N_0, C) with
/// C <= 256 (everything wider is chunked), so each stays within [`crate::layers::MAX_BUFFER_BYTES`].
pub const MAX_DEVICE_POINTS: usize = crate::layers::MAX_BUFFER_BYTES / (4 * 256);

/// Test-time settings of the matcher (the paper's defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct MatchSettings {
    /// Pyramid geometry (must match the model's training configuration).
    pub pyramid: PyramidSettings,
    /// Initial coarse confidence threshold tau_c.
    pub tau_c: f64,
    /// Minimum number of coarse pairs tau_m.
    pub tau_m: usize,
    /// Step by which tau_c is lowered.
    pub tau_step: f64,
    /// Patch size k.
    pub patch_size: usize,
    /// Sinkhorn iterations (both solvers).
    pub sinkhorn_iters: usize,
    /// Seed of the patch-overflow choice.
    pub seed: u64,
}

impl Default for MatchSettings {
    fn default() -> Self {
        Self {
            pyramid: PyramidSettings::default(),
            tau_c: 0.2,
            tau_m: 200,
            tau_step: 0.001,
            patch_size: 64,
            sinkhorn_iters: 100,
            seed: 0,
        }
    }
}

/// Everything the matcher produced.
#[derive(Debug, Clone)]
pub struct MatchOutput {
    /// Selected coarse node pairs.
    pub coarse: CoarsePairs,
    /// Their patches.
    pub patches: PatchPairs,
    /// Point correspondences with c_global.
    pub fine: FineMatches,
    /// Node counts `[n_src, n_tgt]`.
    pub nodes: [usize; 2],
    /// Per-stage times (`pyramid` to `extraction`; the rest are the registrar's).
    pub timings: StageTimings,
}

fn us(t: Instant) -> u64 {
    t.elapsed().as_micros() as u64
}

/// Microseconds since `t` once the device has finished the work queued so far: a GPU runs asynchronously,
/// so without the wait a stage's time would be its launch time and the next stage would pay for it. An
/// execution error is not lost by ignoring it here: it comes back at the next read.
fn us_after(t: Instant, device: &Device) -> u64 {
    let _ = device.sync();
    us(t)
}

/// Runs CoFiNet on a src/tgt pair of (pre-voxelised) points.
pub fn match_points(
    model: &CoFiNet,
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    settings: &MatchSettings,
    device: &Device,
) -> MatchOutput {
    let t = Instant::now();
    let pyramid = Pyramid::build(src, tgt, &settings.pyramid);
    let pyramid_us = us(t);
    let mut out = match_pyramid(model, &pyramid, settings, device);
    out.timings.pyramid = pyramid_us;
    out
}

/// Runs CoFiNet on an already built pyramid (the device part of a registration).
pub fn match_pyramid(model: &CoFiNet, pyramid: &Pyramid, settings: &MatchSettings, device: &Device) -> MatchOutput {
    let mut timings = StageTimings::default();
    // Step 1: upload the pyramid once.
    let t = Instant::now();
    let p = PyramidTensors::upload(pyramid, device);
    timings.upload = us_after(t, device);
    // Step 2: encoder.
    let t = Instant::now();
    let enc = model.encode(&p);
    timings.encoder = us_after(t, device);
    // Step 3: coarse attention and OT.
    let t = Instant::now();
    let nodes = pyramid.nodes();
    let [n, m] = nodes.lengths;
    let coarse_out = model.coarse(enc.nodes.clone(), n, settings.sinkhorn_iters);
    let conf = to_host(coarse_out.log_ot.clone().exp()); // the one read of the coarse stage: tau_c runs on the host
    timings.coarse = us(t);
    // Step 4: tau_c with the tau_m floor.
    let t = Instant::now();
    let coarse = select_pairs(&conf, n, m, settings.tau_c, settings.tau_m, settings.tau_step);
    timings.selection = us(t);
    // Step 5: decoder to dense descriptors.
    let t = Instant::now();
    let dec = model.decode(&coarse_out, &enc.skips, &p);
    let dense = dec.levels.last().cloned().unwrap_or(enc.nodes);
    timings.decoder = us_after(t, device);
    // Step 6: point-to-node grouping and patches of the selected pairs.
    let t = Instant::now();
    let level0 = &pyramid.levels[0];
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let src_patches =
        build_patches(&point_to_node(level0.src_points(), nodes.src_points()), n, settings.patch_size, &mut rng);
    let tgt_patches =
        build_patches(&point_to_node(level0.tgt_points(), nodes.tgt_points()), m, settings.patch_size, &mut rng);
    let patches = PatchPairs::gather(&coarse, &src_patches, &tgt_patches, settings.patch_size);
    timings.patches = us(t);
    // Step 7: local attention and fine OT.
    let t = Instant::now();
    let fine = if patches.is_empty() {
        FineMatches::default()
    } else {
        let local = model.local(dense, level0.lengths[0], &patches, settings.sinkhorn_iters);
        let log_ot = to_host(local.log_ot); // the one read of the fine stage
        timings.fine = us(t);
        let t = Instant::now();
        let fine = extract(&log_ot, &patches, &coarse.conf);
        timings.extraction = us(t);
        fine
    };
    MatchOutput { coarse, patches, fine, nodes: [n, m], timings }
}
