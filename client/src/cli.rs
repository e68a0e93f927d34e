//! The `cofinet-client` command line (in the library so that test crates can build the same binary).

use crate::spawn::{AUTO_IDLE_TIMEOUT_S, spawn_service};
use crate::{Client, ClientError, ClientOptions, Preset, RegisterOptions, Registration, ServiceStatus};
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
    Register {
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
        /// Preset: indoor_3dmatch, outdoor_kitti (default: the service's).
        #[arg(long)]
        preset: Option<String>,
        /// Input voxel size in metres.
        #[arg(long)]
        voxel: Option<f32>,
        /// Correspondences sampled for RANSAC.
        #[arg(long)]
        samples: Option<u32>,
        /// Refine the RANSAC pose by point-to-plane ICP (the shipped weights' preset does by default; the
        /// reference presets do not).
        #[arg(long, conflicts_with = "no_icp")]
        icp: bool,
        /// Return the RANSAC pose unrefined (the paper's protocol).
        #[arg(long)]
        no_icp: bool,
        /// Refuse clouds with NaN or infinite points instead of dropping those points (the default drops
        /// them and reports how many, as for organised depth-camera clouds).
        #[arg(long)]
        keep_invalid: bool,
        /// An initial estimate of the transform (e.g. a motion prediction): 16 numbers (a 4x4 matrix,
        /// row-major) or 12 (its first three rows, as a KITTI pose line), comma- or space-separated, or the
        /// path of a text file holding them. The service refines it by ICP beside the learned matcher's pose
        /// and returns whichever overlaps more; the output says which.
        #[arg(long, value_name = "T|FILE")]
        init: Option<String>,
        /// Write the aligned source as binary PLY.
        #[arg(long, value_name = "OUT.ply")]
        save_aligned: Option<PathBuf>,
        /// Write the correspondences as CSV (src,tgt,confidence).
        #[arg(long, value_name = "OUT")]
        correspondences: Option<PathBuf>,
    },
    /// Prints the service's status (exit 0 when it is ready).
    Status {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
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
    match &args.command {
        Cmd::Status { json } => {
            let mut client = Client::connect(options).map_err(|e| Failure::from(("connecting", e)))?;
            let s = client.status().map_err(|e| Failure::from(("status", e)))?;
            if *json {
                println!("{}", status_json(&s, client.names().register.as_str()));
            } else {
                print_status(&s, &client.names().register);
            }
            Ok(if s.ready { ExitCode::SUCCESS } else { ExitCode::from(3) })
        }
        Cmd::Register {
            src,
            tgt,
            demo,
            seed,
            json,
            preset,
            voxel,
            samples,
            icp,
            no_icp,
            keep_invalid,
            init,
            save_aligned,
            correspondences,
        } => {
            let preset = match preset {
                None => Preset::Default,
                Some(p) => Preset::from_name(p).ok_or_else(|| Failure(format!("unknown preset {p:?}")))?,
            };
            let opts = RegisterOptions {
                preset,
                voxel_size: *voxel,
                samples: *samples,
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
                let pair = cofinet::synth::make_pair(*seed, &cofinet::synth::PairSettings::default())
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
                    cofinet::io::read_points(p).map_err(|e| Failure(format!("reading {}: {e}", p.display())))
                };
                (read(src)?, read(tgt)?, None)
            };
            let (mut client, spawned) = connect_or_spawn(&options, args.no_spawn)?;
            let r = client.register(&src_pts, &tgt_pts, &opts).map_err(|e| Failure::from(("registering", e)))?;
            let status = client.status().ok();
            if let Some(out) = save_aligned {
                cofinet::io::write_ply(out, &r.apply(&src_pts), cofinet::io::PlyFormat::BinaryLittleEndian)
                    .map_err(|e| Failure(format!("writing {}: {e}", out.display())))?;
            }
            if let Some(out) = correspondences {
                write_correspondences(out, &r)?;
            }
            let errors = gt.map(|gt| {
                let est = nalgebra::Matrix4::from_fn(|row, col| r.transform[row][col]);
                (cofinet::eval::rre_deg(&est, &gt), cofinet::eval::rte(&est, &gt))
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
        "fitness": r.fitness,
        "inlier_rmse": r.inlier_rmse,
        "confidence": r.confidence,
        "confident": r.confident,
        "doubt": r.doubt,
        "information": r.information,
        "dropped": { "src": r.dropped[0], "tgt": r.dropped[1] },
        "pose_source": if r.from_guess { "guess" } else { "matcher" },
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
        "inliers {}  fitness {:.3}  inlier RMSE {:.4} m  confidence {:.3}{}",
        r.inliers,
        r.fitness,
        r.inlier_rmse,
        r.confidence,
        if r.confident { "" } else { "  (NOT confident: treat as failed)" }
    );
    if let Some(d) = &r.doubt {
        println!("{d}");
    }
    if r.from_guess {
        println!("pose from the initial guess refined by ICP (it overlapped more than the matcher's pose)");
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
