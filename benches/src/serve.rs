//! Hidden `serve` subcommand: the service's server loop (`cofinet_daemon::run`) in a child process, in the
//! namespace the parent put into the environment.

use crate::error::BenchError;
use cofinet_daemon::{Config, engine};

/// What `serve` runs.
pub struct Serve {
    /// echo, slow or model.
    pub engine: String,
    /// Most requests queued or running.
    pub queue_depth: usize,
    /// Exit after this many idle seconds (a safety net if the parent dies).
    pub idle_timeout_s: u64,
    /// auto, cpu or gpu.
    pub device: String,
    /// Weights of the model engine (default: the embedded ones).
    pub weights: Option<std::path::PathBuf>,
    /// Their preset (default: the shipped one for the embedded weights).
    pub preset: Option<cofinet_ipc_client::Preset>,
}

/// Builds the engine and serves until SIGTERM or the idle timeout.
pub fn run(serve: &Serve) -> Result<(), BenchError> {
    let filter = tracing_subscriber::EnvFilter::try_from_env("COFINET_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let engine_name = serve.engine.as_str();
    let mut config = Config {
        engine: engine_name.into(),
        housekeeping_ms: 100,
        idle_timeout_s: serve.idle_timeout_s,
        drain_timeout_s: 10,
        device: serve.device.clone(),
        weights: serve.weights.clone(),
        preset: serve.preset,
        ..Config::default()
    };
    config.limits.queue_depth = serve.queue_depth;
    if engine_name == "model" && serve.weights.is_none() && serve.preset.is_none() {
        config.preset = Some(engine::SHIPPED_PRESET);
    }
    let engine = engine::build(&config)
        .map_err(|e| BenchError::Service(format!("cannot build the {engine_name:?} engine: {e}")))?;
    let summary = cofinet_daemon::run(&config, engine).map_err(|e| BenchError::Service(e.to_string()))?;
    eprintln!(
        "serve: stopped ({:?}), {} ok, {} failed, {} abandoned",
        summary.reason, summary.ok, summary.failed, summary.abandoned
    );
    Ok(())
}
