//! What goes into and out of an engine.

use cofinet_protocol::{Correspondence, RegisterOptions, ResponseHeader, StageTimings};
use cofinet_registrar::{MatchOutput, PreparedPair};

/// One validated registration request: both clouds have >= 3 finite points, are not degenerate and
/// are within the service's limits.
pub struct RegisterInput<'a> {
    /// The service's own id of the job: unique while the service runs, the key of everything the stages
    /// keep, and in every log line.
    pub job_id: u64,
    /// The client's request id: echoed back, never used as a key (two clients may use the same one).
    pub request_id: u64,
    /// Source points (metres).
    pub src: &'a [[f32; 3]],
    /// Target points (metres).
    pub tgt: &'a [[f32; 3]],
    /// Options of the request, `preset` already resolved against the service default.
    pub options: RegisterOptions,
    /// Output of the prepare stage, if the engine has one.
    pub prepared: Option<&'a PreparedPair>,
}

impl std::fmt::Debug for RegisterInput<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegisterInput")
            .field("job_id", &self.job_id)
            .field("request_id", &self.request_id)
            .field("n_src", &self.src.len())
            .field("n_tgt", &self.tgt.len())
            .field("options", &self.options)
            .field("prepared", &self.prepared.is_some())
            .finish()
    }
}

/// The result of one registration, in the shape it is sent in: the response header (the server adds the
/// request's id, the queue and service times and the correspondence count) and the payload.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RegisterOutput {
    /// Transform, scores, flags (CONFIDENT), the doubt as the message, information matrix, dropped points,
    /// pose source and clique size (the server adds `timings_us` from `timings`).
    pub header: ResponseHeader,
    /// The engine's stage timings (the pipeline sets `total`).
    pub timings: StageTimings,
    /// Correspondences, when the request asked for them.
    pub correspondences: Vec<Correspondence>,
}

/// What the device stage hands the finish stage.
#[derive(Debug, Default)]
pub struct EngineOutput {
    /// The result so far (complete for engines without CPU stages).
    pub output: RegisterOutput,
    /// The network's correspondences, which the finish stage turns into a pose.
    pub matches: Option<MatchOutput>,
}

impl From<RegisterOutput> for EngineOutput {
    fn from(output: RegisterOutput) -> Self {
        Self { output, matches: None }
    }
}

/// Name, device and weights of an engine.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct EngineInfo {
    /// `echo`, `slow`, `model`, ...
    pub name: String,
    /// Where it runs.
    pub device: String,
    /// What it loaded.
    pub weights: String,
}

/// Why an engine could not register a pair or could not start.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The engine cannot be built (unknown name, weights missing, no device).
    #[error("engine unavailable: {0}")]
    Unavailable(String),
    /// The input passed the service's checks but the engine refuses it (e.g. wrong scale for the preset);
    /// answered `InvalidInput`.
    #[error("{0}")]
    Rejected(String),
    /// Anything else; answered `Internal`.
    #[error("{0}")]
    Failed(String),
}
