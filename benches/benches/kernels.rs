//! criterion micro-benchmarks of the hot kernels, on the CPU backend (burn-flex, inference path):
//! pyramid, one KPConv layer, coarse attention, fine Sinkhorn on (n_patches, 65, 65), RANSAC on 5000
//! correspondences (our early-exit default next to the plain Open3D-style 50k-hypothesis run), the clique
//! estimator on 5,000 and 10,000 correspondences, FPFH and mutual matching of a room scan.
//!
//! `cargo bench -p cofinet-benches --bench kernels` (the parity pair from ../shared when present, else a
//! synthetic room pair; seeded random weights, which time the same as trained ones).

use burn::prelude::*;
use cofinet_benches::data::{correspondences, parity_pair, ransac_correspondences};
use cofinet_geometry::cloud::{Pyramid, PyramidSettings};
use cofinet_geometry::features::{GeometricSettings, estimate_normals, fpfh, mutual_matches};
use cofinet_geometry::registration::{CliqueSettings, RansacSettings, clique_pose, ransac};
use cofinet_network::host::sinkhorn::fine_log_ot_host;
use cofinet_network::inputs::PyramidTensors;
use cofinet_network::{CoFiNet, ModelConfig};
use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

/// Fine patches per pair in the benchmark: the parity pair selects 203 coarse pairs; 256 rounds that up.
const PATCHES: usize = 256;

/// `n` values in [-1, 1), seeded.
fn noise(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn kernels(c: &mut Criterion) {
    let pair = match parity_pair() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("kernels: no input pair ({e}); nothing benchmarked");
            return;
        }
    };
    eprintln!("kernels: {} ({} + {} points)", pair.origin, pair.src.len(), pair.tgt.len());
    let settings = PyramidSettings::default();
    let device = Device::flex();
    let model = CoFiNet::new(&ModelConfig::default(), 0, &device);

    // Pyramid: voxel grids, neighbours, pools and upsamples of all levels for the stacked pair.
    c.bench_function("pyramid (parity pair, 4 levels)", |b| {
        b.iter(|| black_box(Pyramid::build(&pair.src, &pair.tgt, &settings)))
    });

    // One KPConv layer: the first resnet block's convolution at level 0 (N_0 queries, c/4 channels).
    let pyramid = Pyramid::build(&pair.src, &pair.tgt, &settings);
    let tensors = PyramidTensors::upload(&pyramid, &device);
    let level = &pyramid.levels[0];
    let conv = &model.encoder.encoder_blocks[1].KPConv;
    let [_, c_in, _] = conv.weights.dims();
    let n0 = level.points.len();
    let x = Tensor::<2>::from_data(TensorData::new(noise(n0 * c_in, 1), [n0, c_in]), &device); // (N_0, C)
    c.bench_function(&format!("KPConv layer (level 0, {n0} points, {c_in} -> {c_in} channels)"), |b| {
        b.iter(|| black_box(conv.forward(&tensors.conv(0), x.clone()).into_data()))
    });

    // Coarse attention: self / cross / self on the node features of the pair, then the final projection.
    let nodes = pyramid.nodes();
    let [n_src, n_tgt] = nodes.lengths;
    let width = model.final_proj.bias.dims()[0];
    let s = Tensor::<3>::from_data(TensorData::new(noise(n_src * width, 2), [1, n_src, width]), &device); // (1, n', b)
    let t = Tensor::<3>::from_data(TensorData::new(noise(n_tgt * width, 3), [1, n_tgt, width]), &device); // (1, m', b)
    c.bench_function(&format!("coarse attention ({n_src} + {n_tgt} nodes, width {width})"), |b| {
        b.iter(|| {
            let out = model.coarse_attention().forward(s.clone(), t.clone());
            black_box((out.src[3].clone().into_data(), out.tgt[3].clone().into_data()))
        })
    });

    // Fine Sinkhorn: 100 iterations on (PATCHES, 65, 65) with a quarter of each patch muted as padding.
    let k = 64;
    let mut scores = noise(PATCHES * k * k, 4);
    for (i, v) in scores.iter_mut().enumerate() {
        if (i / k) % k >= 48 {
            *v = -1e6;
        }
    }
    c.bench_function(&format!("fine Sinkhorn ({PATCHES}, {}, {}), 100 iterations", k + 1, k + 1), |b| {
        b.iter(|| black_box(fine_log_ot_host(&scores, k, 100)))
    });

    // RANSAC on 5000 correspondences, half of them inliers.
    let (cs, ct) = ransac_correspondences();
    let fast = RansacSettings::default();
    let plain = RansacSettings::open3d_benchmark();
    c.bench_function("RANSAC 5000 correspondences (default, early exit)", |b| {
        b.iter(|| black_box(ransac(&cs, &ct, &fast)))
    });
    let mut group = c.benchmark_group("plain");
    group.sample_size(10);
    group.bench_function("RANSAC 5000 correspondences (Open3D preset, 50k hypotheses)", |b| {
        b.iter(|| black_box(ransac(&cs, &ct, &plain)))
    });
    group.finish();
}

/// The pose estimators and the geometric descriptors: no input data needed (synthetic correspondences; the
/// parity pair's target for the descriptors when present).
fn geometric(c: &mut Criterion) {
    // The clique estimator at the shipped preset's noise bound (0.1 m): half inliers (a good learned set),
    // 5 % (FPFH on a low-overlap pair), and 10,000 at 5 %.
    let settings = CliqueSettings::with_noise_bound(0.1);
    for (n, every) in [(5000, 2), (5000, 20), (10_000, 20)] {
        let (cs, ct) = correspondences(n, every, 11);
        c.bench_function(&format!("clique estimator, {n} correspondences, 1 in {every} inliers"), |b| {
            b.iter(|| black_box(clique_pose(&cs, &ct, &settings)))
        });
    }
    if let Ok(pair) = parity_pair() {
        let cloud = cofinet_geometry::cloud::grid_subsample(&pair.tgt, 0.05);
        let s = GeometricSettings::for_voxel(0.05);
        let tree = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&cloud).expect("tree");
        let normals = estimate_normals(&cloud, &tree, s.normal_radius, s.normal_max_nn, s.viewpoint);
        c.bench_function(&format!("normals + FPFH ({} points at 5 cm)", cloud.len()), |b| {
            b.iter(|| {
                let n = estimate_normals(&cloud, &tree, s.normal_radius, s.normal_max_nn, s.viewpoint);
                black_box(fpfh(&cloud, &n, &tree, s.feature_radius, s.feature_max_nn))
            })
        });
        let f = fpfh(&cloud, &normals, &tree, s.feature_radius, s.feature_max_nn);
        let shifted: Vec<_> = f.iter().rev().copied().collect();
        c.bench_function(&format!("mutual matches ({} x {} descriptors)", f.len(), f.len()), |b| {
            b.iter(|| black_box(mutual_matches(&f, &shifted)))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(4)).sample_size(20);
    targets = kernels, geometric
}
criterion_main!(benches);
