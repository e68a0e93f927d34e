//! `cofinet-bench`: timings of the core stages and of the network (on the CPU or the GPU), next to the
//! reference's figures, and the latency harness of the service (transport, e2e, stages).

mod benchmark;
mod child;
mod core;
use cofinet_benches::data;
mod e2e;
mod error;
mod fleet;
mod latency;
mod network;
mod odometry;
mod peer_process;
mod peers;
mod plot;
mod producer;
mod python;
mod reference;
mod report;
mod serve;
mod stages;
mod table;
mod transport;
mod uds;
mod wire;

use clap::{Parser, Subcommand};
use cofinet_ipc_client::{MatchSource, Preset};
use cofinet_network::backend::DeviceChoice;
use error::BenchError;
use std::path::PathBuf;

/// Benchmarks for cofinet-rs. Every subcommand prints a table, or one JSON document with --json, and
/// writes both to benches/results/<subcommand>.{json,md}.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print one JSON document on stdout instead of the table.
    #[arg(long, global = true)]
    json: bool,
    /// Fewer repetitions (finishes in well under a minute).
    #[arg(long, global = true)]
    quick: bool,
    /// Device of the network (network, e2e, stages): cpu, gpu (any wgpu adapter) or auto. Results other than
    /// the CPU's are written as <subcommand>-<device>.{json,md}, next to the CPU's.
    #[arg(long, global = true, default_value = "cpu", value_parser = device_choice())]
    device: DeviceChoice,
}

#[derive(Subcommand)]
enum Command {
    /// Voxel grid, pyramid and RANSAC on the parity pair (synthetic pair when ../shared is absent).
    Core,
    /// Per-stage times of one CoFiNet forward on the parity pair on --device, and peak memory; with
    /// --reference, the authors' code on the same pair in the same run, alternating with ours.
    Network {
        /// A checkout of the authors' repository (haoyu94/Coarse-to-fine-correspondences) with its C++
        /// extensions built, outside this project: see ../shared/tools/reference_timing.py.
        #[arg(long, value_name = "DIR")]
        reference: Option<PathBuf>,
        /// The Python that runs it (torch on the CPU; default python3).
        #[arg(long, value_name = "PYTHON", requires = "reference")]
        python: Option<PathBuf>,
    },
    /// Echo-engine round trips, 1 KB to 2.4 MB: iceoryx2 service against a Unix socket, same framing.
    Transport {
        /// A Python with the package of python/ installed (`pip install ./python`): its client joins the
        /// rounds as one more path, beside the Rust client, on the same service.
        #[arg(long, value_name = "PYTHON")]
        python: Option<PathBuf>,
    },
    /// The model service under 1, 2, 4, 8 producer processes (closed loop), then an open loop.
    E2e {
        /// Open-loop rate, requests per second over all 8 producers (default: half the saturation throughput, the best closed-loop one); 0 skips the open loop.
        #[arg(long)]
        rate: Option<f64>,
        /// Producer counts of the closed loop, comma-separated (a short run on a slow device: --producers 1).
        #[arg(long, value_delimiter = ',', default_values_t = e2e::PRODUCERS)]
        producers: Vec<usize>,
        /// Requests per producer of each closed loop (default 10; --quick: 2, and 3 for one producer).
        #[arg(long)]
        requests: Option<usize>,
    },
    /// Per-stage medians of real requests from the response timings, and the transport on top.
    Stages {
        /// Requests after the warm-up (default 3 with --quick, else 10).
        #[arg(long)]
        requests: Option<usize>,
    },
    /// Every pair of PAIRS_DIR (a pairs.json folder, e.g. ../shared/data) through the service, KISS-Matcher
    /// and Open3D's FPFH + RANSAC (100,000 iterations at 0.999, and 4,000,000 at 0.9999 unless --quick),
    /// side by side: registration recall, confidence, RRE, RTE, compute and wall seconds per pair; then the
    /// service's ablation (RANSAC and cliques on learned, geometric and both correspondences).
    Peers {
        /// Folder with pairs.json (name, src, tgt, T_src_to_tgt, kind).
        pairs_dir: PathBuf,
        /// A Python with open3d and kiss-matcher (default: $COFINET_OPEN3D_PYTHON, else a virtual environment
        /// under ~/.cache/cofinet/peers-venv, created with pip when missing).
        #[arg(long)]
        python: Option<PathBuf>,
        /// Save as results/peers-NAME.* (e.g. for another pair set) instead of results/peers.*.
        #[arg(long)]
        name: Option<String>,
    },
    /// The 3DMatch / 3DLoMatch benchmark of DIR (`fragments/<scene>/cloud_bin_N.ply`, `3DMatch/<scene>/` and
    /// `3DLoMatch/<scene>/` with gt.log and gt.info; e.g. ../shared/data/3dmatch-dev) through the service:
    /// every pair registered, two in flight, resumable (pairs already in --out are skipped), est.log written
    /// per scene, and scored by the benchmark's rule beside any other est.log.
    ///
    /// Example: cofinet-bench benchmark ../shared/data/3dmatch-dev --compare authors=cofinet_official_est.log
    Benchmark {
        /// The benchmark's folder.
        dir: PathBuf,
        /// Score this est.log beside ours (repeatable): a file name found in each scene's gt.log folder, or
        /// a results folder of this bench (another run's --out).
        #[arg(long, value_name = "NAME=FILE", value_parser = benchmark::parse_compare)]
        compare: Vec<(String, PathBuf)>,
        /// Only the scenes whose name contains this (e.g. hotel3).
        #[arg(long, value_name = "TEXT")]
        scenes: Option<String>,
        /// Results folder (default ~/.cache/cofinet/benchmark/<preset or default>[-<matches>]).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Which correspondences feed the pose (default: the preset's).
        #[arg(long, value_parser = cofinet_ipc_client::choice::choice(MatchSource::ALL, MatchSource::name))]
        matches: Option<MatchSource>,
        /// The preset of the requests and of the weights (default: the service's).
        #[arg(long, value_parser = cofinet_ipc_client::choice::choice(Preset::ALL, Preset::name))]
        preset: Option<Preset>,
        /// Weights for the service the bench starts (a .safetensors of `cofinet-weights export`, or the authors'
        /// best_3dmatch.pth with --preset indoor_3dmatch); default: the embedded weights.
        #[arg(long, value_name = "FILE", conflicts_with = "service")]
        weights: Option<PathBuf>,
        /// Register through the running service of this prefix (e.g. a node's DaemonSet, "cofinet") instead
        /// of starting one.
        #[arg(long, value_name = "PREFIX")]
        service: Option<String>,
        /// Only every N-th pair from the K-th (K/N): one machine's part; join the parts with --merge.
        #[arg(long, value_name = "K/N", conflicts_with = "merge")]
        shard: Option<cofinet_ipc_client::batch::Shard>,
        /// Results folders of shards to join into --out and score as one run (registers nothing).
        #[arg(long, value_name = "DIR", num_args = 1..)]
        merge: Vec<PathBuf>,
        /// Choose a confidence rule on the answers of these scenes (comma-separated parts of scene names,
        /// e.g. redkitchen,home_at) and score it beside the service's flag on every scene.
        #[arg(long, value_name = "SCENES", value_delimiter = ',')]
        calibrate: Vec<String>,
        /// The precision the rule chosen by --calibrate must reach on its scenes.
        #[arg(long, default_value_t = 0.99, requires = "calibrate")]
        precision: f64,
        /// Ask for no ICP refinement (the confidence flag then rests on the estimator's pose alone); results
        /// go to a folder of their own.
        #[arg(long)]
        no_icp: bool,
        /// No progress bar.
        #[arg(long)]
        no_progress: bool,
    },
    /// (internal) The service's server loop, for transport/e2e/stages.
    #[command(hide = true)]
    Serve {
        #[arg(long, default_value = "echo")]
        engine: String,
        #[arg(long, default_value_t = 16)]
        queue_depth: usize,
        #[arg(long, default_value_t = 600)]
        idle_timeout: u64,
        /// Weights of the model engine (default: the embedded ones; the device is the global --device).
        #[arg(long)]
        weights: Option<PathBuf>,
        /// The preset of those weights.
        #[arg(long, value_parser = cofinet_ipc_client::choice::choice(Preset::ALL, Preset::name))]
        preset: Option<Preset>,
    },
    /// (internal) The Unix-socket echo server of `transport`.
    #[command(hide = true)]
    UdsEcho {
        #[arg(long)]
        socket: PathBuf,
    },
    /// A scan sequence through the odometry front-end (tracking here, lost scans registered by a model
    /// service of this build) beside KISS-ICP on the same scans, alternating: scans a second, each stage's
    /// median, the trajectories' distance (and ATE / RPE with --gt).
    Odometry {
        /// A folder of scans or a list file, as `cofinet-client odometry` takes.
        input: PathBuf,
        /// True poses (KITTI lines, one a scan).
        #[arg(long, value_name = "POSES.txt")]
        gt: Option<PathBuf>,
        /// A Python with kiss-icp and open3d (default: $COFINET_KISS_ICP_PYTHON, else the virtual
        /// environment under ~/.cache/cofinet/peers-venv, where pip installs them when missing).
        #[arg(long)]
        python: Option<PathBuf>,
        /// Preset of the full registrations.
        #[arg(long, default_value = "outdoor_kitti", value_parser = cofinet_ipc_client::choice::choice(Preset::ALL, Preset::name))]
        preset: Preset,
    },
    /// (internal) One producer process of `e2e`.
    #[command(hide = true)]
    Producer(producer::ProducerArgs),
}

fn main() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let cli = Cli::parse();
    // The network and the service run with the allocator policy the daemon uses.
    cofinet_network::host::memory::retain_freed_memory();
    let reps = if cli.quick { 3 } else { 7 };
    let device = cli.device.name();
    let mut save_as: Option<String> = None;
    let (name, result): (&str, Result<report::Report, BenchError>) = match cli.command {
        Command::Core => ("core", core::run(reps).map_err(BenchError::Data)),
        Command::Network { reference, python } => {
            let peer =
                reference.as_deref().map(|dir| reference::ReferencePeer::new(dir, python.as_deref())).transpose();
            ("network", peer.and_then(|peer| network::run(reps.min(3), device, peer.as_ref())))
        }
        // With the Python client the rounds differ (five paths): its results sit beside the four-path ones.
        Command::Transport { python: Some(python) } => ("transport-python", transport::run(cli.quick, Some(&python))),
        Command::Transport { python: None } => ("transport", transport::run(cli.quick, None)),
        Command::E2e { rate, producers, requests } => {
            ("e2e", e2e::run(cli.quick, &e2e::E2ePlan { producers, requests, rate }, device))
        }
        Command::Odometry { input, gt, python, preset } => {
            let runs = if cli.quick { 1 } else { 3 };
            ("odometry", odometry::run(&odometry::OdometryBench { input, gt, python, runs, preset }))
        }
        Command::Peers { pairs_dir, python, name } => {
            save_as = name.map(|n| format!("peers-{n}"));
            ("peers", peers::run(&pairs_dir, python, !cli.quick))
        }
        Command::Stages { requests } => {
            ("stages", stages::run(requests.unwrap_or(if cli.quick { 3 } else { 10 }), device))
        }
        Command::Benchmark {
            dir,
            compare,
            scenes,
            out,
            matches,
            preset,
            weights,
            service,
            shard,
            merge,
            no_icp,
            calibrate,
            precision,
            no_progress,
        } => {
            let default = format!(
                "{}{}{}",
                preset.map_or("default", |p| p.name()),
                matches.map(|m| format!("-{}", m.name())).unwrap_or_default(),
                if no_icp { "-no-icp" } else { "" }
            );
            let out = out.unwrap_or_else(|| benchmark::default_out(&default));
            let plan = benchmark::Plan {
                dir,
                scenes,
                out,
                compare,
                shard,
                merge,
                matches,
                preset,
                icp: no_icp.then_some(false),
                calibrate: (!calibrate.is_empty()).then_some(benchmark::Calibration { scenes: calibrate, precision }),
                weights,
                service,
                quiet: no_progress,
            };
            ("benchmark", benchmark::check_dir(&plan.dir).and_then(|()| benchmark::run(&plan)))
        }
        Command::Serve { engine, queue_depth, idle_timeout, weights, preset } => {
            let device = device.to_string();
            let serve = serve::Serve { engine, queue_depth, idle_timeout_s: idle_timeout, device, weights, preset };
            return exit(serve::run(&serve));
        }
        Command::UdsEcho { socket } => return exit(uds::serve(&socket)),
        Command::Producer(args) => return exit(producer::run(&args)),
    };
    // Results of another device sit beside the CPU's instead of replacing them.
    let name = match name {
        _ if save_as.is_some() => save_as.unwrap_or_default(),
        "network" | "e2e" | "stages" if device != "cpu" => format!("{name}-{device}"),
        _ => name.to_string(),
    };
    match result {
        Ok(report) => {
            report.print(cli.json);
            match report.save(&name) {
                Ok(paths) => eprintln!(
                    "cofinet-bench: wrote {}",
                    paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
                ),
                Err(e) => eprintln!("cofinet-bench: cannot write benches/results/{name}.*: {e}"),
            }
        }
        Err(e) => {
            eprintln!("cofinet-bench: {e}");
            std::process::exit(1);
        }
    }
}

/// `--device`: its names in `--help`, the value typed.
fn device_choice() -> impl clap::builder::TypedValueParser<Value = DeviceChoice> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(["cpu", "gpu", "auto"]).try_map(|s| s.parse::<DeviceChoice>())
}

/// Exit status of an internal subcommand.
fn exit(result: Result<(), BenchError>) {
    if let Err(e) = result {
        eprintln!("cofinet-bench: {e}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    use clap::{CommandFactory, Parser};

    /// Every option of every subcommand (the internal ones too) parses into its typed field: each
    /// subcommand's options go on one command line, each with a value it accepts (its first possible value,
    /// else a sample for its value name), and an option that conflicts with another goes on a command line
    /// of its own. A field whose parser yields another type than the field's panics in `try_parse_from`.
    #[test]
    fn every_option_of_every_subcommand_parses_into_its_type() {
        let cli = Cli::command();
        let globals: Vec<Vec<String>> = cli
            .get_arguments()
            .filter(|a| a.get_long().is_some_and(|l| l != "help" && l != "version"))
            .map(args_for)
            .collect();
        for sub in cli.get_subcommands() {
            let positionals: Vec<String> = sub.get_arguments().filter(|a| a.is_positional()).map(value_for).collect();
            let options: Vec<Vec<String>> = sub
                .get_arguments()
                .filter(|a| !a.is_positional() && a.get_long().is_some_and(|l| l != "help"))
                .map(args_for)
                .chain(globals.iter().cloned())
                .collect();
            let mut lines = vec![options];
            while let Some(mut line) = lines.pop() {
                let mut argv = vec!["cofinet-bench".to_string(), sub.get_name().to_string()];
                argv.extend(positionals.iter().cloned());
                argv.extend(line.iter().flatten().cloned());
                let parsed = std::panic::catch_unwind(|| Cli::try_parse_from(&argv).map(|_| ()));
                match parsed {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) if e.kind() == ErrorKind::ArgumentConflict && line.len() > 1 => {
                        // The option named first in the conflict moves to a command line of its own.
                        let Some(ContextValue::String(named)) = e.get(ContextKind::InvalidArg) else {
                            panic!("{argv:?}: {e}");
                        };
                        let flag = named.split_whitespace().next().unwrap_or_default().to_string();
                        let k = line.iter().position(|o| o[0] == flag).unwrap_or_else(|| panic!("{argv:?}: {e}"));
                        let alone = line.remove(k);
                        lines.push(line);
                        lines.push(vec![alone]);
                    }
                    Ok(Err(e)) => panic!("{argv:?} is refused: {e}"),
                    Err(_) => panic!("{argv:?} panics while parsing"),
                }
            }
        }
    }

    fn value_for(a: &clap::Arg) -> String {
        if let Some(v) = a.get_possible_values().first() {
            return v.get_name().to_string();
        }
        let name = a.get_value_names().and_then(|n| n.first()).map(|n| n.as_str().to_owned()).unwrap_or_default();
        match name.as_str() {
            "NAME=FILE" => "a=b".into(),
            "K/N" => "1/2".into(),
            _ => "1".into(),
        }
    }

    fn args_for(a: &clap::Arg) -> Vec<String> {
        let flag = format!("--{}", a.get_long().unwrap_or_default());
        match a.get_action().takes_values() {
            true => vec![flag, value_for(a)],
            false => vec![flag],
        }
    }
}
