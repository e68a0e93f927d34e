//! Stage-by-stage parity with the reference implementation on the 3DMatch parity pair, under the tolerances
//! of `parity_manifest.json`. Each stage is fed the reference's own inputs (pyramid, features, patch slots)
//! so it is tested on its own; an end-to-end test from raw points follows. Ignored where `../shared` is absent.

use burn::prelude::*;
use cofinet_geometry::cloud::{Level, Neighbors, Pyramid};
use cofinet_io::{NpyArray, read_npz};
use cofinet_network::checkpoint::load_pth;
use cofinet_network::coarse::{CoarsePairs, select_pairs};
use cofinet_network::fine::{PatchPairs, extract};
use cofinet_network::inputs::PyramidTensors;
use cofinet_network::layers::host_fast_path;
use cofinet_network::readback::host_reads;
use cofinet_network::{CoFiNet, ModelConfig};
use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;
use std::sync::OnceLock;

type Arrays = BTreeMap<String, NpyArray>;

fn reference_dir() -> PathBuf {
    PathBuf::from(env!("COFINET_SHARED_DIR")).join("reference/cofinet")
}

/// The parity arrays, the random-weight model and the device it runs on.
struct Fixture {
    arrays: Arrays,
    model: CoFiNet,
    device: Device,
    /// Factor on every tolerance: 1 on the CPU kernels, [`GPU_TOLERANCE`] on wgpu.
    scale: f32,
}

/// The wgpu backend sums in a different order than the CPU kernels (tiled matmuls, tree reductions) and its
/// exp / log / sqrt are the shader's, not libm's: each differs by a few float32 ulps per operation, and
/// eight KPConv blocks, three attention steps and 100 Sinkhorn iterations compound them. Five times the
/// CPU tolerances is still a hundred times below what a wrong index or a wrong weight gives.
#[cfg(shared_data)]
const GPU_TOLERANCE: f32 = 5.0;

fn load_fixture(device: Device, scale: f32) -> Fixture {
    let dir = reference_dir();
    let arrays = read_npz(dir.join("parity_3dmatch.npz")).expect("../shared/reference/cofinet/parity_3dmatch.npz");
    let model = load_pth(CoFiNet::new(&ModelConfig::default(), 0, &device), &dir.join("weights_random_seed0.pth"))
        .expect("checkpoint");
    Fixture { arrays, model, device, scale }
}

/// The CPU backend with its host kernels, loaded once.
fn cpu() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| load_fixture(Device::flex(), 1.0))
}

/// The CPU backend through the device code path (autodiff disables the host kernels), loaded once.
fn device_path_on_cpu() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| load_fixture(Device::flex().autodiff(), 1.0))
}

/// The wgpu backend on whatever adapter this machine has (lavapipe in CI), loaded once.
#[cfg(shared_data)]
fn gpu() -> &'static Fixture {
    use cofinet_network::backend::{DeviceChoice, select};
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let selected = select(DeviceChoice::Gpu).expect("a GPU adapter (in CI: lavapipe, mesa-vulkan-drivers)");
        eprintln!("parity on {}", selected.description);
        load_fixture(selected.device, GPU_TOLERANCE)
    })
}

/// A stage check run on the CPU kernels (a plain test) and on wgpu (ignored: it needs an adapter; `.ci/run`
/// installs lavapipe and runs `cargo test --workspace --features gpu -- --ignored gpu_`).
macro_rules! on_cpu_and_gpu {
    ($check:ident: $cpu:ident, $gpu:ident) => {
        #[test]
        #[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
        fn $cpu() {
            $check(cpu());
        }

        #[test]
        #[cfg(shared_data)]
        #[ignore = "needs a GPU adapter: .ci/run runs it on lavapipe (cargo test --workspace --features gpu -- --ignored gpu_)"]
        fn $gpu() {
            $check(gpu());
        }
    };
}

fn f32s(a: &Arrays, name: &str) -> (Vec<usize>, Vec<f32>) {
    let x = &a[name];
    (x.shape.clone(), x.as_f32_vec())
}

fn i64s(a: &Arrays, name: &str) -> (Vec<usize>, Vec<i64>) {
    let x = &a[name];
    (x.shape.clone(), x.as_i64_vec())
}

fn tensor<const D: usize>(a: &Arrays, name: &str, device: &Device) -> Tensor<D> {
    let (shape, v) = f32s(a, name);
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec_as::<f32>().expect("f32 data")
}

/// |a-b| <= atol + rtol |b| everywhere; returns the largest |a-b| for the report.
fn assert_close(name: &str, ours: &[f32], reference: &[f32], atol: f32, rtol: f32) -> f32 {
    assert_eq!(ours.len(), reference.len(), "{name}: length");
    let mut worst = 0.0f32;
    let mut bad = 0;
    for (a, b) in ours.iter().zip(reference) {
        let d = (a - b).abs();
        worst = worst.max(d);
        // NaN counts as a mismatch.
        if d.is_nan() || d > atol + rtol * b.abs() {
            bad += 1;
        }
    }
    eprintln!("parity {name}: max abs diff {worst:.3e} ({bad} of {} outside atol {atol:e} rtol {rtol:e})", ours.len());
    assert_eq!(bad, 0, "{name}: {bad} entries outside tolerance, max abs diff {worst}");
    worst
}

impl Fixture {
    /// [`assert_close`] with the tolerances scaled for this fixture's device.
    fn close(&self, name: &str, ours: &[f32], reference: &[f32], atol: f32, rtol: f32) -> f32 {
        assert_close(name, ours, reference, atol * self.scale, rtol * self.scale)
    }
}

fn neighbors(a: &Arrays, name: &str, shadow: usize) -> Neighbors {
    let (shape, v) = i64s(a, name);
    Neighbors { rows: shape[0], cols: shape[1], data: v.iter().map(|&x| x as u32).collect(), shadow: shadow as u32 }
}

/// The reference's own pyramid, exactly as it fed the network.
fn reference_pyramid(a: &Arrays) -> Pyramid {
    let pts = |l: usize| {
        let (_, v) = f32s(a, &format!("points_l{l}"));
        v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect::<Vec<[f32; 3]>>()
    };
    let levels = (0..4)
        .map(|l| {
            let points = pts(l);
            let n = points.len();
            let (_, len) = i64s(a, &format!("stack_lengths_l{l}"));
            let next = if l < 3 { pts(l + 1).len() } else { 0 };
            Level {
                neighbors: neighbors(a, &format!("neighbors_l{l}"), n),
                pools: if l < 3 { neighbors(a, &format!("pools_l{l}"), n) } else { Neighbors::empty(n as u32) },
                upsamples: if l < 3 { neighbors(a, &format!("upsamples_l{l}"), next) } else { Neighbors::empty(0) },
                points,
                lengths: [len[0] as usize, len[1] as usize],
            }
        })
        .collect();
    Pyramid { levels }
}

fn every_fourth_row(t: Tensor<2>) -> Vec<f32> {
    let [n, c] = t.dims();
    let v = to_vec(t);
    (0..n).step_by(4).flat_map(|i| v[i * c..(i + 1) * c].to_vec()).collect()
}

on_cpu_and_gpu!(check_encoder: encoder_blocks_and_bottleneck, gpu_encoder_blocks_and_bottleneck);

fn check_encoder(f: &Fixture) {
    let (a, model, device) = (&f.arrays, &f.model, &f.device);
    let p = PyramidTensors::upload(&reference_pyramid(a), device);
    let out = model.encode(&p);
    f.close(
        "enc_block0_out_rows_step4",
        &every_fourth_row(out.blocks[0].clone()),
        &f32s(a, "enc_block0_out_rows_step4").1,
        5e-5,
        1e-4,
    );
    for b in 1..4 {
        let name = format!("enc_block{b}_out_rows_step4");
        f.close(&name, &every_fourth_row(out.blocks[b].clone()), &f32s(a, &name).1, 2e-4, 1e-4);
    }
    for b in 4..8 {
        let name = format!("enc_block{b}_out");
        f.close(&name, &to_vec(out.blocks[b].clone()), &f32s(a, &name).1, 2e-4, 1e-4);
    }
    f.close("encoder_bottleneck_out", &to_vec(out.nodes), &f32s(a, "encoder_bottleneck_out").1, 2e-4, 1e-4);
}

on_cpu_and_gpu!(check_coarse: coarse_attention_scores_and_sinkhorn, gpu_coarse_attention_scores_and_sinkhorn);

fn check_coarse(f: &Fixture) {
    let (a, model, device) = (&f.arrays, &f.model, &f.device);
    let s: Tensor<2> = tensor(a, "coarse_src_feats_in", device);
    let t: Tensor<2> = tensor(a, "coarse_tgt_feats_in", device);
    let n_src = s.dims()[0];
    let out = model.coarse(Tensor::cat(vec![s, t], 0), n_src, 100);
    let steps = ["after_sattn1", "after_cattn", "after_sattn2", "feats_out"];
    for (i, step) in steps.iter().enumerate() {
        for (side, x) in [("src", &out.attention.src[i]), ("tgt", &out.attention.tgt[i])] {
            let name = format!("coarse_{side}_{step}");
            f.close(&name, &to_vec(x.clone()), &f32s(a, &name).1, 2e-4, 1e-4);
        }
    }
    f.close("coarse_scores_pre_ot", &to_vec(out.scores), &f32s(a, "coarse_scores_pre_ot").1, 2e-4, 1e-4);
    f.close("coarse_log_ot", &to_vec(out.log_ot.clone()), &f32s(a, "coarse_log_ot").1, 2e-4, 1e-5);
    f.close("coarse_conf_matrix", &to_vec(out.log_ot.exp()), &f32s(a, "coarse_conf_matrix").1, 1e-5, 1e-4);
}

// The coarse stage with `weights_distinct_attention.pth` (q, k, v and merge of every attention module
// differ) against what the reference computes from it (`distinct_attention/parity_coarse.npz`): a
// projection loaded into the wrong place, or copies sharing one tensor, cannot pass.
on_cpu_and_gpu!(check_distinct_projections: coarse_attention_with_distinct_projections, gpu_coarse_attention_with_distinct_projections);

fn check_distinct_projections(f: &Fixture) {
    let dir = reference_dir().join("distinct_attention");
    let a = read_npz(dir.join("parity_coarse.npz")).expect("parity npz");
    let device = f.device.clone();
    let model =
        load_pth(CoFiNet::new(&ModelConfig::default(), 0, &device), &dir.join("weights_distinct_attention.pth"))
            .expect("checkpoint");
    let s: Tensor<2> = tensor(&a, "coarse_src_feats_in", &device);
    let t: Tensor<2> = tensor(&a, "coarse_tgt_feats_in", &device);
    let n_src = s.dims()[0];
    let out = model.coarse(Tensor::cat(vec![s, t], 0), n_src, 100);
    let steps = ["after_sattn1", "after_cattn", "after_sattn2", "feats_out"];
    for (i, step) in steps.iter().enumerate() {
        for (side, x) in [("src", &out.attention.src[i]), ("tgt", &out.attention.tgt[i])] {
            let name = format!("coarse_{side}_{step}");
            f.close(&name, &to_vec(x.clone()), &f32s(&a, &name).1, 2e-4, 1e-4);
        }
    }
    f.close("coarse_scores_pre_ot", &to_vec(out.scores), &f32s(&a, "coarse_scores_pre_ot").1, 2e-4, 1e-4);
    f.close("coarse_log_ot", &to_vec(out.log_ot.clone()), &f32s(&a, "coarse_log_ot").1, 2e-4, 1e-5);
    f.close("coarse_conf_matrix", &to_vec(out.log_ot.exp()), &f32s(&a, "coarse_conf_matrix").1, 1e-5, 1e-4);
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn coarse_selection_reproduces_tau_schedule() {
    let a = &cpu().arrays;
    let (shape, conf) = f32s(a, "coarse_conf_matrix");
    let pairs = select_pairs(&conf, shape[0] - 1, shape[1] - 1, 0.2, 200, 0.001);
    let (_, corr) = i64s(a, "coarse_corr");
    let ours: Vec<i64> = pairs.src.iter().zip(&pairs.tgt).flat_map(|(&i, &j)| [i as i64, j as i64]).collect();
    assert_eq!(ours, corr, "coarse pairs (row-major) must match exactly");
    assert_eq!(pairs.tau, a["coarse_thres_final"].as_f64_vec()[0], "final tau_c");
    assert_eq!(pairs.evaluations as i64, i64s(a, "coarse_thres_num_iters").1[0]);
    assert_close("coarse_corr_conf", &pairs.conf, &f32s(a, "coarse_corr_conf").1, 1e-5, 1e-4);
}

on_cpu_and_gpu!(check_decoder: decoder_dense_features, gpu_decoder_dense_features);

fn check_decoder(f: &Fixture) {
    let (a, model, device) = (&f.arrays, &f.model, &f.device);
    let p = PyramidTensors::upload(&reference_pyramid(a), device);
    let enc = model.encode(&p);
    // Feed the reference's attended node features; the skips come from our encoder (checked above).
    let s: Tensor<2> = tensor(a, "coarse_src_feats_out", device);
    let t: Tensor<2> = tensor(a, "coarse_tgt_feats_out", device);
    let nodes = Tensor::cat(vec![s, t], 0);
    let dec = model.decoder.forward(nodes, &enc.skips, &p);
    f.close("dec_block1_out", &to_vec(dec.levels[0].clone()), &f32s(a, "dec_block1_out").1, 2e-4, 1e-4);
    f.close("dec_block3_out", &to_vec(dec.levels[1].clone()), &f32s(a, "dec_block3_out").1, 2e-4, 1e-4);
    f.close("decoder_out", &to_vec(dec.levels[2].clone()), &f32s(a, "decoder_out").1, 5e-5, 1e-4);
}

fn reference_patches(a: &Arrays) -> PatchPairs {
    let (shape, src) = i64s(a, "patch_src_point_ids");
    let (_, tgt) = i64s(a, "patch_tgt_point_ids");
    let (_, sm) = i64s(a, "patch_src_mask");
    let (_, tm) = i64s(a, "patch_tgt_mask");
    PatchPairs {
        k: shape[1],
        src_ids: src,
        tgt_ids: tgt,
        src_mask: sm.iter().map(|&m| m != 0).collect(),
        tgt_mask: tm.iter().map(|&m| m != 0).collect(),
    }
}

on_cpu_and_gpu!(check_local: local_attention_and_fine_sinkhorn, gpu_local_attention_and_fine_sinkhorn);

fn check_local(f: &Fixture) {
    let (a, model, device) = (&f.arrays, &f.model, &f.device);
    let dense: Tensor<2> = tensor(a, "decoder_out", device);
    let n_src = i64s(a, "stack_lengths_l0").1[0] as usize;
    let patches = reference_patches(a);
    let out = model.local(dense, n_src, &patches, 100);
    // The reference stores patch tensors as (K, C, slots); ours are (K, slots, C).
    for (i, step) in [(2, "after_attn"), (3, "out")] {
        for (side, x) in [("src", &out.attention.src[i]), ("tgt", &out.attention.tgt[i])] {
            let name = format!("local_{side}_feats_{step}");
            f.close(&name, &to_vec(x.clone().swap_dims(1, 2)), &f32s(a, &name).1, 2e-4, 1e-4);
        }
    }
    // Log OT: compare finite, non-muted entries.
    let ours = to_vec(out.log_ot);
    let (_, reference) = f32s(a, "local_log_ot");
    let keep: Vec<usize> = (0..reference.len()).filter(|&i| reference[i].is_finite() && reference[i] > -1e5).collect();
    let o: Vec<f32> = keep.iter().map(|&i| ours[i]).collect();
    let r: Vec<f32> = keep.iter().map(|&i| reference[i]).collect();
    f.close("local_log_ot", &o, &r, 2e-4, 1e-5);
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn fine_extraction_matches_reference_set() {
    let a = &cpu().arrays;
    let patches = reference_patches(a);
    let (_, log_ot) = f32s(a, "local_log_ot");
    let (_, coarse_conf) = f32s(a, "coarse_corr_conf");
    let fine = extract(&log_ot, &patches, &coarse_conf);
    let (_, slots) = i64s(a, "fine_corr_patchslot");
    let ours: Vec<i64> = fine.slots.iter().flat_map(|s| [s[0] as i64, s[1] as i64]).collect();
    assert_eq!(ours, slots, "fine correspondences (patch slots, in order)");
    let (_, ids) = i64s(a, "fine_corr_point_ids");
    let ours: Vec<i64> = fine.src.iter().zip(&fine.tgt).flat_map(|(&s, &t)| [s as i64, t as i64]).collect();
    assert_eq!(ours, ids, "fine correspondences (point ids)");
    assert_close("fine_corr_conf", &fine.conf, &f32s(a, "fine_corr_conf").1, 1e-5, 1e-4);
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn point_to_node_agrees_but_for_near_ties() {
    let a = &cpu().arrays;
    let pyr = reference_pyramid(a);
    for (side, pts, nodes) in [
        ("src", pyr.levels[0].src_points(), pyr.levels[3].src_points()),
        ("tgt", pyr.levels[0].tgt_points(), pyr.levels[3].tgt_points()),
    ] {
        let ours = cofinet_network::patches::point_to_node(pts, nodes);
        let (_, reference) = i64s(a, &format!("{side}_point_to_node"));
        let mismatches = ours.iter().zip(&reference).filter(|(o, r)| **o as i64 != **r).count();
        eprintln!("parity {side}_point_to_node: {mismatches} mismatches of {}", ours.len());
        assert!(mismatches <= 10, "{side}: {mismatches} point-to-node mismatches");
    }
}

on_cpu_and_gpu!(check_end_to_end: end_to_end_from_raw_points_overlaps_reference, gpu_end_to_end_from_raw_points_overlaps_reference);

fn check_end_to_end(f: &Fixture) {
    let (a, model, device) = (&f.arrays, &f.model, &f.device);
    let pts = |name: &str| f32s(a, name).1.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect::<Vec<[f32; 3]>>();
    let (src, tgt) = (pts("input_src_points"), pts("input_tgt_points"));
    let before = host_reads();
    let out = cofinet_network::pipeline::match_points(
        model,
        &src,
        &tgt,
        &cofinet_network::pipeline::MatchSettings::default(),
        device,
    );
    let reads = host_reads() - before;
    eprintln!("host reads in one forward on {device:?}: {reads}");
    if !host_fast_path(device) {
        assert_eq!(reads, 2, "the device path reads the host twice: coarse confidences (tau_c) and fine matrices");
    }
    let (_, ids) = i64s(a, "fine_corr_point_ids");
    let (_, ref_conf) = f32s(a, "fine_corr_conf");
    let reference: HashSet<(i64, i64)> = ids.chunks_exact(2).map(|c| (c[0], c[1])).collect();
    let ours: Vec<(i64, i64)> = out.fine.src.iter().zip(&out.fine.tgt).map(|(&s, &t)| (s as i64, t as i64)).collect();
    let shared = ours.iter().filter(|p| reference.contains(p)).count();
    let fraction = shared as f64 / reference.len() as f64;
    // Confidence correlation over the shared correspondences.
    let ref_map: BTreeMap<(i64, i64), f32> =
        ids.chunks_exact(2).map(|c| (c[0], c[1])).zip(ref_conf.iter().copied()).collect();
    let pairs: Vec<(f64, f64)> =
        ours.iter().zip(&out.fine.conf).filter_map(|(p, &c)| ref_map.get(p).map(|&r| (c as f64, r as f64))).collect();
    let corr = pearson(&pairs);
    eprintln!(
        "end-to-end: {} coarse pairs (reference 203), {} correspondences (reference {}), {:.1}% of the reference set recovered, confidence correlation {corr:.3}",
        out.coarse.len(),
        ours.len(),
        reference.len(),
        100.0 * fraction
    );
    assert!(fraction > 0.5, "only {:.1}% of the reference correspondences recovered", 100.0 * fraction);
    assert!(corr > 0.9, "confidence correlation {corr}");
    let _: &CoarsePairs = &out.coarse;
}

fn pearson(p: &[(f64, f64)]) -> f64 {
    let n = p.len() as f64;
    let (mx, my) = (p.iter().map(|x| x.0).sum::<f64>() / n, p.iter().map(|x| x.1).sum::<f64>() / n);
    let cov: f64 = p.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let vx: f64 = p.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    let vy: f64 = p.iter().map(|(_, y)| (y - my).powi(2)).sum();
    cov / (vx * vy).sqrt()
}

// The device code path (influences, gathers and both Sinkhorns as tensor operations, no host kernel) on the
// CPU backend, in every test run: what wgpu runs, checked where no GPU is.
#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn device_path_encoder_on_the_cpu() {
    check_encoder(device_path_on_cpu());
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn device_path_end_to_end_on_the_cpu_reads_the_host_twice() {
    check_end_to_end(device_path_on_cpu());
}
