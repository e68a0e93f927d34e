//! Same-run peers: every pair of a pairs folder registered by our service and by Open3D's FPFH + RANSAC
//! (the tutorial's global registration), one pair after the other in the same run, scored alike.

use crate::child::Namespace;
use crate::error::{BenchError, client, io};
use crate::report::Report;
use crate::table::Table;
use cofinet::eval::{rre_deg, rte};
use cofinet_client::{Client, RegisterOptions};
use nalgebra::{Matrix4, Point3};
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Open3D's side: reads one job per stdin line (`{"src", "tgt", "voxel", "iterations", "confidence"}`),
/// answers one line each (`{"transform", "seconds"}`); `seconds` runs from the clouds in memory to the
/// RANSAC result (voxel grid, normals, FPFH, RANSAC), as our round trip does.
const OPEN3D_SCRIPT: &str = r#"
import json, sys, time
import numpy as np
import open3d as o3d
reg = o3d.pipelines.registration
for line in sys.stdin:
    job = json.loads(line)
    src, tgt = o3d.io.read_point_cloud(job["src"]), o3d.io.read_point_cloud(job["tgt"])
    v = job["voxel"]
    t = time.perf_counter()
    def features(pc):
        down = pc.voxel_down_sample(v)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
        f = reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100))
        return down, f
    (s, fs), (d, fd) = features(src), features(tgt)
    r = reg.registration_ransac_based_on_feature_matching(
        s, d, fs, fd, True, 1.5 * v, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)],
        reg.RANSACConvergenceCriteria(job["iterations"], job["confidence"]))
    print(json.dumps({"transform": np.asarray(r.transformation).tolist(), "seconds": time.perf_counter() - t}), flush=True)
"#;

/// A pair of the folder.
struct Entry {
    name: String,
    kind: String,
    src: PathBuf,
    tgt: PathBuf,
    gt: Matrix4<f64>,
}

/// One method's result on one pair.
#[derive(Clone, Copy)]
struct Outcome {
    rre: f64,
    rte: f64,
    registered: bool,
    seconds: f64,
}

/// The tutorial's voxel by scene size, metres: 3DMatch-like rooms, the 15 cm bunny, LiDAR.
fn voxel_for(kind: &str) -> f64 {
    match kind {
        "object-scan" => 0.005,
        "outdoor-lidar" => 0.3,
        _ => 0.05,
    }
}

/// Whether a pose counts as registered: 3DMatch's RMSE of the source under the estimate against the truth
/// under 0.2 m (indoor), RRE < 15 deg and RTE < 2 cm (object scans), KITTI's RRE < 5 deg and RTE < 2 m.
fn criterion(kind: &str) -> &'static str {
    match kind {
        "object-scan" => "RRE < 15 deg, RTE < 0.02 m",
        "outdoor-lidar" => "RRE < 5 deg, RTE < 2 m",
        _ => "RMSE < 0.2 m",
    }
}

fn outcome(e: &Entry, src: &[[f32; 3]], est: &Matrix4<f64>, seconds: f64) -> Outcome {
    let (rre, rte) = (rre_deg(est, &e.gt), rte(est, &e.gt));
    let registered = match e.kind.as_str() {
        "object-scan" => rre < 15.0 && rte < 0.02,
        "outdoor-lidar" => rre < 5.0 && rte < 2.0,
        _ => rmse(src, est, &e.gt) < 0.2,
    };
    Outcome { rre, rte, registered, seconds }
}

/// RMS distance of (at most 10,000 of) the source points between the estimate and the truth.
fn rmse(src: &[[f32; 3]], est: &Matrix4<f64>, gt: &Matrix4<f64>) -> f64 {
    let step = (src.len() / 10_000).max(1);
    let d: Vec<f64> = src
        .iter()
        .step_by(step)
        .map(|p| {
            let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            (est.transform_point(&p) - gt.transform_point(&p)).norm_squared()
        })
        .collect();
    (d.iter().sum::<f64>() / d.len().max(1) as f64).sqrt()
}

fn read_pairs(dir: &Path) -> Result<Vec<Entry>, BenchError> {
    let path = dir.join("pairs.json");
    let text = std::fs::read_to_string(&path).map_err(io(format!("reading {}", path.display())))?;
    let list: Value = serde_json::from_str(&text).map_err(|e| BenchError::Data(format!("{}: {e}", path.display())))?;
    let bad = |what: &str| BenchError::Data(format!("{}: an entry without {what}", path.display()));
    let mut out = Vec::new();
    for e in list.as_array().ok_or_else(|| bad("a list"))? {
        let s = |k: &str| e.get(k).and_then(Value::as_str).ok_or_else(|| bad(k));
        let rows: [[f64; 4]; 4] =
            serde_json::from_value(e.get("T_src_to_tgt").cloned().ok_or_else(|| bad("T_src_to_tgt"))?)
                .map_err(|_| bad("a 4x4 T_src_to_tgt"))?;
        out.push(Entry {
            name: s("name")?.to_owned(),
            kind: e.get("kind").and_then(Value::as_str).unwrap_or("indoor-rgbd").to_owned(),
            src: dir.join(s("src")?),
            tgt: dir.join(s("tgt")?),
            gt: Matrix4::from_fn(|r, c| rows[r][c]),
        });
    }
    Ok(out)
}

/// A Python with Open3D: `--python`, else `$COFINET_OPEN3D_PYTHON`, else a virtual environment under
/// `~/.cache/cofinet/open3d-venv`, created (`python3 -m venv`, `pip install open3d`) when missing.
fn open3d_python(given: Option<PathBuf>) -> Result<PathBuf, BenchError> {
    if let Some(p) = given.or_else(|| std::env::var_os("COFINET_OPEN3D_PYTHON").map(PathBuf::from)) {
        return Ok(p);
    }
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let venv = home.join(".cache/cofinet/open3d-venv");
    let python = venv.join("bin/python");
    let has_open3d = |p: &Path| Command::new(p).args(["-c", "import open3d"]).status().is_ok_and(|s| s.success());
    if python.is_file() && has_open3d(&python) {
        return Ok(python);
    }
    eprintln!("peers: creating {} with open3d (once; several hundred MB)", venv.display());
    let run = |c: &mut Command, what: &str| -> Result<(), BenchError> {
        let s = c.status().map_err(io(what.to_owned()))?;
        s.success().then_some(()).ok_or_else(|| BenchError::Child(format!("{what} failed ({s})")))
    };
    run(Command::new("python3").arg("-m").arg("venv").arg(&venv), "python3 -m venv")?;
    run(Command::new(venv.join("bin/pip")).args(["install", "--quiet", "open3d"]), "pip install open3d")?;
    Ok(python)
}

/// Open3D's registration process, kept for the whole run (one import).
struct Open3d {
    child: std::process::Child,
    out: BufReader<std::process::ChildStdout>,
}

impl Open3d {
    fn start(python: &Path) -> Result<Self, BenchError> {
        let mut child = Command::new(python)
            .args(["-c", OPEN3D_SCRIPT])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(io(format!("starting {}", python.display())))?;
        let out = BufReader::new(child.stdout.take().ok_or_else(|| BenchError::Child("no stdout".into()))?);
        Ok(Self { child, out })
    }

    /// Registers one pair; the transform and Open3D's own seconds.
    fn register(&mut self, e: &Entry, iterations: u64, confidence: f64) -> Result<(Matrix4<f64>, f64), BenchError> {
        let job = json!({"src": e.src, "tgt": e.tgt, "voxel": voxel_for(&e.kind), "iterations": iterations, "confidence": confidence});
        let stdin = self.child.stdin.as_mut().ok_or_else(|| BenchError::Child("no stdin".into()))?;
        writeln!(stdin, "{job}").map_err(io("writing to open3d"))?;
        let mut line = String::new();
        self.out.read_line(&mut line).map_err(io("reading from open3d"))?;
        let v: Value = serde_json::from_str(&line)
            .map_err(|e2| BenchError::Child(format!("open3d on {}: {e2}: {line:?}", e.name)))?;
        let rows: [[f64; 4]; 4] = serde_json::from_value(v["transform"].clone())
            .map_err(|_| BenchError::Child(format!("open3d on {}: no transform", e.name)))?;
        Ok((Matrix4::from_fn(|r, c| rows[r][c]), v["seconds"].as_f64().unwrap_or(f64::NAN)))
    }
}

impl Drop for Open3d {
    fn drop(&mut self) {
        drop(self.child.stdin.take());
        let _ = self.child.wait();
    }
}

/// Registers every pair of `dir` with the service (shipped weights, its default preset) and with Open3D
/// (100,000 iterations at 0.999; with `strong`, also 4,000,000 at 0.9999), one pair at a time.
pub fn run(dir: &Path, python: Option<PathBuf>, strong: bool) -> Result<Report, BenchError> {
    let entries = read_pairs(dir)?;
    let python = open3d_python(python)?;
    let mut open3d = Open3d::start(&python)?;
    let ns = Namespace::new("peers");
    let args: Vec<String> = ["--engine", "model", "--idle-timeout", "900"].map(String::from).to_vec();
    let _service = ns.start_service(&args, Duration::from_secs(180))?;
    let mut c = Client::connect(ns.client_options(Duration::from_secs(300), 320_000))
        .map_err(client("connecting to the model service"))?;
    let mut methods = vec![("cofinet-rs service", 0u64, 0.0), ("Open3D FPFH + RANSAC 100k / 0.999", 100_000, 0.999)];
    if strong {
        methods.push(("Open3D FPFH + RANSAC 4M / 0.9999", 4_000_000, 0.9999));
    }
    let mut per_pair = Table::new("per pair: RRE deg / RTE m / registered / seconds", &["pair", "kind"]);
    for (m, _, _) in &methods {
        per_pair.columns.push((*m).to_owned());
    }
    let mut results: Vec<Vec<Outcome>> = vec![Vec::new(); methods.len()];
    for (i, e) in entries.iter().enumerate() {
        eprintln!("peers: {}/{} {}", i + 1, entries.len(), e.name);
        let src =
            cofinet::io::read_points(&e.src).map_err(|x| BenchError::Data(format!("{}: {x}", e.src.display())))?;
        let tgt =
            cofinet::io::read_points(&e.tgt).map_err(|x| BenchError::Data(format!("{}: {x}", e.tgt.display())))?;
        let mut row = vec![json!(e.name), json!(e.kind)];
        for (k, (_, iterations, confidence)) in methods.iter().enumerate() {
            let o = if k == 0 {
                let t = Instant::now();
                let r = c
                    .register(&src, &tgt, &RegisterOptions::default())
                    .map_err(client(format!("registering {}", e.name)))?;
                outcome(e, &src, &Matrix4::from_fn(|a, b| r.transform[a][b]), t.elapsed().as_secs_f64())
            } else {
                let (est, seconds) = open3d.register(e, *iterations, *confidence)?;
                outcome(e, &src, &est, seconds)
            };
            row.push(json!(format!(
                "{:.2} / {:.3} / {} / {:.2}",
                o.rre,
                o.rte,
                if o.registered { "yes" } else { "no" },
                o.seconds
            )));
            results[k].push(o);
        }
        per_pair.push(row);
    }
    // The summary: per kind and method, registered pairs, median RRE / RTE of the registered ones, seconds.
    let mut kinds: Vec<&str> = entries.iter().map(|e| e.kind.as_str()).collect();
    kinds.dedup();
    kinds.sort_unstable();
    kinds.dedup();
    let mut summary = Table::new(
        "registration recall, side by side",
        &["kind", "criterion", "method", "registered", "median RRE deg", "median RTE m", "median s / pair"],
    );
    for kind in &kinds {
        for (k, (m, _, _)) in methods.iter().enumerate() {
            let of_kind: Vec<Outcome> =
                entries.iter().zip(&results[k]).filter(|(e, _)| e.kind == *kind).map(|(_, o)| *o).collect();
            let ok: Vec<Outcome> = of_kind.iter().filter(|o| o.registered).copied().collect();
            summary.push(vec![
                json!(kind),
                json!(criterion(kind)),
                json!(m),
                json!(format!("{} of {}", ok.len(), of_kind.len())),
                json!(median(ok.iter().map(|o| o.rre).collect()).map(|v| format!("{v:.2}"))),
                json!(median(ok.iter().map(|o| o.rte).collect()).map(|v| format!("{v:.3}"))),
                json!(median(of_kind.iter().map(|o| o.seconds).collect()).map(|v| format!("{v:.2}"))),
            ]);
        }
    }
    summary.caption = Some(
        "Every pair through both, one after the other, in this run. Seconds: our client's round trip (the \
         service's whole pipeline); Open3D's from the clouds in memory to the RANSAC pose (voxel grid, normals \
         at 2 voxels, FPFH at 5 voxels, mutual-filtered RANSAC at 1.5 voxels with edge-length and distance \
         checks). Voxel by scene size: 0.05 m rooms, 0.005 m objects, 0.3 m LiDAR."
            .into(),
    );
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    Ok(Report {
        title: "peers: cofinet-rs and Open3D FPFH + RANSAC on the same pairs, same run".into(),
        facts: vec![
            ("pairs".into(), format!("{} pairs of {}", entries.len(), dir.display())),
            ("machine".into(), format!("{threads} hardware threads; the service on the CPU backend")),
            (
                "service".into(),
                "model engine, shipped weights, its default preset (indoor_light: RANSAC then ICP)".into(),
            ),
            ("open3d".into(), format!("{} (its own thread pool)", python.display())),
        ],
        rows: Vec::new(),
        tables: vec![summary, per_pair],
    })
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    (!v.is_empty()).then(|| v[v.len() / 2])
}
