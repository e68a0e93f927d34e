//! Several registrations in flight: one client per worker thread, pairs of files handed out in order, each
//! answer reported as it comes. The service queues what arrives while it is busy.

use crate::{Client, ClientOptions, RegisterOptions, Registration};
use cofinet_geometry::cloud::se3;
use nalgebra::Isometry3;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

/// The transform of an answer as a rigid one (the wire carries its homogeneous matrix).
pub fn rigid_transform(r: &Registration) -> Isometry3<f64> {
    se3::from_rows(&r.transform)
}

/// One pair of files to register: `src` onto `tgt`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Job {
    /// Source cloud.
    pub src: PathBuf,
    /// Target cloud.
    pub tgt: PathBuf,
}

/// The answer to one [`Job`].
#[derive(Debug, Clone)]
pub struct Done {
    /// Index of the job.
    pub job: usize,
    /// The service's answer, or why there was none (unreadable file, typed service error).
    pub result: Result<Registration, String>,
    /// Read-send-answer time, milliseconds.
    pub latency_ms: f64,
}

impl Done {
    /// Whether the service answered with a confident pose.
    pub fn confident(&self) -> bool {
        self.result.as_ref().is_ok_and(|r| r.confident)
    }
}

/// Registers every job with `in_flight` clients at once; `on_done` sees each answer in completion order.
/// Returns the answers in job order.
pub fn register_all(
    jobs: &[Job],
    options: &ClientOptions,
    register: &RegisterOptions,
    in_flight: usize,
    mut on_done: impl FnMut(&Done),
) -> Result<Vec<Done>, String> {
    let next = AtomicUsize::new(0);
    let (done_tx, done_rx) = mpsc::channel::<Done>();
    let mut out: Vec<Option<Done>> = vec![None; jobs.len()];
    std::thread::scope(|s| {
        for _ in 0..in_flight.clamp(1, 64).min(jobs.len().max(1)) {
            let (next, done_tx) = (&next, done_tx.clone());
            // A client is not Send (iceoryx2 ports): each worker connects its own.
            s.spawn(move || {
                let mut client = Client::connect(options.clone()).map_err(|e| format!("connecting: {e}"));
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { return };
                    let t = Instant::now();
                    let result = match &mut client {
                        Ok(c) => read_pair(&job.src, &job.tgt)
                            .and_then(|(src, tgt)| c.register(&src, &tgt, register).map_err(|e| e.to_string())),
                        Err(e) => Err(e.clone()),
                    };
                    if done_tx.send(Done { job: i, result, latency_ms: t.elapsed().as_secs_f64() * 1e3 }).is_err() {
                        return;
                    }
                }
            });
        }
        drop(done_tx);
        for done in done_rx.iter() {
            on_done(&done);
            let i = done.job;
            out[i] = Some(done);
        }
    });
    Ok(out.into_iter().flatten().collect())
}

/// A source and a target cloud.
type Clouds = (Vec<[f32; 3]>, Vec<[f32; 3]>);

fn read_pair(src: &Path, tgt: &Path) -> Result<Clouds, String> {
    Ok((read_cloud(src)?, read_cloud(tgt)?))
}

/// A cloud file's points, or why not (the file named).
pub(crate) fn read_cloud(path: &Path) -> Result<Vec<[f32; 3]>, String> {
    cofinet_io::read_points(path).map_err(|e| format!("reading {}: {e}", path.display()))
}

/// p50 and p99 of the latencies, milliseconds.
pub fn p50_p99(done: &[Done]) -> (f64, f64) {
    let p = cofinet_geometry::eval::Percentiles::of(&done.iter().map(|d| d.latency_ms).collect::<Vec<_>>());
    (p.p50, p.p99)
}
