//! The `cofinet-service` command line (in the library so that test crates can build the same binary).

use crate::{Config, ConfigError, engine, run};
use clap::Parser;
use cofinet_protocol::Preset;
use std::path::PathBuf;
use std::process::ExitCode;

/// Serves CoFiNet point-cloud registration over iceoryx2 shared memory.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// TOML configuration (see deploy/cofinet.toml); flags override it.
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Engine: echo, slow (tests), model (once built in).
    #[arg(long)]
    engine: Option<String>,
    /// Weights file of the model engine.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// The preset of the weights: indoor_3dmatch, outdoor_kitti or indoor_light (default: indoor_light
    /// for the embedded weights, indoor_3dmatch for a weights file).
    #[arg(long)]
    preset: Option<Preset>,
    /// Device of the model engine: auto (default: a hardware GPU when built with the gpu feature, else the
    /// CPU), cpu, or gpu (any wgpu adapter, software ones included; fails when there is none).
    #[arg(long)]
    device: Option<String>,
    /// Service name prefix (default: $COFINET_SERVICE_PREFIX or "cofinet").
    #[arg(long)]
    prefix: Option<String>,
    /// Most points per cloud.
    #[arg(long)]
    max_points: Option<u32>,
    /// Most connected clients.
    #[arg(long)]
    max_clients: Option<usize>,
    /// Most requests queued or running; more are answered Busy.
    #[arg(long)]
    queue_depth: Option<usize>,
    /// Exit after this many idle seconds (0: never).
    #[arg(long)]
    idle_timeout: Option<u64>,
    /// Delay of the slow engine, milliseconds.
    #[arg(long)]
    slow_ms: Option<u64>,
    /// Housekeeping interval (dead-peer cleanup, idle check), milliseconds.
    #[arg(long)]
    housekeeping_ms: Option<u64>,
    /// Seconds to finish in-flight requests after SIGINT/SIGTERM.
    #[arg(long)]
    drain_timeout: Option<u64>,
    /// Microseconds to keep polling after handling a request or result before sleeping (a request that
    /// follows within it skips a wake-up; costs at most that much CPU per event). 0: sleep at once.
    #[arg(long)]
    spin_us: Option<u64>,
    /// Validate the configuration, print it and exit.
    #[arg(long)]
    check: bool,
}

impl Args {
    fn config(&self) -> Result<Config, ConfigError> {
        let mut c = match &self.config {
            Some(p) => Config::from_file(p)?,
            None => Config::default(),
        };
        if let Some(v) = &self.engine {
            c.engine = v.clone();
        }
        if let Some(v) = &self.weights {
            c.weights = Some(v.clone());
        }
        if let Some(v) = self.preset {
            c.preset = Some(v);
        }
        if let Some(v) = &self.device {
            c.device = v.clone();
        }
        if let Some(v) = &self.prefix {
            c.service_prefix = Some(v.clone());
        }
        if let Some(v) = self.max_points {
            c.limits.max_points = v;
        }
        if let Some(v) = self.max_clients {
            c.limits.max_clients = v;
        }
        if let Some(v) = self.queue_depth {
            c.limits.queue_depth = v;
        }
        if let Some(v) = self.idle_timeout {
            c.idle_timeout_s = v;
        }
        if let Some(v) = self.housekeeping_ms {
            c.housekeeping_ms = v;
        }
        if let Some(v) = self.drain_timeout {
            c.drain_timeout_s = v;
        }
        if let Some(v) = self.spin_us {
            c.spin_us = v;
        }
        if let Some(v) = self.slow_ms {
            c.slow_ms = v;
        }
        c.validate()?;
        Ok(c)
    }
}

/// Exit status of a service whose serving loop panicked (EX_SOFTWARE): a supervisor restarts it.
pub const PANIC_EXIT: i32 = 70;

/// A panic on the main thread (the serving loop, iceoryx2's `fatal_panic!` included) ends the process with
/// [`PANIC_EXIT`] instead of leaving the pipeline threads alive and nobody answering. Panics on the
/// pipeline's threads are caught there and answered as errors.
fn exit_on_main_thread_panic() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        default(info);
        if std::thread::current().name() == Some("main") {
            tracing::error!("the serving loop panicked: exiting with status {PANIC_EXIT}");
            std::process::exit(PANIC_EXIT);
        }
    }));
}

/// Parses the arguments, sets up logging and serves; the exit code says how it ended.
pub fn main() -> ExitCode {
    let filter = tracing_subscriber::EnvFilter::try_from_env("COFINET_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    exit_on_main_thread_panic();
    // Freed buffers of one forward serve the next instead of being mapped and zeroed again.
    cofinet_network::host::memory::retain_freed_memory();

    let args = Args::parse();
    let config = match args.config() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if args.check {
        println!("{config:#?}");
        return ExitCode::SUCCESS;
    }
    let engine = match engine::build(&config) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: cannot build the {:?} engine: {e}", config.engine);
            return ExitCode::from(2);
        }
    };
    match run(&config, engine) {
        Ok(summary) if summary.abandoned == 0 => ExitCode::SUCCESS,
        Ok(summary) => {
            eprintln!("error: {} requests were still running when the drain timeout passed", summary.abandoned);
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
