//! The pose graphs `cofinet-client odometry --g2o` writes, loaded and optimised by a real optimiser: gtsam's
//! `readG2o` and Levenberg-Marquardt, in the Python that `COFINET_PYTHON` names (default `python3`; `pip
//! install gtsam`). Ignored in a plain `cargo test` (`.ci/run` runs them, `-- --ignored g2o_`).

use cofinet_geometry::odometry::Edge;
use cofinet_tests::Env;
use nalgebra::{Isometry3, Matrix6, Vector3};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Loads a g2o file in gtsam, fixes node 0, optimises; writes the optimised poses (KITTI lines) and returns
/// gtsam's account: nodes, factors, error before and after.
const OPTIMISE: &str = r#"
import json, sys
import gtsam, numpy as np
graph, initial = gtsam.readG2o(sys.argv[1], True)
graph.add(gtsam.PriorFactorPose3(0, initial.atPose3(0), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)))
before = graph.error(initial)
result = gtsam.LevenbergMarquardtOptimizer(graph, initial, gtsam.LevenbergMarquardtParams()).optimize()
np.savetxt(sys.argv[2], [result.atPose3(k).matrix()[:3].reshape(-1) for k in range(initial.size())])
print(json.dumps({"nodes": initial.size(), "factors": graph.size(), "before": before, "after": graph.error(result)}))
"#;

fn gtsam(g2o: &Path, out: &Path) -> serde_json::Value {
    let python = std::env::var("COFINET_PYTHON").unwrap_or_else(|_| "python3".into());
    let o = Command::new(&python).args(["-c", OPTIMISE]).arg(g2o).arg(out).output().expect("start Python");
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{python} with gtsam (pip install gtsam; COFINET_PYTHON): {stderr}");
    serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

fn poses(path: &Path) -> Vec<Isometry3<f64>> {
    cofinet_io::read_kitti_poses(path).expect("poses").iter().map(cofinet_geometry::cloud::se3::from_matrix).collect()
}

#[test]
#[ignore = "needs Python with gtsam (COFINET_PYTHON): .ci/run runs it (cargo test --workspace -- --ignored g2o_)"]
fn g2o_a_synthetic_loop_with_known_drift_closes_in_gtsam() {
    let env = Env::new("g2o-synthetic");
    // A square of 40 m walked in 1 m steps; the odometry turns half a degree too far every step.
    let step = |k: usize| {
        let turn = if k % 10 == 9 { std::f64::consts::FRAC_PI_2 } else { 0.0 };
        Isometry3::new(Vector3::x(), Vector3::z() * turn)
    };
    let drift = Isometry3::rotation(Vector3::z() * 0.5f64.to_radians());
    let truth: Vec<Isometry3<f64>> = (0..40)
        .scan(Isometry3::identity(), |p, k| {
            let here = *p;
            *p = here * step(k);
            Some(here)
        })
        .collect();
    let measured: Vec<Isometry3<f64>> = (0..39).map(|k| step(k) * drift).collect();
    let mut chained = vec![Isometry3::identity()];
    for m in &measured {
        chained.push(chained.last().expect("a pose") * m);
    }
    let info = Matrix6::identity() * 100.0;
    let mut edges: Vec<Edge> =
        measured.iter().enumerate().map(|(k, m)| Edge::from_left_information(k, k + 1, *m, &info, m)).collect();
    // The loop: node 39 seen from node 0, as a registration would measure it.
    let closing = truth[0].inverse() * truth[39];
    edges.push(Edge::from_left_information(0, 39, closing, &(info * 10.0), &closing));
    let g2o = env.dir.join("loop.g2o");
    let edges: Vec<cofinet_io::G2oEdge> = edges.iter().map(cofinet_ipc_client::odometry::g2o_edge).collect();
    cofinet_io::write_g2o(&g2o, &chained.iter().map(Isometry3::to_homogeneous).collect::<Vec<_>>(), &edges)
        .expect("write g2o");
    let out = env.dir.join("optimised.txt");
    let v = gtsam(&g2o, &out);
    eprintln!("gtsam: {v}");
    assert_eq!(v["nodes"], 40);
    assert_eq!(v["factors"], 41, "39 odometry edges, the loop, the prior");
    let optimised = poses(&out);
    let error = |p: &[Isometry3<f64>]| {
        (0..40).map(|k| (p[k].translation.vector - truth[k].translation.vector).norm()).fold(0.0, f64::max)
    };
    let (before, after) = (error(&chained), error(&optimised));
    eprintln!("largest position error: {before:.2} m chained, {after:.2} m optimised");
    assert!(before > 1.5, "the drift is there: {before:.2} m");
    assert!(after < before / 5.0, "the loop closes the drift: {before:.2} m -> {after:.2} m");
}

#[test]
#[ignore = "needs Python with gtsam (COFINET_PYTHON): .ci/run runs it (cargo test --workspace -- --ignored g2o_)"]
fn g2o_the_graph_of_real_scans_driven_there_and_back_loads_and_optimises_in_gtsam() {
    let env = Env::new("g2o-real");
    let _service = env.start_service(&["--engine", "model"]);
    let scans = cofinet_tests::kitti_sequence();
    // Out and back over the same 22 scans: the way back passes the keyframes of the way out.
    let there_and_back: Vec<&PathBuf> = scans.iter().chain(scans.iter().rev().skip(1)).collect();
    let list = env.dir.join("scans.txt");
    std::fs::write(&list, there_and_back.iter().map(|p| format!("{}\n", p.display())).collect::<String>())
        .expect("list");
    let (out, g2o) = (env.dir.join("poses.txt"), env.dir.join("graph.g2o"));
    let flags = ["odometry", "--preset", "outdoor_kitti", "--json", "--quiet", "--keyframe-spacing", "4"];
    let more = ["--loop-min-gap".as_ref(), "10".as_ref(), list.as_os_str(), "--out".as_ref(), out.as_os_str()];
    let graph = ["--g2o".as_ref(), g2o.as_os_str()];
    let run = env.client_json(flags.iter().map(std::ffi::OsStr::new).chain(more).chain(graph));
    eprintln!("odometry: {run}");
    let loops = run["loop_edges"].as_u64().expect("loop edges");
    assert!(loops >= 1, "the way back closes loops onto the way out: {run}");
    let v = gtsam(&g2o, &env.dir.join("optimised.txt"));
    eprintln!("gtsam: {v}");
    assert_eq!(v["nodes"], 43);
    assert_eq!(v["factors"].as_u64(), Some(42 + loops + 1), "the odometry edges, the loops, the prior");
    let (before, after) = (v["before"].as_f64().expect("error"), v["after"].as_f64().expect("error"));
    assert!(after <= before, "the optimiser lowers the graph's error: {before} -> {after}");
    // The odometry and the loops agree: optimising moves no pose far.
    let (odometry, optimised) = (poses(&out), poses(&env.dir.join("optimised.txt")));
    let moved = odometry
        .iter()
        .zip(&optimised)
        .map(|(a, b)| (a.translation.vector - b.translation.vector).norm())
        .fold(0.0, f64::max);
    assert!(moved < 0.3, "a pose moved {moved:.2} m");
}
