//! Voxel grid, pyramid construction and RANSAC (5000 correspondences, 50% inliers).

use crate::data::{parity_pair, ransac_correspondences};
use crate::report::{Report, Row, time};
use cofinet_geometry::cloud::{Pyramid, PyramidSettings, grid_subsample};
use cofinet_geometry::registration::{RansacSettings, ransac};

/// Runs the core benchmark.
pub fn run(reps: usize) -> Result<Report, String> {
    let pair = parity_pair()?;
    let settings = PyramidSettings::default();
    let (voxel, voxel_min) = time(reps, || (grid_subsample(&pair.src, 0.05), grid_subsample(&pair.tgt, 0.05)));
    let (pyr, pyr_min) = time(reps, || Pyramid::build(&pair.src, &pair.tgt, &settings));
    let (cs, ct) = ransac_correspondences();
    let fast = RansacSettings::default();
    let o3d = RansacSettings::open3d_benchmark();
    let (r_fast, r_fast_min) = time(reps, || ransac(&cs, &ct, &fast));
    let (r_o3d, r_o3d_min) = time(reps, || ransac(&cs, &ct, &o3d));
    let iters = ransac(&cs, &ct, &fast).map(|r| r.iterations).unwrap_or(0);
    Ok(Report {
        title: "core stages (CPU)".into(),
        facts: vec![
            ("input".into(), format!("{}: {} + {} points", pair.origin, pair.src.len(), pair.tgt.len())),
            ("threads".into(), rayon::current_num_threads().to_string()),
            (
                "ransac".into(),
                format!(
                    "5000 correspondences, 50% inliers; early exit after {iters} hypotheses; Open3D preset runs all 50,000"
                ),
            ),
        ],
        rows: vec![
            Row {
                name: "voxel grid (0.05 m, both clouds)".into(),
                median_ms: voxel,
                min_ms: voxel_min,
                reference_ms: None,
                target_ms: None,
            },
            Row {
                name: "pyramid (4 levels, neighbours/pools/upsamples)".into(),
                median_ms: pyr,
                min_ms: pyr_min,
                reference_ms: Some(270.0),
                target_ms: Some(100.0),
            },
            Row {
                name: "RANSAC default (early exit, refit)".into(),
                median_ms: r_fast,
                min_ms: r_fast_min,
                reference_ms: Some(21_000.0),
                target_ms: Some(200.0),
            },
            Row {
                name: "RANSAC Open3D benchmark preset (50k hypotheses)".into(),
                median_ms: r_o3d,
                min_ms: r_o3d_min,
                reference_ms: Some(21_000.0),
                target_ms: None,
            },
        ],
        tables: Vec::new(),
    })
}
