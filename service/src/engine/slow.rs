//! The echo engine with a fixed delay, for queue, Busy and kill tests.

use super::{Engine, EngineError, EngineInfo, EngineOutput, RegisterInput, echo::echo};
use std::time::Duration;

/// Sleeps `delay` per request, then answers like [`EchoEngine`](super::EchoEngine).
#[derive(Debug, Clone)]
pub struct SlowEngine {
    delay: Duration,
}

impl SlowEngine {
    /// An engine taking `delay` per request.
    pub fn new(delay: Duration) -> Self {
        Self { delay }
    }
}

impl Engine for SlowEngine {
    fn describe(&self) -> EngineInfo {
        EngineInfo {
            name: "slow".into(),
            device: "none".into(),
            weights: format!("none (echo after {} ms)", self.delay.as_millis()),
        }
    }

    fn register(&mut self, input: &RegisterInput<'_>) -> Result<EngineOutput, EngineError> {
        std::thread::sleep(self.delay);
        Ok(echo(input).into())
    }
}
