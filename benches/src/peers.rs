//! Same-run peers: every pair of a pairs folder registered by our service, by Open3D's FPFH + RANSAC (the
//! tutorial's global registration) and by KISS-Matcher (Faster-PFH, k-core pruning, GNC-TLS), one pair after
//! the other in the same run, scored alike; then the service's pose-stage ablation (RANSAC and cliques on
//! learned, geometric and both correspondences) on the same pairs.

use crate::child::Namespace;
use crate::error::{BenchError, client, io};
use crate::peer_process::PeerProcess;
use crate::report::Report;
use crate::table::Table;
use cofinet_geometry::cloud::se3::from_rows;
use cofinet_geometry::eval::{PairKind, rre_deg, rte};
use cofinet_ipc_client::{Client, Estimator, MatchSource, RegisterOptions};
use nalgebra::Isometry3;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The Python peers' `handle` ([`PeerProcess`]): a job `{"method": "open3d" | "kiss", "src", "tgt", "voxel",
/// "scale", "iterations", "confidence"}`, its answer `{"transform", "seconds"}`. `seconds` runs from
/// the clouds in memory to the pose (Open3D: voxel grid, normals, FPFH, RANSAC; KISS-Matcher: its whole
/// `estimate`), as the service's own time does; file reading is outside it.
const PEER_SCRIPT: &str = r#"
import time
import numpy as np
import open3d as o3d
import kiss_matcher
reg = o3d.pipelines.registration
o3d.utility.random.seed(0)
def open3d(job, src, tgt):
    v = job["voxel"]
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
    return np.asarray(r.transformation)
def kiss(job, src, tgt):
    k = job["scale"]
    a = (np.asarray(src.points) * k).astype(np.float32)
    b = (np.asarray(tgt.points) * k).astype(np.float32)
    m = kiss_matcher.KISSMatcher(kiss_matcher.KISSMatcherConfig(job["voxel"]))
    sol = m.estimate(a, b)
    t = np.eye(4)
    t[:3, :3] = np.asarray(sol.rotation)
    t[:3, 3] = np.asarray(sol.translation).ravel() / k
    return t
def handle(job):
    src, tgt = o3d.io.read_point_cloud(job["src"]), o3d.io.read_point_cloud(job["tgt"])
    t = time.perf_counter()
    pose = open3d(job, src, tgt) if job["method"] == "open3d" else kiss(job, src, tgt)
    return {"transform": pose.tolist(), "seconds": time.perf_counter() - t}
serve(handle)
"#;

/// A pair of the folder.
struct Entry {
    name: String,
    kind: PairKind,
    src: PathBuf,
    tgt: PathBuf,
    gt: Isometry3<f64>,
}

/// One method's result on one pair.
#[derive(Clone, Copy)]
struct Outcome {
    rre: f64,
    rte: f64,
    registered: bool,
    /// The service's confidence flag (the peers have none).
    confident: Option<bool>,
    /// From the clouds in memory to the pose (the service's own time for the service).
    compute_s: f64,
    /// As the bench saw it: the client's round trip, the Python peer's job from request to answer line.
    wall_s: f64,
    /// The method gave no pose for this pair (an error, a crash, no answer in time): not registered.
    failed: bool,
}

impl Outcome {
    /// A pair the method gave no pose for, after `wall_s` seconds.
    fn failed(wall_s: f64) -> Self {
        Self {
            rre: f64::NAN,
            rte: f64::NAN,
            registered: false,
            confident: None,
            compute_s: f64::NAN,
            wall_s,
            failed: true,
        }
    }
}

/// Open3D's tutorial voxel by kind: 5 cm rooms, 5 mm for the 15 cm bunny, 30 cm LiDAR.
fn open3d_voxel(kind: PairKind) -> f64 {
    match kind {
        PairKind::Object => 0.005,
        PairKind::Lidar => 0.3,
        PairKind::Indoor => 0.05,
    }
}

/// KISS-Matcher's voxel and the factor the clouds are scaled by first (it refuses voxels under about 1 cm:
/// object scans are registered ten times larger at 5 cm, the translation scaled back).
fn kiss_voxel(kind: PairKind) -> (f64, f64) {
    match kind {
        PairKind::Object => (0.05, 10.0),
        PairKind::Lidar => (0.3, 1.0),
        PairKind::Indoor => (0.05, 1.0),
    }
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
            kind: PairKind::from_name(e.get("kind").and_then(Value::as_str).unwrap_or("indoor-rgbd")),
            src: dir.join(s("src")?),
            tgt: dir.join(s("tgt")?),
            gt: from_rows(&rows),
        });
    }
    Ok(out)
}

/// A Python with Open3D and KISS-Matcher: `--python`, else `$COFINET_OPEN3D_PYTHON`, else the peers'
/// virtual environment (`pip install open3d kiss-matcher` there when missing).
fn peers_python(given: Option<PathBuf>) -> Result<PathBuf, BenchError> {
    crate::python::peers_venv(given, "COFINET_OPEN3D_PYTHON", "open3d, kiss_matcher", &["open3d", "kiss-matcher"])
}

/// A Python peer's configuration.
#[derive(Clone, Copy)]
enum Peer {
    Open3d { iterations: u64, confidence: f64 },
    Kiss,
}

/// Longest a Python peer may take over one pair before it counts as failed there (and is restarted).
const PEER_LIMIT: Duration = Duration::from_secs(900);

/// Registers one pair with a Python peer: the transform, the peer's own seconds and the job's wall seconds,
/// or why the peer gave none.
fn ask_peer(peers: &mut PeerProcess, e: &Entry, peer: Peer) -> Result<(Isometry3<f64>, f64, f64), String> {
    let job = match peer {
        Peer::Open3d { iterations, confidence } => json!({"method": "open3d", "src": e.src, "tgt": e.tgt,
            "voxel": open3d_voxel(e.kind), "iterations": iterations, "confidence": confidence}),
        Peer::Kiss => {
            let (voxel, scale) = kiss_voxel(e.kind);
            json!({"method": "kiss", "src": e.src, "tgt": e.tgt, "voxel": voxel, "scale": scale})
        }
    };
    let t = Instant::now();
    let v = peers.ask(&job, PEER_LIMIT)?;
    let wall = t.elapsed().as_secs_f64();
    let rows: [[f64; 4]; 4] = serde_json::from_value(v["transform"].clone())
        .map_err(|_| format!("an answer without a 4x4 transform: {v}"))?;
    Ok((from_rows(&rows), v["seconds"].as_f64().unwrap_or(f64::NAN), wall))
}

/// A method of the comparison.
enum Method {
    /// The service with these options.
    Service(RegisterOptions),
    /// A Python peer.
    Python(Peer),
}

fn outcome(e: &Entry, src: &[[f32; 3]], est: &Isometry3<f64>, compute_s: f64, wall_s: f64) -> Outcome {
    let registered = e.kind.registered(src, est, &e.gt);
    let (rre, rte) = (rre_deg(est, &e.gt), rte(est, &e.gt));
    Outcome { rre, rte, registered, confident: None, compute_s, wall_s, failed: false }
}

/// The service's pose-stage variants: each estimator on each correspondence source.
fn ablation_variants() -> Vec<(String, RegisterOptions)> {
    let mut out = Vec::new();
    for estimator in [Estimator::Ransac, Estimator::Clique] {
        for matches in [MatchSource::Learned, MatchSource::Geometric, MatchSource::Both] {
            let name = format!("{} on {}", estimator.name(), matches.name());
            out.push((
                name,
                RegisterOptions { estimator: Some(estimator), matches: Some(matches), ..RegisterOptions::default() },
            ));
        }
    }
    out
}

/// Registers every pair of `dir` with the service (shipped weights, its default preset), Open3D (100,000
/// iterations at 0.999; with `strong`, also 4,000,000 at 0.9999) and KISS-Matcher, one pair at a time; then
/// the service's ablation variants.
pub fn run(dir: &Path, python: Option<PathBuf>, strong: bool) -> Result<Report, BenchError> {
    let entries = read_pairs(dir)?;
    let python = peers_python(python)?;
    let versions = crate::python::versions(&python, &[("open3d", "Open3D"), ("kiss_matcher", "kiss-matcher")]);
    let log = python_log();
    eprintln!("peers: the Python peers' own output goes to {}", log.display());
    let mut peers = PeerProcess::new(&python, PEER_SCRIPT, &log);
    let ns = Namespace::new("peers");
    let args: Vec<String> = ["--engine", "model", "--idle-timeout", "900"].map(String::from).to_vec();
    let _service = ns.start_service(&args, Duration::from_secs(180))?;
    let mut c = Client::connect(ns.client_options(Duration::from_secs(300), 320_000))
        .map_err(client("connecting to the model service"))?;
    let mut methods: Vec<(String, Method)> = vec![
        ("cofinet-rs service".into(), Method::Service(RegisterOptions::default())),
        ("KISS-Matcher".into(), Method::Python(Peer::Kiss)),
        (
            "Open3D FPFH + RANSAC 100k / 0.999".into(),
            Method::Python(Peer::Open3d { iterations: 100_000, confidence: 0.999 }),
        ),
    ];
    if strong {
        methods.push((
            "Open3D FPFH + RANSAC 4M / 0.9999".into(),
            Method::Python(Peer::Open3d { iterations: 4_000_000, confidence: 0.9999 }),
        ));
    }
    let peer_count = methods.len();
    for (name, opts) in ablation_variants() {
        methods.push((format!("service: {name}"), Method::Service(opts)));
    }
    let mut results: Vec<Vec<Outcome>> = vec![Vec::new(); methods.len()];
    for (i, e) in entries.iter().enumerate() {
        eprintln!("peers: {}/{} {}", i + 1, entries.len(), e.name);
        let read = |p: &Path| cofinet_io::read_points(p).map_err(|x| BenchError::Data(format!("{}: {x}", p.display())));
        let (src, tgt) = (read(&e.src)?, read(&e.tgt)?);
        for (k, (name, method)) in methods.iter().enumerate() {
            let t = Instant::now();
            let o = match method {
                Method::Service(opts) => match c.register(&src, &tgt, opts) {
                    Ok(r) => {
                        let wall = t.elapsed().as_secs_f64();
                        let est = from_rows(&r.transform);
                        Outcome {
                            confident: Some(r.confident),
                            ..outcome(e, &src, &est, r.service_us as f64 / 1e6, wall)
                        }
                    }
                    Err(x) => {
                        eprintln!("peers: {name} failed on {}: {x}", e.name);
                        Outcome::failed(t.elapsed().as_secs_f64())
                    }
                },
                Method::Python(peer) => match ask_peer(&mut peers, e, *peer) {
                    Ok((est, seconds, wall)) => outcome(e, &src, &est, seconds, wall),
                    Err(x) => {
                        eprintln!("peers: {name} failed on {}: {x}", e.name);
                        Outcome::failed(t.elapsed().as_secs_f64())
                    }
                },
            };
            results[k].push(o);
        }
    }
    let names: Vec<&str> = methods.iter().map(|(n, _)| n.as_str()).collect();
    let mut tables = vec![summary(&entries, &names[..peer_count], &results[..peer_count])];
    tables.push(ablation(&entries, &names[peer_count..], &results[peer_count..]));
    tables.push(per_pair(&entries, &names[..peer_count], &results[..peer_count]));
    let threads = std::thread::available_parallelism().map_or(0, |n| n.get());
    Ok(Report {
        title: "peers: cofinet-rs, KISS-Matcher and Open3D FPFH + RANSAC on the same pairs, same run".into(),
        facts: vec![
            ("pairs".into(), format!("{} pairs of {}", entries.len(), dir.display())),
            ("machine".into(), format!("{threads} hardware threads; the service on the CPU backend")),
            ("service".into(), "model engine, shipped weights, its default preset (indoor_light)".into()),
            ("peers".into(), format!("{versions}, in one Python process (their own thread pools)")),
        ],
        rows: Vec::new(),
        tables,
    })
}

/// The median of the finite values (a failed pair has no compute time).
fn median(v: Vec<f64>) -> Option<f64> {
    let finite: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    cofinet_geometry::eval::Percentiles::median(&finite)
}

/// Where the Python peers' own output goes: beside their virtual environment, one file a run.
fn python_log() -> PathBuf {
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(std::env::temp_dir);
    let dir = home.join(".cache/cofinet");
    let _ = std::fs::create_dir_all(&dir);
    let log = dir.join("peers-python.log");
    let _ = std::fs::remove_file(&log);
    log
}

/// "R of N", and how many of the N the method failed on, if any.
fn registered<'a>(of: impl IntoIterator<Item = &'a Outcome>) -> String {
    let (mut n, mut ok, mut failed) = (0, 0, 0);
    for o in of {
        n += 1;
        ok += usize::from(o.registered);
        failed += usize::from(o.failed);
    }
    match failed {
        0 => format!("{ok} of {n}"),
        f => format!("{ok} of {n} ({f} failed)"),
    }
}

fn kinds_of(entries: &[Entry]) -> Vec<PairKind> {
    let mut kinds: Vec<PairKind> = entries.iter().map(|e| e.kind).collect();
    kinds.sort_unstable();
    kinds.dedup();
    kinds
}

fn seconds(v: Option<f64>) -> Value {
    json!(v.map(|s| format!("{s:.2}")))
}

/// Per kind and method (and all kinds): registered, confident right / wrong, median errors of the
/// registered ones, median compute and wall seconds.
fn summary(entries: &[Entry], names: &[&str], results: &[Vec<Outcome>]) -> Table {
    let mut t = Table::new(
        "registration recall, side by side",
        &[
            "kind",
            "criterion",
            "method",
            "registered",
            "confident right / wrong",
            "median RRE deg",
            "median RTE m",
            "median compute s",
            "median wall s",
        ],
    );
    let mut groups: Vec<(String, &str, Vec<usize>)> = kinds_of(entries)
        .into_iter()
        .map(|k| {
            let idx = (0..entries.len()).filter(|&i| entries[i].kind == k).collect();
            (k.name().to_owned(), k.criterion(), idx)
        })
        .collect();
    groups.push(("all".into(), "by kind", (0..entries.len()).collect()));
    for (kind, criterion, idx) in &groups {
        for (name, res) in names.iter().zip(results) {
            let of: Vec<Outcome> = idx.iter().map(|&i| res[i]).collect();
            let ok: Vec<Outcome> = of.iter().filter(|o| o.registered).copied().collect();
            let confident = match of.iter().any(|o| o.confident.is_some()) {
                true => {
                    let right = of.iter().filter(|o| o.confident == Some(true) && o.registered).count();
                    let wrong = of.iter().filter(|o| o.confident == Some(true) && !o.registered).count();
                    json!(format!("{right} / {wrong}"))
                }
                false => json!("-"),
            };
            t.push(vec![
                json!(kind),
                json!(criterion),
                json!(name),
                json!(registered(&of)),
                confident,
                json!(median(ok.iter().map(|o| o.rre).collect()).map(|v| format!("{v:.2}"))),
                json!(median(ok.iter().map(|o| o.rte).collect()).map(|v| format!("{v:.3}"))),
                seconds(median(of.iter().map(|o| o.compute_s).collect())),
                seconds(median(of.iter().map(|o| o.wall_s).collect())),
            ]);
        }
    }
    let service = median(results[0].iter().map(|o| o.wall_s).collect());
    let kiss = names
        .iter()
        .position(|n| *n == "KISS-Matcher")
        .and_then(|k| median(results[k].iter().map(|o| o.compute_s).collect()));
    let ratio = match (service, kiss) {
        (Some(s), Some(k)) if k > 0.0 => format!(
            " In this run the service's median request-to-answer time over all pairs is {:.2}x KISS-Matcher's median compute time.",
            s / k
        ),
        _ => String::new(),
    };
    t.caption = Some(format!(
        "Every pair through every method, one after the other, in this run. Compute: from the clouds in \
         memory to the pose (the service's own time from receipt to answer; Open3D: voxel grid, normals at 2 \
         voxels, FPFH at 5 voxels, mutual-filtered RANSAC at 1.5 voxels with edge-length and distance checks, \
         seeded; KISS-Matcher: its estimate with its defaults). Wall: the client's round trip for the service, \
         the job from request to answer (file reading included) for the Python peers. Voxels by kind: Open3D \
         0.05 m rooms, 0.005 m objects, 0.3 m LiDAR; KISS-Matcher 0.05 m rooms, objects scaled x10 at 0.05 m, \
         0.3 m LiDAR. Confident: the service's flag on registered (right) and unregistered (wrong) pairs.{ratio}"
    ));
    t
}

/// The service's variants per kind: registered, confident right / wrong, median compute seconds.
fn ablation(entries: &[Entry], names: &[&str], results: &[Vec<Outcome>]) -> Table {
    let kinds = kinds_of(entries);
    let mut cols: Vec<String> = vec!["variant".into()];
    cols.extend(kinds.iter().map(|k| k.name().to_owned()));
    cols.extend(["all".into(), "confident right / wrong".into(), "median compute s".into()]);
    let refs: Vec<&str> = cols.iter().map(String::as_str).collect();
    let mut t = Table::new("ablation: the service's pose stage, estimator x correspondences", &refs);
    for (name, res) in names.iter().zip(results) {
        let mut row = vec![json!(name.trim_start_matches("service: "))];
        for k in &kinds {
            let of: Vec<&Outcome> = entries.iter().zip(res).filter(|(e, _)| e.kind == *k).map(|(_, o)| o).collect();
            row.push(json!(format!("{} of {}", of.iter().filter(|o| o.registered).count(), of.len())));
        }
        let right = res.iter().filter(|o| o.confident == Some(true) && o.registered).count();
        let wrong = res.iter().filter(|o| o.confident == Some(true) && !o.registered).count();
        row.push(json!(registered(res)));
        row.push(json!(format!("{right} / {wrong}")));
        row.push(seconds(median(res.iter().map(|o| o.compute_s).collect())));
        t.push(row);
    }
    t.caption = Some(
        "The same service and pairs, each request with an explicit estimator (at the preset's inlier distance) \
         and correspondence source; ICP, the competition of candidates on overlap and the confidence rule as \
         the preset has them."
            .into(),
    );
    t
}

/// Per pair: RRE deg / RTE m / registered / compute seconds for each method.
fn per_pair(entries: &[Entry], names: &[&str], results: &[Vec<Outcome>]) -> Table {
    let mut cols = vec!["pair", "kind"];
    cols.extend_from_slice(names);
    let mut t = Table::new("per pair: RRE deg / RTE m / registered / compute s", &cols);
    for (i, e) in entries.iter().enumerate() {
        let mut row = vec![json!(e.name), json!(e.kind.name())];
        for res in results {
            let o = res[i];
            let flag = match o.confident {
                Some(true) => ", confident",
                _ => "",
            };
            if o.failed {
                row.push(json!("failed"));
                continue;
            }
            row.push(json!(format!(
                "{:.2} / {:.3} / {}{flag} / {:.2}",
                o.rre,
                o.rte,
                if o.registered { "yes" } else { "no" },
                o.compute_s
            )));
        }
        t.push(row);
    }
    t
}
