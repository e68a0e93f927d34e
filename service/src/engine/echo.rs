//! An engine without a network, for tests and wiring checks.

use super::{Engine, EngineError, EngineInfo, EngineOutput, RegisterInput, RegisterOutput};
use cofinet_protocol::{Correspondence, FixedText, ResponseHeader};

/// Answers with the translation that maps the source centroid onto the target centroid, deterministically
/// and at once, never flagged confident (a daemon misconfigured with this engine hands out no pose a
/// back-end would trust). Correspondences (if asked for) pair point `i` with point `i`.
///
/// ```
/// use cofinet_daemon::engine::{EchoEngine, Engine, RegisterInput};
/// let src = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let tgt = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 1.0, 0.0]];
/// let input = RegisterInput { job_id: 0, request_id: 0, src: &src, tgt: &tgt, options: Default::default(), prepared: None };
/// let out = EchoEngine::new().register(&input).unwrap().output.header;
/// assert_eq!(out.transform[3], 1.0);
/// assert!(out.flags == 0 && !out.message.as_str().is_empty());
/// ```
#[derive(Debug, Default, Clone)]
pub struct EchoEngine;

impl EchoEngine {
    /// The engine.
    pub fn new() -> Self {
        Self
    }
}

/// Mean of the points in f64: four interleaved partial sums (one chain of adds is latency-bound), combined
/// in a fixed order, so equal inputs give bit-equal results.
fn centroid(points: &[[f32; 3]]) -> [f64; 3] {
    let mut part = [[0.0f64; 3]; 4];
    let (quads, rest) = points.as_chunks::<4>();
    for quad in quads {
        for (acc, p) in part.iter_mut().zip(quad) {
            for k in 0..3 {
                acc[k] += f64::from(p[k]);
            }
        }
    }
    for (acc, p) in part.iter_mut().zip(rest) {
        for k in 0..3 {
            acc[k] += f64::from(p[k]);
        }
    }
    let n = points.len().max(1) as f64;
    [0, 1, 2].map(|k| ((part[0][k] + part[1][k]) + (part[2][k] + part[3][k])) / n)
}

/// The echo result for a pair; shared with [`SlowEngine`](super::SlowEngine).
pub(super) fn echo(input: &RegisterInput<'_>) -> RegisterOutput {
    // Non-finite points are dropped, as the request allows (the service has refused them otherwise).
    let finite = |pts: &[[f32; 3]]| -> ([f64; 3], u32) {
        let (kept, _) = cofinet_geometry::cloud::finite_points(pts);
        (centroid(&kept), u32::try_from(pts.len() - kept.len()).unwrap_or(u32::MAX))
    };
    let (src, tgt) = (finite(input.src), finite(input.tgt));
    let (cs, ct) = (src.0, tgt.0);
    let mut transform = cofinet_protocol::IDENTITY;
    for k in 0..3 {
        transform[4 * k + 3] = ct[k] - cs[k];
    }
    let n = input.src.len().min(input.tgt.len());
    let correspondences = if input.options.return_correspondences {
        (0..n as u32).map(|i| Correspondence { src: i, tgt: i, confidence: 1.0 }).collect()
    } else {
        Vec::new()
    };
    let header = ResponseHeader {
        transform,
        inliers: n as u32,
        overlap: 1.0,
        confidence: 1.0,
        message: FixedText::new("the echo engine (a wiring check) matches centroids only; no registration was done"),
        dropped: [src.1, tgt.1],
        ..ResponseHeader::default()
    };
    RegisterOutput { header, correspondences, ..RegisterOutput::default() }
}

impl Engine for EchoEngine {
    fn describe(&self) -> EngineInfo {
        EngineInfo { name: "echo".into(), device: "none".into(), weights: "none (centroid translation)".into() }
    }

    fn register(&mut self, input: &RegisterInput<'_>) -> Result<EngineOutput, EngineError> {
        Ok(echo(input).into())
    }

    fn inline(&self) -> bool {
        true
    }
}
