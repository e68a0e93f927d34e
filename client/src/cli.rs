//! The `cofinet-client` command line (in the library so that test crates can build the same binary).

use crate::choice::choice;
use crate::spawn::{AUTO_IDLE_TIMEOUT_S, spawn_service};
use crate::{
    Client, ClientError, ClientOptions, Estimator, MatchSource, PoseSource, Preset, RegisterOptions, Registration,
    ServiceStatus,
};
use clap::{Parser, Subcommand};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

/// Point-cloud registration through the cofinet service (started in the background if none runs).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Service name prefix (default: $COFINET_SERVICE_PREFIX or "cofinet").
    #[arg(long, global = true)]
    prefix: Option<String>,
    /// Seconds to wait for an answer.
    #[arg(long, global = true, default_value_t = 60.0)]
    timeout: f64,
    /// Do not start a service when none is running.
    #[arg(long, global = true)]
    no_spawn: bool,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Registers SRC onto TGT (ply, pcd, KITTI bin, npy) and prints the transform (tgt = T * src).
    Register(RegisterArgs),
    /// Odometry: tracks each scan of a sequence against a local map (scan-to-map ICP, as KISS-ICP) in
    /// this process, in natural file order (000009 before 000010); a scan the tracker loses is registered
    /// onto the previous one by the service from no prior, and tracking restarts there. Keyframes every
    /// few metres; earlier keyframes near one are registered onto it by the service, and the confident
    /// answers are loop edges of the pose graph (--g2o). OUT.steps.csv says how each scan got its pose.
    ///
    /// Example: cofinet-client odometry sequences/00/velodyne --out poses.txt --g2o graph.g2o
    Odometry(OdometryArgs),
    /// Registers every pair of a pair set, several in flight, and writes the 3DMatch est.log (the
    /// benchmark tools' input) and OUT.jsonl (one JSON result a pair, with RRE / RTE where the set has
    /// ground truth).
    ///
    /// PAIRS: a folder with pairs.json (name, src, tgt, T_src_to_tgt), a 3DMatch scene folder with gt.log
    /// and cloud_bin_<i>.ply, or a text file with `SRC TGT` a line.
    Batch(BatchArgs),
    /// Prints the service's status (exit 0 when it is ready).
    Status(StatusArgs),
}

/// The options of `register`.
#[derive(Debug, clap::Args)]
struct RegisterArgs {
    /// Source cloud.
    #[arg(required_unless_present = "demo")]
    src: Option<PathBuf>,
    /// Target cloud.
    #[arg(required_unless_present = "demo")]
    tgt: Option<PathBuf>,
    /// Register a synthetic scene pair instead and print the error against its ground truth.
    #[arg(long, conflicts_with_all = ["src", "tgt"])]
    demo: bool,
    /// Seed of the demo pair.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
    /// Preset (default: the service's).
    #[arg(long, value_parser = choice(Preset::ALL, Preset::name))]
    preset: Option<Preset>,
    /// Input voxel size in metres.
    #[arg(long)]
    voxel: Option<f32>,
    /// Learned correspondences sampled for the estimator.
    #[arg(long)]
    samples: Option<u32>,
    /// Which correspondences feed the pose estimator: learned (the network's), geometric (FPFH) or both,
    /// whose poses compete on overlap (default: the service's preset; the shipped one uses both).
    #[arg(long, value_parser = choice(MatchSource::ALL, MatchSource::name))]
    matches: Option<MatchSource>,
    /// The pose estimator: ransac, or clique (cliques of the pairwise-consistency graph), at the preset's
    /// inlier distance (default: the preset's; the shipped one uses cliques).
    #[arg(long, value_parser = choice(Estimator::ALL, Estimator::name))]
    estimator: Option<Estimator>,
    /// Refine the estimated pose by point-to-plane ICP (the shipped weights' preset does by default; the
    /// reference presets do not).
    #[arg(long, conflicts_with = "no_icp")]
    icp: bool,
    /// Return the estimated pose unrefined (the paper's protocol). The confidence rule still checks the
    /// pose's overlap with the target.
    #[arg(long)]
    no_icp: bool,
    /// Refuse clouds with NaN or infinite points instead of dropping those points (the default drops
    /// them and reports how many, as for organised depth-camera clouds).
    #[arg(long)]
    keep_invalid: bool,
    /// An initial estimate of the transform (e.g. a motion prediction): 16 numbers (a 4x4 matrix,
    /// row-major) or 12 (its first three rows, as a KITTI pose line), comma- or space-separated, or the
    /// path of a text file holding them. The service refines it by ICP beside the estimated poses and
    /// returns whichever overlaps more; the output says which.
    #[arg(long, value_name = "T|FILE")]
    init: Option<String>,
    /// Write the aligned pair as one binary PLY, coloured as in --png: the source moved by the transform
    /// in orange, the target in blue (MeshLab, CloudCompare and Open3D show the colours).
    #[arg(long, value_name = "OUT.ply")]
    save_aligned: Option<PathBuf>,
    /// Draw the aligned pair as a PNG: views from above, the front and the side, source and target in
    /// two colours.
    #[arg(long, value_name = "OUT.png")]
    png: Option<PathBuf>,
    /// Write the correspondences as CSV (src,tgt,confidence).
    #[arg(long, value_name = "OUT")]
    correspondences: Option<PathBuf>,
}

/// The options of `odometry`.
#[derive(Debug, clap::Args)]
struct OdometryArgs {
    /// A folder of scans (ply, pcd, KITTI bin, npy) or a text file listing one scan path a line.
    input: PathBuf,
    /// Pose file to write.
    #[arg(long, value_name = "POSES.txt")]
    out: PathBuf,
    /// Pose format.
    #[arg(long, value_enum, default_value = "kitti")]
    format: crate::odometry::PoseFormat,
    /// True poses (KITTI format, one line per scan): print ATE and RPE.
    #[arg(long, value_name = "POSES_GT.txt")]
    gt: Option<PathBuf>,
    /// Also write the pose graph as g2o (VERTEX_SE3:QUAT a scan, EDGE_SE3:QUAT an odometry step or a
    /// loop closure, with its information matrix): g2o, gtsam's readG2o and Ceres load it.
    #[arg(long, value_name = "GRAPH.g2o")]
    g2o: Option<PathBuf>,
    /// The sensor's range in metres: farther points are dropped, and the tracker's voxel is a hundredth
    /// of it (default: the first scan's farthest point, at most 100).
    #[arg(long, value_name = "METRES")]
    max_range: Option<f32>,
    /// A keyframe every this many metres travelled (default: 10 tracker voxels, 10 m for a 100 m
    /// sensor).
    #[arg(long, value_name = "METRES")]
    keyframe_spacing: Option<f64>,
    /// Register keyframes within this distance of a new keyframe onto it, as loop closures (default: two
    /// keyframe spacings).
    #[arg(long, value_name = "METRES")]
    loop_radius: Option<f64>,
    /// ... and at least this many scans before it.
    #[arg(long, default_value_t = 100, value_name = "SCANS")]
    loop_min_gap: usize,
    /// Register every scan onto the previous one by the service instead of tracking: for sensors whose
    /// scans track poorly point to point, such as a depth camera's narrow view of walls and floor.
    #[arg(long)]
    register_every_scan: bool,
    /// Scan times, seconds, one a line (KITTI's times.txt): a step after a gap of more than half a second
    /// is registered by the service rather than tracked on the motion model.
    #[arg(long, value_name = "TIMES.txt")]
    times: Option<PathBuf>,
    /// Preset of the full registrations (default: the service's).
    #[arg(long, value_parser = choice(Preset::ALL, Preset::name))]
    preset: Option<Preset>,
    /// Input voxel size of the full registrations, in metres.
    #[arg(long)]
    voxel: Option<f32>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// The options of `batch`.
#[derive(Debug, clap::Args)]
struct BatchArgs {
    /// The pair set.
    pairs: PathBuf,
    /// est.log to write.
    #[arg(long, value_name = "EST.log")]
    out: PathBuf,
    /// Requests in flight at once.
    #[arg(long, default_value_t = 2)]
    in_flight: usize,
    /// Preset (default: the service's).
    #[arg(long, value_parser = choice(Preset::ALL, Preset::name))]
    preset: Option<Preset>,
    /// Only every N-th pair, from the K-th (K/N, e.g. 2/8): one of N machines' part of a large set; the
    /// parts' est.log records together cover every pair once.
    #[arg(long, value_name = "K/N")]
    shard: Option<crate::batch::Shard>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// The options of `status`.
#[derive(Debug, clap::Args)]
struct StatusArgs {
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// A failure at the CLI's edge, with context.
#[derive(Debug)]
struct Failure(String);

impl<E: std::fmt::Display> From<(&str, E)> for Failure {
    fn from((context, e): (&str, E)) -> Self {
        Self(format!("{context}: {e}"))
    }
}

/// Parses the arguments and runs the command; the exit code says how it ended.
pub fn main() -> ExitCode {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Fatal);
    let args = Args::parse();
    match run(&args) {
        Ok(code) => code,
        Err(Failure(m)) => {
            eprintln!("cofinet-client: error: {m}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &Args) -> Result<ExitCode, Failure> {
    let options = ClientOptions {
        prefix: args.prefix.clone(),
        timeout: Duration::try_from_secs_f64(args.timeout).map_err(|e| Failure::from(("--timeout", e)))?,
        ..ClientOptions::default()
    };
    let ctx = Context { options, no_spawn: args.no_spawn };
    match &args.command {
        Cmd::Status(a) => a.run(&ctx),
        Cmd::Batch(a) => a.run(&ctx),
        Cmd::Odometry(a) => a.run(&ctx),
        Cmd::Register(a) => a.run(&ctx),
    }
}

/// What every subcommand gets: the client's options and whether it may start a service.
struct Context {
    options: ClientOptions,
    no_spawn: bool,
}

impl StatusArgs {
    fn run(&self, ctx: &Context) -> Result<ExitCode, Failure> {
        let Self { json } = self;
        let options = &ctx.options;
        // A probe: no register slot, so it answers however many producers are connected.
        let mut client = Client::probe(options.clone()).map_err(|e| Failure::from(("connecting", e)))?;
        let s = client.status().map_err(|e| Failure::from(("status", e)))?;
        if *json {
            println!("{}", status_json(&s, client.names().register.as_str()));
        } else {
            print_status(&s, &client.names().register);
        }
        Ok(if s.ready { ExitCode::SUCCESS } else { ExitCode::from(3) })
    }
}

impl BatchArgs {
    fn run(&self, ctx: &Context) -> Result<ExitCode, Failure> {
        let Self { pairs, out, in_flight, preset, shard, json, quiet } = self;
        let options = &ctx.options;
        let opts = RegisterOptions { preset: *preset, ..RegisterOptions::default() };
        let (mut set, fragments) = crate::batch::read_pairs(pairs).map_err(Failure)?;
        if let Some(shard) = shard {
            set = set.into_iter().enumerate().filter(|(i, _)| shard.takes(*i)).map(|(_, p)| p).collect();
        }
        let (_, spawned) = connect_or_spawn(options, ctx.no_spawn)?;
        let bar = progress(set.len(), *quiet);
        let jobs: Vec<crate::pool::Job> = set.iter().map(|p| p.job.clone()).collect();
        let start = std::time::Instant::now();
        let done = crate::pool::register_all(&jobs, options, &opts, *in_flight, |d| {
            bar.set_message(set[d.job].name.clone());
            bar.inc(1);
        })
        .map_err(Failure)?;
        bar.finish_and_clear();
        let wall_s = start.elapsed().as_secs_f64();
        let mut log = Vec::new();
        let mut lines = Vec::new();
        let (mut confident, mut failed, mut right, mut with_gt) = (0, 0, 0, 0);
        for (pair, d) in set.iter().zip(&done) {
            let mut line = json!({ "name": pair.name, "src": pair.job.src.display().to_string(), "tgt": pair.job.tgt.display().to_string(), "latency_ms": d.latency_ms });
            match &d.result {
                Ok(r) => {
                    let t = crate::pool::rigid_transform(r);
                    log.push(cofinet_io::GtLogEntry {
                        first: pair.ids[0],
                        second: pair.ids[1],
                        n_fragments: fragments,
                        transform: t.to_homogeneous(),
                    });
                    confident += usize::from(r.confident);
                    line["result"] = registration_json(r);
                    if let Some(gt) = &pair.gt {
                        let (rre, rte) = (cofinet_geometry::eval::rre_deg(&t, gt), cofinet_geometry::eval::rte(&t, gt));
                        with_gt += 1;
                        right += usize::from(rre < 15.0 && rte < 0.3);
                        line["rre_deg"] = json!(rre);
                        line["rte_m"] = json!(rte);
                    }
                }
                Err(e) => {
                    failed += 1;
                    line["error"] = json!(e);
                }
            }
            lines.push(line.to_string());
        }
        cofinet_io::write_gt_log(out, &log).map_err(|e| Failure::from(("writing the est.log", e)))?;
        let jsonl = out.with_extension("jsonl");
        std::fs::write(&jsonl, lines.join("\n") + "\n")
            .map_err(|e| Failure(format!("writing {}: {e}", jsonl.display())))?;
        let (p50, p99) = crate::pool::p50_p99(&done);
        let summary = json!({
            "pairs": set.len(), "answered": set.len() - failed, "confident": confident, "failed": failed,
            "with_ground_truth": with_gt, "within_15deg_30cm": right,
            "latency_ms": { "p50": p50, "p99": p99 }, "wall_s": wall_s,
            "est_log": out.display().to_string(), "jsonl": jsonl.display().to_string(), "service_spawned": spawned,
        });
        if *json {
            println!("{summary:#}");
        } else {
            println!(
                "{} pairs in {wall_s:.1} s: {} answered, {confident} confident, {failed} failed",
                set.len(),
                set.len() - failed
            );
            if with_gt > 0 {
                println!("against the ground truth: {right} of {with_gt} within 15 deg and 30 cm");
            }
            println!("latency per pair: p50 {p50:.0} ms, p99 {p99:.0} ms");
            println!("est.log: {}  results: {}", out.display(), jsonl.display());
        }
        Ok(ExitCode::SUCCESS)
    }
}

impl OdometryArgs {
    fn run(&self, ctx: &Context) -> Result<ExitCode, Failure> {
        use crate::odometry::Action;
        let scans = crate::odometry::list_scans(&self.input).map_err(Failure)?;
        let settings = self.settings(scans.len())?;
        let gt = self
            .gt
            .as_ref()
            .map(|p| cofinet_io::read_kitti_poses(p).map_err(|e| Failure::from(("reading the true poses", e))))
            .transpose()?
            .map(|poses| crate::odometry::rigid_poses(&poses));
        // Full registrations need the service: started now, so that the first lost scan does not wait.
        let (_, spawned) = connect_or_spawn(&ctx.options, ctx.no_spawn)?;
        let bar = progress(scans.len(), self.quiet);
        let mut lost = 0;
        let run = crate::odometry::run(&scans, &ctx.options, &settings, |r| {
            lost += usize::from(matches!(r.action, Action::Registered | Action::Predicted));
            bar.set_message(format!("{lost} re-registered"));
            bar.inc(1);
        })
        .map_err(Failure)?;
        bar.finish_and_clear();
        let csv = run.write(&self.out, self.format).map_err(Failure)?;
        if let Some(g) = &self.g2o {
            run.write_g2o(g).map_err(|e| Failure(format!("writing {}: {e}", g.display())))?;
        }
        let errors = gt.map(|g| run.errors(&g)).transpose().map_err(Failure)?;
        if self.json {
            println!("{:#}", self.summary_json(&run, &csv, errors.as_ref(), spawned));
        } else {
            self.print_summary(&run, &csv, errors.as_ref());
        }
        Ok(ExitCode::SUCCESS)
    }

    /// The run's settings from the flags (the times file read against the scan count).
    fn settings(&self, scans: usize) -> Result<crate::odometry::OdometrySettings, Failure> {
        let times = self.times.as_ref().map(|t| crate::odometry::read_times(t, scans)).transpose().map_err(Failure)?;
        Ok(crate::odometry::OdometrySettings {
            max_range: self.max_range,
            keyframe_spacing: self.keyframe_spacing,
            loop_radius: self.loop_radius,
            loop_min_gap: self.loop_min_gap,
            register: RegisterOptions { preset: self.preset, voxel_size: self.voxel, ..RegisterOptions::default() },
            register_every_scan: self.register_every_scan,
            times,
        })
    }

    fn summary_json(
        &self,
        run: &crate::odometry::Odometry,
        csv: &Path,
        errors: Option<&(f64, cofinet_geometry::eval::trajectory::RelativeError)>,
        spawned: bool,
    ) -> Value {
        use crate::odometry::Action;
        let [read, voxelise, predict, icp, map] = run.stage_medians_us();
        let mut v = json!({
            "scans": run.scans.len(),
            "tracked": run.count(Action::Tracked), "registered": run.count(Action::Registered),
            "predicted": run.count(Action::Predicted),
            "keyframes": run.keyframes.len(), "loop_candidates": run.loop_candidates, "loop_edges": run.loops.len(),
            "wall_s": run.wall_s, "scans_per_s": run.scans_per_s(),
            "stage_median_us": { "read": read, "voxelise": voxelise, "predict": predict, "icp": icp, "map": map },
            "tracker": { "max_range_m": run.tracker.max_range, "voxel_m": run.tracker.voxel },
            "poses": self.out.display().to_string(), "steps_csv": csv.display().to_string(),
            "g2o": self.g2o.as_ref().map(|g| g.display().to_string()),
            "service_spawned": spawned,
        });
        if let Some((ate, rpe)) = errors {
            v["ate_m"] = json!(ate);
            v["rpe"] =
                json!({ "translation_rmse_m": rpe.translation_rmse_m, "rotation_mean_deg": rpe.rotation_mean_deg });
        }
        v
    }

    fn print_summary(
        &self,
        run: &crate::odometry::Odometry,
        csv: &Path,
        errors: Option<&(f64, cofinet_geometry::eval::trajectory::RelativeError)>,
    ) {
        use crate::odometry::Action;
        let (tracked, registered) = (run.count(Action::Tracked), run.count(Action::Registered));
        println!(
            "{} scans in {:.2} s ({:.1} scans/s): {tracked} tracked, {registered} re-registered by the service, {} kept the prediction",
            run.scans.len(),
            run.wall_s,
            run.scans_per_s(),
            run.count(Action::Predicted)
        );
        let ms = run.stage_medians_us().map(|us| us as f64 / 1e3);
        println!(
            "median per scan: read {:.1} ms, voxelise {:.1} ms, predict {:.3} ms, ICP {:.1} ms, map {:.1} ms (voxel {:.2} m)",
            ms[0], ms[1], ms[2], ms[3], ms[4], run.tracker.voxel
        );
        let (keyframes, loops) = (run.keyframes.len(), run.loops.len());
        println!("{keyframes} keyframes, {} loop candidates registered, {loops} loop edges", run.loop_candidates);
        if let Some((ate, rpe)) = errors {
            let (ate_mm, rpe_mm) = (ate * 1e3, rpe.translation_rmse_m * 1e3);
            println!("ATE {ate_mm:.1} mm; RPE per step {rpe_mm:.1} mm, {:.3} deg", rpe.rotation_mean_deg);
        }
        println!("poses: {}  steps: {}", self.out.display(), csv.display());
        if let Some(g) = &self.g2o {
            println!("pose graph: {}", g.display());
        }
    }
}

impl RegisterArgs {
    fn run(&self, ctx: &Context) -> Result<ExitCode, Failure> {
        let Self {
            src,
            tgt,
            demo,
            seed,
            json,
            preset,
            voxel,
            samples,
            matches,
            estimator,
            icp,
            no_icp,
            keep_invalid,
            init,
            save_aligned,
            png,
            correspondences,
        } = self;
        let options = &ctx.options;
        let opts = RegisterOptions {
            preset: *preset,
            voxel_size: *voxel,
            samples: *samples,
            matches: *matches,
            estimator: *estimator,
            icp: if *no_icp {
                Some(false)
            } else if *icp {
                Some(true)
            } else {
                None
            },
            return_correspondences: correspondences.is_some(),
            drop_invalid: !*keep_invalid,
            deadline: None,
            guess: init.as_deref().map(parse_transform).transpose()?,
        };
        let (src_pts, tgt_pts, gt) = if *demo {
            let pair = cofinet_geometry::synth::make_pair(*seed, &cofinet_geometry::synth::PairSettings::default())
                .map_err(|e| Failure::from(("making the demo pair", e)))?;
            eprintln!(
                "demo pair (seed {seed}): {} src / {} tgt points, overlap {:.0} %",
                pair.src.len(),
                pair.tgt.len(),
                pair.overlap * 100.0
            );
            (pair.src, pair.tgt, Some(pair.gt))
        } else {
            let read = |p: &Option<PathBuf>| -> Result<Vec<[f32; 3]>, Failure> {
                let p = p.as_deref().ok_or_else(|| Failure("SRC and TGT are required".into()))?;
                cofinet_io::read_points(p).map_err(|e| Failure(format!("reading {}: {e}", p.display())))
            };
            (read(src)?, read(tgt)?, None)
        };
        let (mut client, spawned) = connect_or_spawn(options, ctx.no_spawn)?;
        let r = client.register(&src_pts, &tgt_pts, &opts).map_err(|e| Failure::from(("registering", e)))?;
        let status = client.status().ok();
        if let Some(out) = save_aligned {
            crate::picture::write_aligned_ply(out, &r.apply(&src_pts), &tgt_pts)
                .map_err(|e| Failure(format!("writing {}: {e}", out.display())))?;
        }
        if let Some(out) = correspondences {
            write_correspondences(out, &r)?;
        }
        if let Some(out) = png {
            crate::picture::render_alignment(out, &r.apply(&src_pts), &tgt_pts).map_err(Failure)?;
        }
        let errors = gt.map(|gt| {
            let est = crate::pool::rigid_transform(&r);
            (cofinet_geometry::eval::rre_deg(&est, &gt), cofinet_geometry::eval::rte(&est, &gt))
        });
        if *json {
            let mut v = registration_json(&r);
            v["service"] = json!({
                "name": client.names().register,
                "spawned": spawned,
                "engine": status.as_ref().map(|s| s.engine.clone()),
                "device": status.as_ref().map(|s| s.device.clone()),
                "weights": status.as_ref().map(|s| s.weights.clone()),
                "pid": status.as_ref().map(|s| s.pid),
            });
            if let Some((rre, rte)) = errors {
                v["demo"] = json!({ "seed": seed, "rre_deg": rre, "rte_m": rte });
            }
            println!("{v:#}");
        } else {
            print_registration(&r, status.as_ref());
            if let Some((rre, rte)) = errors {
                println!("error vs ground truth: RRE {rre:.3} deg, RTE {:.3} m", rte);
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// A progress bar over `n` registrations with their rate (hidden with --quiet).
fn progress(n: usize, quiet: bool) -> indicatif::ProgressBar {
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(n as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len}  {per_sec}  eta {eta}  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Connects; if no service runs and spawning is allowed, starts one and says so on stderr.
fn connect_or_spawn(options: &ClientOptions, no_spawn: bool) -> Result<(Client, bool), Failure> {
    match Client::connect(options.clone()) {
        Ok(c) => Ok((c, false)),
        Err(ClientError::NotRunning { service }) if !no_spawn => {
            let s = spawn_service(options, Duration::from_secs(30))
                .map_err(|e| Failure::from(("starting the service", e)))?;
            eprintln!(
                "cofinet-client: no service on {service}; started {} in the background (pid {}, exits after {AUTO_IDLE_TIMEOUT_S} s idle, log {})",
                s.program.display(),
                s.pid,
                s.log.display()
            );
            let c = Client::connect(options.clone()).map_err(|e| Failure::from(("connecting", e)))?;
            Ok((c, true))
        }
        Err(e @ ClientError::NotRunning { .. }) => {
            Err(Failure(format!("{e} (--no-spawn given; start one with `cofinet-service`)")))
        }
        Err(e) => Err(Failure::from(("connecting", e))),
    }
}

/// `--init`: 16 or 12 numbers (row-major), inline or in a file; checked to be rigid.
fn parse_transform(arg: &str) -> Result<[f64; 16], Failure> {
    let numbers = |text: &str| -> Option<Vec<f64>> {
        text.split(|c: char| c == ',' || c.is_whitespace()).filter(|s| !s.is_empty()).map(|s| s.parse().ok()).collect()
    };
    let values = match numbers(arg) {
        Some(v) => v,
        None => {
            let text = std::fs::read_to_string(arg).map_err(|e| Failure(format!("--init {arg}: {e}")))?;
            numbers(&text)
                .ok_or_else(|| Failure(format!("--init {arg}: the file holds something other than numbers")))?
        }
    };
    let mut t = cofinet_protocol::IDENTITY;
    match values.len() {
        16 | 12 => t[..values.len()].copy_from_slice(&values),
        n => return Err(Failure(format!("--init takes 16 numbers (4x4) or 12 (3x4, row-major), got {n}"))),
    }
    cofinet_protocol::check_rigid(&t).map_err(|e| Failure(format!("--init is not a rigid transform: {e}")))
}

fn registration_json(r: &Registration) -> Value {
    let mut timings: serde_json::Map<String, Value> =
        r.timings.named().map(|(n, v)| (n.to_owned(), json!(v))).collect();
    timings.insert("queue".into(), json!(r.queue_us));
    timings.insert("service".into(), json!(r.service_us));
    json!({
        "transform": r.transform,
        "inliers": r.inliers,
        "overlap": r.overlap,
        "inlier_rmse": r.inlier_rmse,
        "confidence": r.confidence,
        "confident": r.confident,
        "late": r.late,
        "geometric_agrees": r.geometric_agrees,
        "doubt": r.doubt,
        "information": r.information,
        "dropped": { "src": r.dropped[0], "tgt": r.dropped[1] },
        "pose_source": r.pose_source.map(PoseSource::name),
        "clique": r.clique,
        "correspondences": r.correspondences.len(),
        "timings_us": timings,
    })
}

fn print_registration(r: &Registration, status: Option<&ServiceStatus>) {
    println!("transform (tgt = T * src):");
    for row in &r.transform {
        println!("  {:>12.6} {:>12.6} {:>12.6} {:>12.6}", row[0], row[1], row[2], row[3]);
    }
    println!(
        "inliers {}  overlap {:.3}  inlier RMSE {:.4} m  confidence {:.3}{}",
        r.inliers,
        r.overlap,
        r.inlier_rmse,
        r.confidence,
        if r.confident { "" } else { "  (NOT confident: treat as failed)" }
    );
    if let Some(d) = &r.doubt {
        println!("{d}");
    }
    match r.pose_source {
        Some(PoseSource::Guess) => {
            println!("pose from the initial guess refined by ICP (it overlapped more than the estimated poses)")
        }
        Some(p) if r.clique > 0 => {
            println!("pose from {} correspondences, a consistency clique of {}", p.name(), r.clique)
        }
        Some(p) => println!("pose from {} correspondences", p.name()),
        None => {}
    }
    if r.dropped != [0, 0] {
        println!("dropped {} src / {} tgt points with a non-finite coordinate", r.dropped[0], r.dropped[1]);
    }
    println!("engine total {:.1} ms, service {:.1} ms", r.timings.total as f64 / 1e3, r.service_us as f64 / 1e3);
    if let Some(s) = status {
        println!("engine {} on {} ({})", s.engine, s.device, s.weights);
    }
}

fn status_json(s: &ServiceStatus, service: &str) -> Value {
    let lat: serde_json::Map<String, Value> =
        s.latencies_us.iter().map(|(n, p50, p99)| ((*n).to_owned(), json!({ "p50": p50, "p99": p99 }))).collect();
    json!({
        "service": service, "ready": s.ready, "pid": s.pid, "uptime_s": s.uptime.as_secs_f64(),
        "engine": s.engine, "device": s.device, "weights": s.weights,
        "requests_ok": s.requests_ok, "requests_failed": s.requests_failed, "requests_busy": s.requests_busy,
        "queue_depth": s.queue_depth, "queue_capacity": s.queue_capacity, "max_points": s.max_points,
        "latency_us": lat,
    })
}

fn print_status(s: &ServiceStatus, service: &str) {
    println!(
        "{service}: {} (pid {}, up {:.0} s)",
        if s.ready { "ready" } else { "not ready" },
        s.pid,
        s.uptime.as_secs_f64()
    );
    println!("engine {} on {} ({})", s.engine, s.device, s.weights);
    println!(
        "requests ok {}  failed {} (busy {})  queue {}/{}  max points {}",
        s.requests_ok, s.requests_failed, s.requests_busy, s.queue_depth, s.queue_capacity, s.max_points
    );
    for (name, p50, p99) in &s.latencies_us {
        println!("  {name:<11} p50 {:>10} us  p99 {:>10} us", p50, p99);
    }
}

fn write_correspondences(path: &Path, r: &Registration) -> Result<(), Failure> {
    let mut text = String::from("src,tgt,confidence\n");
    for c in &r.correspondences {
        text.push_str(&format!("{},{},{}\n", c.src, c.tgt, c.confidence));
    }
    std::fs::write(path, text).map_err(|e| Failure(format!("writing {}: {e}", path.display())))
}
