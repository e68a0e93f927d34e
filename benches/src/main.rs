//! `cofinet-bench`: timings of the core stages and of the network (on the CPU or the GPU), next to the
//! reference's figures, and the latency harness of the service (transport, e2e, stages).

mod child;
mod core;
use cofinet_benches::data;
mod e2e;
mod error;
mod fleet;
mod latency;
mod network;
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
    #[arg(long, global = true, default_value = "cpu")]
    device: String,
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
    /// (internal) The service's server loop, for transport/e2e/stages.
    #[command(hide = true)]
    Serve {
        #[arg(long, default_value = "echo")]
        engine: String,
        #[arg(long, default_value_t = 16)]
        queue_depth: usize,
        #[arg(long, default_value_t = 600)]
        idle_timeout: u64,
        #[arg(long, default_value = "cpu")]
        device: String,
    },
    /// (internal) The Unix-socket echo server of `transport`.
    #[command(hide = true)]
    UdsEcho {
        #[arg(long)]
        socket: PathBuf,
    },
    /// (internal) One producer process of `e2e`.
    #[command(hide = true)]
    Producer(producer::ProducerArgs),
}

fn main() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let cli = Cli::parse();
    // The network and the service run with the allocator policy the daemon uses.
    cofinet_model::host::memory::retain_freed_memory();
    let reps = if cli.quick { 3 } else { 7 };
    let device = cli.device.to_ascii_lowercase();
    let mut save_as: Option<String> = None;
    let (name, result): (&str, Result<report::Report, BenchError>) = match cli.command {
        Command::Core => ("core", core::run(reps).map_err(BenchError::Data)),
        Command::Network { reference, python } => {
            let peer =
                reference.as_deref().map(|dir| reference::ReferencePeer::new(dir, python.as_deref())).transpose();
            ("network", peer.and_then(|peer| network::run(reps.min(3), &device, peer.as_ref())))
        }
        // With the Python client the rounds differ (five paths): its results sit beside the four-path ones.
        Command::Transport { python: Some(python) } => ("transport-python", transport::run(cli.quick, Some(&python))),
        Command::Transport { python: None } => ("transport", transport::run(cli.quick, None)),
        Command::E2e { rate, producers, requests } => {
            ("e2e", e2e::run(cli.quick, &e2e::E2ePlan { producers, requests, rate }, &device))
        }
        Command::Peers { pairs_dir, python, name } => {
            save_as = name.map(|n| format!("peers-{n}"));
            ("peers", peers::run(&pairs_dir, python, !cli.quick))
        }
        Command::Stages { requests } => {
            ("stages", stages::run(requests.unwrap_or(if cli.quick { 3 } else { 10 }), &device))
        }
        Command::Serve { engine, queue_depth, idle_timeout, device } => {
            return exit(serve::run(&engine, queue_depth, idle_timeout, &device));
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

/// Exit status of an internal subcommand.
fn exit(result: Result<(), BenchError>) {
    if let Err(e) = result {
        eprintln!("cofinet-bench: {e}");
        std::process::exit(1);
    }
}
