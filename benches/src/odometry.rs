//! `cofinet-bench odometry`: a scan sequence through the front-end (`cofinet-client odometry`'s own code:
//! tracking here, full registrations by a model service of this build) beside KISS-ICP's Python package on
//! the same scans, alternating, in the same run: scans a second, each stage's median, and how far apart the
//! two trajectories are (and each from the truth where given).

use crate::child::Namespace;
use crate::error::{BenchError, io};
use crate::report::Report;
use crate::table::Table;
use cofinet_geometry::eval::trajectory::{ate_rmse, rpe};
use cofinet_ipc_client::odometry::{Action, Odometry, OdometrySettings, list_scans, rigid_poses};
use cofinet_ipc_client::{Preset, RegisterOptions};
use nalgebra::Isometry3;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// Reads every scan with Open3D and tracks it with KISS-ICP's own pipeline class (its default
/// configuration; no per-point times, so no deskewing, as ours), timing the loop; writes the poses as KITTI
/// lines and prints the loop's seconds.
const KISS_SCRIPT: &str = r#"
import json, sys, time
import numpy as np, open3d as o3d
from kiss_icp.config.parser import KISSConfig
from kiss_icp.kiss_icp import KissICP
out, scans = sys.argv[1], sys.argv[2:]
config = KISSConfig()
config.data.deskew = False
config.mapping.voxel_size = config.data.max_range / 100.0
odometry, poses = KissICP(config), []
start = time.perf_counter()
for scan in scans:
    points = np.asarray(o3d.io.read_point_cloud(scan).points, dtype=np.float64)
    odometry.register_frame(points, np.array([]))
    poses.append(odometry.last_pose[:3].reshape(-1).copy())
wall = time.perf_counter() - start
np.savetxt(out, poses)
print(json.dumps({"wall_s": wall, "voxel_m": config.mapping.voxel_size, "max_range_m": config.data.max_range}))
"#;

/// What the bench needs beside the scans.
pub struct OdometryBench {
    /// The scans: a folder or a list file, as `cofinet-client odometry` takes.
    pub input: PathBuf,
    /// True poses, KITTI lines, one a scan.
    pub gt: Option<PathBuf>,
    /// A Python with kiss-icp and open3d.
    pub python: Option<PathBuf>,
    /// Runs of each (alternating).
    pub runs: usize,
    /// The full registrations' preset.
    pub preset: Preset,
}

/// A Python with kiss-icp and Open3D: the given one, `$COFINET_KISS_ICP_PYTHON`, else the peers' virtual
/// environment (`pip install kiss-icp open3d` there when missing).
fn kiss_python(given: Option<PathBuf>) -> Result<PathBuf, BenchError> {
    crate::python::peers_venv(given, "COFINET_KISS_ICP_PYTHON", "kiss_icp, open3d", &["kiss-icp", "open3d"])
}

/// One KISS-ICP run: its poses and its loop's seconds.
fn kiss(python: &Path, scans: &[PathBuf], out: &Path) -> Result<(Vec<Isometry3<f64>>, Value), BenchError> {
    let o = Command::new(python)
        .args(["-c", KISS_SCRIPT])
        .arg(out)
        .args(scans)
        .output()
        .map_err(io("starting KISS-ICP"))?;
    if !o.status.success() {
        return Err(BenchError::Child(format!("KISS-ICP failed: {}", String::from_utf8_lossy(&o.stderr))));
    }
    let v: Value = serde_json::from_slice(&o.stdout)
        .map_err(|e| BenchError::Child(format!("KISS-ICP's answer: {e}: {}", String::from_utf8_lossy(&o.stdout))))?;
    let poses = cofinet_io::read_kitti_poses(out).map_err(|e| BenchError::Data(e.to_string()))?;
    Ok((rigid_poses(&poses), v))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The largest and the last distance between two trajectories' positions (metres), and the last rotation
/// between them (degrees).
fn apart(a: &[Isometry3<f64>], b: &[Isometry3<f64>]) -> (f64, f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(p, q)| (p.translation.vector - q.translation.vector).norm()).collect();
    let last = a.last().zip(b.last()).map_or(f64::NAN, |(p, q)| (p.inverse() * q).rotation.angle().to_degrees());
    (d.iter().copied().fold(0.0, f64::max), d.last().copied().unwrap_or(f64::NAN), last)
}

pub fn run(bench: &OdometryBench) -> Result<Report, BenchError> {
    let scans = list_scans(&bench.input).map_err(BenchError::Data)?;
    let gt = bench
        .gt
        .as_ref()
        .map(|p| cofinet_io::read_kitti_poses(p).map(|m| rigid_poses(&m)).map_err(|e| BenchError::Data(e.to_string())))
        .transpose()?;
    let python = kiss_python(bench.python.clone())?;
    let versions = crate::python::versions(&python, &[("kiss_icp", "kiss-icp"), ("open3d", "Open3D")]);
    let ns = Namespace::new("odometry");
    let args: Vec<String> = ["--engine", "model", "--idle-timeout", "900"].map(String::from).to_vec();
    let _service = ns.start_service(&args, Duration::from_secs(180))?;
    let options = ns.client_options(Duration::from_secs(120), 200_000);
    let settings = OdometrySettings {
        register: RegisterOptions { preset: Some(bench.preset), ..RegisterOptions::default() },
        ..OdometrySettings::default()
    };
    let kiss_out = std::env::temp_dir().join(format!("cofinet-bench-kiss-{}.txt", std::process::id()));
    let (mut ours, mut theirs): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut first: Option<(Odometry, Vec<Isometry3<f64>>, Value)> = None;
    for k in 0..bench.runs.max(1) {
        eprintln!("odometry: run {}/{}", k + 1, bench.runs.max(1));
        let run = cofinet_ipc_client::odometry::run(&scans, &options, &settings, |_| {}).map_err(BenchError::Child)?;
        let (poses, v) = kiss(&python, &scans, &kiss_out)?;
        ours.push(run.scans_per_s());
        theirs.push(scans.len() as f64 / v["wall_s"].as_f64().unwrap_or(f64::NAN));
        first.get_or_insert((run, poses, v));
    }
    let _ = std::fs::remove_file(&kiss_out);
    let (run, kiss_poses, kiss_facts) = first.expect("at least one run");
    Ok(report(bench, &scans, &run, &kiss_poses, &kiss_facts, (median(ours), median(theirs)), gt.as_deref(), &versions))
}

/// The rates, our stages and actions, the two trajectories' distance and, with true poses, their errors.
#[allow(clippy::too_many_arguments)]
fn report(
    bench: &OdometryBench,
    scans: &[PathBuf],
    run: &Odometry,
    kiss_poses: &[Isometry3<f64>],
    kiss_facts: &Value,
    (ours_rate, kiss_rate): (f64, f64),
    gt: Option<&[Isometry3<f64>]>,
    versions: &str,
) -> Report {
    let poses = run.poses();
    let mut rate = Table::new(
        "scans a second (median of the runs; reading the scans included)",
        &["method", "scans_per_s", "ms_per_scan"],
    );
    rate.push(vec![json!("cofinet-rs front-end"), json!(ours_rate), json!(1e3 / ours_rate)]);
    rate.push(vec![json!(format!("KISS-ICP ({versions})")), json!(kiss_rate), json!(1e3 / kiss_rate)]);
    let (max_m, end_m, end_deg) = apart(&poses, kiss_poses);
    let mut between = Table::new(
        "the two trajectories",
        &["end_apart_m", "end_rotation_apart_deg", "largest_apart_m", "path_length_m"],
    );
    let path: f64 = kiss_poses.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum();
    between.push(vec![json!(end_m), json!(end_deg), json!(max_m), json!(path)]);
    let [stages, how] = our_tables(run);
    let mut tables = vec![rate, stages, how, between];
    tables.extend(gt.filter(|g| g.len() == poses.len()).map(|gt| truth_table(&poses, kiss_poses, gt)));
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    let ours = format!(
        "cofinet_ipc_client::odometry (what `cofinet-client odometry` runs): tracking in this process (voxel {:.2} m, max range {:.0} m), lost scans registered by a model service of this build ({} preset), all on the CPU",
        run.tracker.voxel,
        run.tracker.max_range,
        bench.preset.name()
    );
    let theirs = format!(
        "{versions}: its KissICP class at its defaults (voxel {} m, max range {} m, no deskewing), scans read with Open3D",
        kiss_facts["voxel_m"], kiss_facts["max_range_m"]
    );
    Report {
        title: "odometry: the cofinet-rs front-end and KISS-ICP on the same scans, same run".into(),
        facts: vec![
            ("scans".into(), format!("{} scans of `{}`", scans.len(), folder_name(&bench.input))),
            ("machine".into(), format!("{threads} hardware threads")),
            ("cofinet-rs".into(), ours),
            ("KISS-ICP".into(), theirs),
            ("runs".into(), format!("{} of each, alternating", bench.runs.max(1))),
        ],
        rows: Vec::new(),
        tables,
    }
}

/// The input's own name, without the machine's path to it.
fn folder_name(input: &Path) -> String {
    input.file_name().map_or_else(|| input.display().to_string(), |n| n.to_string_lossy().into_owned())
}

/// Our median per stage, and how each scan got its pose.
fn our_tables(run: &Odometry) -> [Table; 2] {
    let mut stages =
        Table::new("cofinet-rs: median per scan, milliseconds", &["read", "voxelise", "predict", "icp", "map"]);
    stages.push(run.stage_medians_us().iter().map(|&us| json!(us as f64 / 1e3)).collect());
    let columns = ["tracked", "registered_by_the_service", "kept_the_prediction", "keyframes", "loop_edges"];
    let mut how = Table::new("cofinet-rs: how each scan got its pose", &columns);
    how.push(vec![
        json!(run.count(Action::Tracked)),
        json!(run.count(Action::Registered)),
        json!(run.count(Action::Predicted)),
        json!(run.keyframes.len()),
        json!(run.loops.len()),
    ]);
    [stages, how]
}

/// ATE and RPE of both trajectories against the truth (expressed in the first scan's frame, as they are).
fn truth_table(ours: &[Isometry3<f64>], kiss: &[Isometry3<f64>], gt: &[Isometry3<f64>]) -> Table {
    let first = gt[0].inverse();
    let gt: Vec<Isometry3<f64>> = gt.iter().map(|p| first * p).collect();
    let mut truth = Table::new("against the true poses", &["method", "ate_m", "rpe_translation_m", "rpe_rotation_deg"]);
    for (name, p) in [("cofinet-rs front-end", ours), ("KISS-ICP", kiss)] {
        let (ate, rpe) = (ate_rmse(p, &gt), rpe(p, &gt));
        truth.push(vec![
            json!(name),
            json!(ate),
            json!(rpe.map(|r| r.translation_rmse_m)),
            json!(rpe.map(|r| r.rotation_mean_deg)),
        ]);
    }
    truth
}
