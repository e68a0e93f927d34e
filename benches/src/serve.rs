//! Hidden `serve` subcommand: the service's server loop (`cofinet_service::run`) in a child process, in the
//! namespace the parent put into the environment.

use crate::error::BenchError;
use cofinet_service::{Config, engine};

/// Builds the engine and serves until SIGTERM or `idle_timeout_s` (a safety net if the parent dies).
pub fn run(engine_name: &str, queue_depth: usize, idle_timeout_s: u64, device: &str) -> Result<(), BenchError> {
    let filter = tracing_subscriber::EnvFilter::try_from_env("COFINET_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let mut config = Config {
        engine: engine_name.into(),
        housekeeping_ms: 100,
        idle_timeout_s,
        drain_timeout_s: 10,
        device: device.into(),
        ..Config::default()
    };
    config.limits.queue_depth = queue_depth;
    if engine_name == "model" {
        config.preset = Some(engine::SHIPPED_PRESET);
    }
    let engine = engine::build(&config)
        .map_err(|e| BenchError::Service(format!("cannot build the {engine_name:?} engine: {e}")))?;
    let summary = cofinet_service::run(&config, engine).map_err(|e| BenchError::Service(e.to_string()))?;
    eprintln!(
        "serve: stopped ({:?}), {} ok, {} failed, {} abandoned",
        summary.reason, summary.ok, summary.failed, summary.abandoned
    );
    Ok(())
}
