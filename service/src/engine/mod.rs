//! The registration engine behind the service, and the one place that picks it.
//!
//! The service never sees the network: it hands validated clouds to an [`Engine`] on a worker thread that
//! owns the device. Optional [`CpuStages`] run before and after the device call on their own threads, so the
//! pyramid of the next request and the RANSAC of the previous one overlap the device work.

mod echo;
mod model;
mod slow;
mod types;

pub use echo::EchoEngine;
pub use model::{EMBEDDED_NAME, EMBEDDED_WEIGHTS, ModelEngine, SHIPPED_PRESET, SHIPPED_WEIGHTS};
pub use slow::SlowEngine;
pub use types::{EngineError, EngineInfo, EngineOutput, RegisterInput, RegisterOutput};

use cofinet_registrar::{MatchOutput, PreparedPair};

use crate::Config;
use std::sync::Arc;

/// A registration backend.
pub trait Engine: Send {
    /// Name, device and weights, for the status service and logs.
    fn describe(&self) -> EngineInfo;

    /// Registers one validated pair (the device part when [`Engine::cpu_stages`] is `Some`).
    fn register(&mut self, input: &RegisterInput<'_>) -> Result<EngineOutput, EngineError>;

    /// CPU stages to run on their own threads around [`Engine::register`]; `None` (the default) runs
    /// everything in `register`.
    fn cpu_stages(&self) -> Option<Arc<dyn CpuStages>> {
        None
    }

    /// True for an engine that answers within microseconds and has no [`CpuStages`]: the server thread
    /// then runs the copy, the checks and [`Engine::register`] itself when a request arrives, without the
    /// pipeline's threads and their hand-offs (while it runs, no other request or status query is served).
    fn inline(&self) -> bool {
        false
    }
}

/// CPU work before and after the device, shared by the pipeline's threads. The values travel with the
/// job, so nothing is kept on the side.
pub trait CpuStages: Send + Sync {
    /// Before the device (checks, voxel grid, pyramid). The value reaches `register` and `finish` as
    /// [`RegisterInput::prepared`].
    fn prepare(&self, input: &RegisterInput<'_>) -> Result<PreparedPair, EngineError>;

    /// After the device: the pose from the correspondences `register` returned in [`EngineOutput::matches`].
    fn finish(
        &self,
        input: &RegisterInput<'_>,
        matches: Option<MatchOutput>,
        output: &mut RegisterOutput,
    ) -> Result<(), EngineError>;
}

/// Builds the engine `config.engine` names: `model` (CoFiNet), `echo` or `slow` (wiring tests).
///
/// ```
/// let config = cofinet_daemon::Config { engine: "echo".into(), ..Default::default() };
/// let engine = cofinet_daemon::engine::build(&config).unwrap();
/// assert_eq!(engine.describe().name, "echo");
/// ```
pub fn build(config: &Config) -> Result<Box<dyn Engine>, EngineError> {
    match config.engine.as_str() {
        "echo" => Ok(Box::new(EchoEngine::new())),
        "slow" => Ok(Box::new(SlowEngine::new(std::time::Duration::from_millis(config.slow_ms)))),
        "model" => Ok(Box::new(ModelEngine::load(config)?)),
        other => Err(EngineError::Unavailable(format!("unknown engine {other:?} (available: model, echo, slow)"))),
    }
}
