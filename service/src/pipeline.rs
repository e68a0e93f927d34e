//! The worker threads: prepare (CPU) -> engine (device) -> finish (CPU), connected by channels; or, for
//! an engine that answers at once ([`Engine::inline`]), no thread at all.
//!
//! The server thread hands the pipeline a [`Clouds::Shared`] view of the client's shared memory, keeping
//! the `ActiveRequest` (which owns that memory) until the job comes back, and answering on it. The
//! prepare stage copies the points out once, into a buffer a finished job left ([`Spare`]), and checks
//! the copy (the trust boundary: nothing reads the client's memory after that). Each stage is its own
//! thread, so with [`CpuStages`] the pyramid of request k+1 and the RANSAC of request k-1 run while
//! request k is on the device. An inline engine runs the same stages on the server thread inside
//! [`Pipeline::submit`]: work of microseconds pays no thread hand-offs.

use crate::clouds::{Clouds, Spare};
use crate::engine::{CpuStages, Engine, EngineError, EngineInfo, EngineOutput, RegisterInput, RegisterOutput};
use crate::validate::{Rejection, check_cloud, check_cloud_dropping_invalid};
use cofinet_protocol::{RegisterOptions, StatusCode};
use cofinet_registrar::PreparedPair;
use std::collections::VecDeque;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TrySendError, channel, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A validated request on its way through the pipeline.
#[derive(Debug)]
pub struct Job {
    /// The server's key for the waiting `ActiveRequest`.
    pub id: u64,
    /// The client's request id.
    pub request_id: u64,
    /// Source and target points.
    pub clouds: Clouds,
    /// Decoded options.
    pub options: RegisterOptions,
    /// When the server received it.
    pub received: Instant,
    /// Set by the server when the requester has disconnected: the stages skip the job.
    pub gone: Arc<AtomicBool>,
}

/// A job [`Pipeline::submit`] gives back.
#[derive(Debug)]
pub enum Refused {
    /// Its first queue is full (of jobs whose requesters left, which it has not skipped yet).
    Full(Job),
    /// The pipeline has stopped.
    Stopped(Job),
}

/// The outcome of a [`Job`].
#[derive(Debug)]
pub struct JobResult {
    /// The job's id.
    pub id: u64,
    /// The registration or why there is none.
    pub outcome: Result<RegisterOutput, Rejection>,
    /// Time spent waiting in the queues between receipt and the engine (prepare not counted).
    pub queue_us: u64,
}

/// Makes, on the finishing thread, the function that wakes the server thread after each result. (iceoryx2
/// ports are not `Send`, so the notifier is created on the thread that uses it.)
pub type WakerFactory = Box<dyn FnOnce() -> Box<dyn FnMut()> + Send>;

/// The running pipeline.
pub struct Pipeline {
    workers: Workers,
    info: EngineInfo,
}

enum Workers {
    /// Prepare, engine and finish threads.
    Threads {
        jobs: Option<SyncSender<Job>>,
        results: Receiver<JobResult>,
        threads: Vec<JoinHandle<()>>,
        cancelled: Arc<AtomicBool>,
    },
    /// The engine itself, run by `submit` on the caller's thread.
    Inline { engine: Box<dyn Engine>, results: VecDeque<JobResult>, spare: Spare, stopped: bool },
}

struct Staged {
    job: Job,
    prepared: Result<Option<PreparedPair>, Rejection>,
    prepare_us: u64,
}

struct Done {
    staged: Staged,
    output: Result<EngineOutput, Rejection>,
    queue_us: u64,
    device_us: u64,
}

fn micros(since: Instant) -> u64 {
    u64::try_from(since.elapsed().as_micros()).unwrap_or(u64::MAX)
}

fn to_rejection(e: EngineError) -> Rejection {
    match e {
        EngineError::Rejected(m) => Rejection::new(StatusCode::InvalidInput, m),
        other => Rejection::new(StatusCode::Internal, other.to_string()),
    }
}

fn guarded<T>(what: &str, f: impl FnOnce() -> Result<T, EngineError>) -> Result<T, Rejection> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r.map_err(to_rejection),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            tracing::error!(stage = what, "engine panicked: {msg}");
            Err(Rejection::new(StatusCode::Internal, format!("engine panicked in {what}: {msg}")))
        }
    }
}

fn input<'a>(job: &'a Job, prepared: Option<&'a PreparedPair>) -> RegisterInput<'a> {
    RegisterInput {
        job_id: job.id,
        request_id: job.request_id,
        src: job.clouds.src(),
        tgt: job.clouds.tgt(),
        options: job.options,
        prepared,
    }
}

fn cancelled() -> Rejection {
    Rejection::new(StatusCode::Internal, "the service stopped before finishing")
}

/// Why `job` must not enter `stage`: the service is stopping, its requester has left, or its deadline
/// has passed. Checked before each stage, so that no stage works for an answer nobody will take.
fn skip(job: &Job, stage: &str, cancel: &AtomicBool) -> Option<Rejection> {
    if cancel.load(Ordering::SeqCst) {
        return Some(cancelled());
    }
    if job.gone.load(Ordering::Acquire) {
        return Some(Rejection::new(StatusCode::Internal, format!("the client left before {stage}")));
    }
    let deadline = job.options.deadline?;
    let waited = job.received.elapsed();
    (waited > deadline).then(|| {
        Rejection::new(
            StatusCode::DeadlineExceeded,
            format!(
                "{} ms after receipt, before {stage}; the deadline was {} ms",
                waited.as_millis(),
                deadline.as_millis()
            ),
        )
    })
}

impl Pipeline {
    /// Starts the pipeline: for an [`Engine::inline`] engine no thread, otherwise three threads whose
    /// channels `capacity` bounds (the server never has more than that many jobs in flight, so no send
    /// blocks).
    pub fn start(engine: Box<dyn Engine>, capacity: usize, make_waker: WakerFactory) -> std::io::Result<Self> {
        let info = engine.describe();
        if engine.inline() {
            let results = VecDeque::with_capacity(capacity);
            return Ok(Self {
                workers: Workers::Inline { engine, results, spare: Spare::new(), stopped: false },
                info,
            });
        }
        let stages = engine.cpu_stages();
        let (job_tx, job_rx) = sync_channel::<Job>(capacity);
        let (staged_tx, staged_rx) = sync_channel::<Staged>(capacity);
        let (done_tx, done_rx) = sync_channel::<Done>(capacity);
        let (result_tx, result_rx) = channel::<JobResult>();
        let prep_stages = stages.clone();
        let cancel = Arc::new(AtomicBool::new(false));
        let (c1, c2, c3) = (cancel.clone(), cancel.clone(), cancel.clone());
        let spare = Arc::new(Spare::new());
        let spare_back = spare.clone();
        let threads = vec![
            std::thread::Builder::new()
                .name("cofinet-prepare".into())
                .spawn(move || prepare_loop(job_rx, staged_tx, prep_stages, &spare, &c1))?,
            std::thread::Builder::new()
                .name("cofinet-engine".into())
                .spawn(move || engine_loop(engine, staged_rx, done_tx, &c2))?,
            std::thread::Builder::new()
                .name("cofinet-finish".into())
                .spawn(move || finish_loop(done_rx, result_tx, stages, make_waker, &spare_back, &c3))?,
        ];
        let workers = Workers::Threads { jobs: Some(job_tx), results: result_rx, threads, cancelled: cancel };
        Ok(Self { workers, info })
    }

    /// The engine's description.
    pub fn info(&self) -> &EngineInfo {
        &self.info
    }

    /// Hands a job to the pipeline; gives it back if the pipeline is full or stopped. An inline engine
    /// has finished the job when this returns (its result waits in [`Pipeline::try_result`]).
    #[expect(clippy::result_large_err, reason = "the job goes back to the caller by value, without an allocation")]
    pub fn submit(&mut self, mut job: Job) -> Result<(), Refused> {
        match &mut self.workers {
            Workers::Threads { jobs: Some(tx), .. } => tx.try_send(job).map_err(|e| match e {
                TrySendError::Full(j) => Refused::Full(j),
                TrySendError::Disconnected(j) => Refused::Stopped(j),
            }),
            Workers::Threads { jobs: None, .. } => Err(Refused::Stopped(job)),
            Workers::Inline { stopped: true, .. } => Err(Refused::Stopped(job)),
            Workers::Inline { engine, results, spare, stopped: false } => {
                let start = Instant::now();
                let outcome = match skip(&job, "prepare", &AtomicBool::new(false)) {
                    Some(r) => Err(r),
                    None => copy_and_check(&mut job, spare).and_then(|()| {
                        guarded("register", || engine.register(&input(&job, None))).map(|o| {
                            let mut o = o.output;
                            o.timings.total = micros(start);
                            o
                        })
                    }),
                };
                spare.give(std::mem::take(&mut job.clouds));
                results.push_back(JobResult { id: job.id, outcome, queue_us: 0 });
                Ok(())
            }
        }
    }

    /// A finished job, if any.
    pub fn try_result(&mut self) -> Option<JobResult> {
        match &mut self.workers {
            Workers::Threads { results, .. } => results.try_recv().ok(),
            Workers::Inline { results, .. } => results.pop_front(),
        }
    }

    /// Waits up to `timeout` for a finished job; `None` on timeout or when the pipeline has stopped.
    pub fn result_timeout(&mut self, timeout: Duration) -> Option<JobResult> {
        match &mut self.workers {
            Workers::Threads { results, .. } => results.recv_timeout(timeout).ok(),
            Workers::Inline { results, .. } => results.pop_front(),
        }
    }

    /// Stops accepting jobs and joins the threads once they have finished what they hold.
    pub fn shutdown(mut self) {
        if let Workers::Threads { jobs, threads, .. } = &mut self.workers {
            *jobs = None;
            for t in threads.drain(..) {
                if t.join().is_err() {
                    tracing::error!("a pipeline thread panicked");
                }
            }
        }
    }

    /// Stops accepting jobs, skips the queued ones (their results say the service stopped) and waits up
    /// to `timeout` for the work in progress; true when every thread has stopped, so no job is read any
    /// more. The threads are left running (detached) otherwise.
    pub fn cancel(&mut self, timeout: Duration) -> bool {
        let (jobs, threads, cancelled) = match &mut self.workers {
            Workers::Threads { jobs, threads, cancelled, .. } => (jobs, threads, cancelled),
            Workers::Inline { stopped, .. } => {
                *stopped = true;
                return true;
            }
        };
        cancelled.store(true, Ordering::SeqCst);
        *jobs = None;
        let deadline = Instant::now() + timeout;
        while threads.iter().any(|t| !t.is_finished()) {
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        for t in threads.drain(..) {
            if t.join().is_err() {
                tracing::error!("a pipeline thread panicked");
            }
        }
        true
    }
}

fn prepare_loop(
    jobs: Receiver<Job>,
    out: SyncSender<Staged>,
    stages: Option<Arc<dyn CpuStages>>,
    spare: &Spare,
    cancel: &AtomicBool,
) {
    for mut job in jobs {
        let start = Instant::now();
        let prepared = match skip(&job, "prepare", cancel) {
            Some(r) => Err(r),
            None => copy_and_check(&mut job, spare).and_then(|()| match &stages {
                _ if cancel.load(Ordering::SeqCst) => Err(cancelled()),
                Some(s) => guarded("prepare", || s.prepare(&input(&job, None))).map(Some),
                None => Ok(None),
            }),
        };
        let staged = Staged { job, prepared, prepare_us: micros(start) };
        if out.send(staged).is_err() {
            return;
        }
    }
}

/// The trust boundary: one copy out of the client's memory (into spare buffers), then the checks on that
/// copy.
fn copy_and_check(job: &mut Job, spare: &Spare) -> Result<(), Rejection> {
    let claimed = job.clouds.counts();
    let shared = std::mem::take(&mut job.clouds);
    job.clouds = shared.into_owned(spare).map_err(|e| {
        Rejection::new(
            StatusCode::InvalidInput,
            format!("the request claims {} + {} points: {e}", claimed.0, claimed.1),
        )
    })?;
    let drop_invalid = job.options.drop_invalid;
    let check = |name: &str, points: &[[f32; 3]]| {
        if drop_invalid {
            check_cloud_dropping_invalid(name, points.as_flattened()).map(|_| ())
        } else {
            check_cloud(name, points.as_flattened())
        }
    };
    check("src", job.clouds.src()).and_then(|()| check("tgt", job.clouds.tgt()))
}

fn engine_loop(mut engine: Box<dyn Engine>, staged: Receiver<Staged>, out: SyncSender<Done>, cancel: &AtomicBool) {
    for s in staged {
        let queue_us = micros(s.job.received).saturating_sub(s.prepare_us);
        let start = Instant::now();
        let output = match (&s.prepared, skip(&s.job, "the engine", cancel)) {
            (Err(e), _) => Err(e.clone()),
            (Ok(_), Some(r)) => Err(r),
            (Ok(p), None) => guarded("register", || engine.register(&input(&s.job, p.as_ref()))),
        };
        let done = Done { device_us: micros(start), staged: s, output, queue_us };
        if out.send(done).is_err() {
            return;
        }
    }
}

fn finish_loop(
    done: Receiver<Done>,
    out: Sender<JobResult>,
    stages: Option<Arc<dyn CpuStages>>,
    make_waker: WakerFactory,
    spare: &Spare,
    cancel: &AtomicBool,
) {
    let mut wake = make_waker();
    for d in done {
        let start = Instant::now();
        let Done { staged, output, queue_us, device_us } = d;
        let outcome = output.and_then(|EngineOutput { output: mut o, matches }| {
            if cancel.load(Ordering::SeqCst) {
                return Err(cancelled());
            }
            if let Some(s) = &stages {
                let prepared = staged.prepared.as_ref().ok().and_then(|p| p.as_ref());
                guarded("finish", || s.finish(&input(&staged.job, prepared), matches, &mut o))?;
            }
            o.timings.total = staged.prepare_us + device_us + micros(start);
            Ok(o)
        });
        // The job (and its view of shared memory) ends here, before the server learns it may let go; its
        // point buffers go back for the next copy.
        let Staged { mut job, .. } = staged;
        let id = job.id;
        spare.give(std::mem::take(&mut job.clouds));
        drop(job);
        if out.send(JobResult { id, outcome, queue_us }).is_err() {
            return;
        }
        wake();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::EchoEngine;

    /// An engine whose prepare stage voxelises the clouds and whose finish stage records how many source
    /// points that kept, from the value the job carried.
    struct Staged3;
    struct Count;

    impl CpuStages for Count {
        fn prepare(&self, input: &RegisterInput<'_>) -> Result<PreparedPair, EngineError> {
            cofinet_registrar::RegistrarSettings::indoor_light()
                .prepare(input.src, input.tgt)
                .map_err(|e| EngineError::Failed(e.to_string()))
        }
        fn finish(
            &self,
            input: &RegisterInput<'_>,
            matches: Option<cofinet_registrar::MatchOutput>,
            output: &mut RegisterOutput,
        ) -> Result<(), EngineError> {
            assert!(matches.is_none(), "the echo engine computes no correspondences");
            let n = input.prepared.ok_or(EngineError::Failed("no prepared".into()))?.src.len();
            output.header.inliers = n as u32;
            Ok(())
        }
    }

    impl Engine for Staged3 {
        fn describe(&self) -> EngineInfo {
            EngineInfo::default()
        }
        fn register(&mut self, input: &RegisterInput<'_>) -> Result<EngineOutput, EngineError> {
            assert!(input.prepared.is_some(), "prepare ran first");
            EchoEngine::new().register(input)
        }
        fn cpu_stages(&self) -> Option<Arc<dyn CpuStages>> {
            Some(Arc::new(Count))
        }
    }

    /// A 4 m x 4 m grid of 10 cm cells: 1,600 points, all kept by a 5 cm voxel.
    fn job(id: u64) -> Job {
        let src: Vec<[f32; 3]> =
            (0..1600).map(|i| [(i % 40) as f32 * 0.1, (i / 40) as f32 * 0.1, 0.1 * (i % 3) as f32]).collect();
        let clouds = Clouds::Owned { tgt: src.clone(), src };
        Job {
            id,
            request_id: id,
            clouds,
            options: Default::default(),
            received: Instant::now(),
            gone: Default::default(),
        }
    }

    /// An engine that says when each call starts, then takes `hold`.
    struct Gate {
        started: std::sync::mpsc::Sender<u64>,
        hold: Duration,
    }

    impl Engine for Gate {
        fn describe(&self) -> EngineInfo {
            EngineInfo::default()
        }
        fn register(&mut self, input: &RegisterInput<'_>) -> Result<EngineOutput, EngineError> {
            let _ = self.started.send(input.job_id);
            std::thread::sleep(self.hold);
            EchoEngine::new().register(input)
        }
    }

    fn gate(hold: Duration) -> (Pipeline, Receiver<u64>) {
        let (started, calls) = channel();
        let p = Pipeline::start(Box::new(Gate { started, hold }), 4, Box::new(|| Box::new(|| {}))).expect("threads");
        (p, calls)
    }

    #[test]
    fn cancel_skips_the_queued_jobs_and_waits_only_for_the_running_one() {
        let (mut p, calls) = gate(Duration::from_millis(300));
        for id in 0..4 {
            assert!(p.submit(job(id)).is_ok());
        }
        // Cancel while job 0 is in the engine and the others wait behind it.
        assert_eq!(calls.recv_timeout(Duration::from_secs(10)), Ok(0));
        let t = Instant::now();
        assert!(p.cancel(Duration::from_secs(10)), "the threads stop");
        assert!(t.elapsed() < Duration::from_millis(1000), "waited {:?} (4 jobs would take 1.2 s)", t.elapsed());
        let outcomes: Vec<_> =
            std::iter::from_fn(|| p.try_result()).map(|r| r.outcome.map_err(|e| e.message)).collect();
        assert_eq!(outcomes.len(), 4, "every job is handed back");
        assert!(outcomes[1..].iter().all(|o| o.as_ref().is_err_and(|m| m.contains("stopped"))), "{outcomes:?}");
        assert!(p.submit(job(9)).is_err(), "no new jobs after cancel");
        assert!(calls.try_recv().is_err(), "no queued job reached the engine");
    }

    #[test]
    fn a_job_whose_client_left_is_not_run() {
        let (mut p, calls) = gate(Duration::ZERO);
        let ghost = job(1);
        ghost.gone.store(true, Ordering::Release);
        assert!(p.submit(ghost).is_ok());
        assert!(p.submit(job(2)).is_ok());
        let first = p.result_timeout(Duration::from_secs(10)).expect("result");
        assert_eq!(first.id, 1);
        assert!(first.outcome.is_err_and(|e| e.message.contains("left before prepare")));
        assert_eq!(p.result_timeout(Duration::from_secs(10)).map(|r| (r.id, r.outcome.is_ok())), Some((2, true)));
        assert_eq!(calls.try_iter().collect::<Vec<_>>(), [2], "only the live job reached the engine");
        p.shutdown();
    }

    #[test]
    fn an_expired_job_is_not_prepared_and_its_queue_time_excludes_prepare() {
        let mut p = Pipeline::start(Box::new(Staged3), 4, Box::new(|| Box::new(|| {}))).expect("threads");
        let mut late = job(1);
        late.options.deadline = Some(Duration::from_millis(5));
        late.received = Instant::now() - Duration::from_millis(50);
        assert!(p.submit(late).is_ok());
        let r = p.result_timeout(Duration::from_secs(10)).expect("result");
        let e = r.outcome.expect_err("expired");
        assert_eq!(e.code, StatusCode::DeadlineExceeded);
        assert!(e.message.contains("before prepare"), "{}", e.message);
        let mut on_time = job(2);
        on_time.options.deadline = Some(Duration::from_secs(60));
        let received = on_time.received;
        assert!(p.submit(on_time).is_ok());
        let r = p.result_timeout(Duration::from_secs(10)).expect("result");
        let wall = micros(received);
        let total = r.outcome.expect("registered").timings.total;
        // Queue time and stage time add up to at most the time since receipt: prepare is counted once.
        assert!(r.queue_us + total <= wall, "queue {} us + stages {total} us > {wall} us", r.queue_us);
        p.shutdown();
    }

    #[test]
    fn an_inline_engine_answers_within_submit_from_a_copy_of_shared_points() {
        let mut p =
            Pipeline::start(Box::new(EchoEngine::new()), 4, Box::new(|| panic!("no waker inline"))).expect("inline");
        let points: Vec<[f32; 3]> = (0..100).map(|i| [i as f32, (i % 7) as f32, 1.0]).collect();
        let (src, tgt) = points.split_at(40);
        let mut shared = job(1);
        // SAFETY: `points` outlives the pipeline's use of it: the job is finished when `submit` returns.
        shared.clouds = Clouds::Shared(unsafe { crate::clouds::SharedClouds::new(src, tgt) });
        let ghost = job(2);
        ghost.gone.store(true, Ordering::Release);
        assert!(p.submit(shared).is_ok() && p.submit(ghost).is_ok());
        let done: Vec<_> = std::iter::from_fn(|| p.try_result()).collect();
        assert_eq!(done.iter().map(|r| r.id).collect::<Vec<_>>(), [1, 2], "both answered before any wait");
        let echo = done[0].outcome.as_ref().expect("registered");
        assert_eq!(echo.header.inliers, 40, "the 40 + 60 shared points were read");
        assert!(done[1].outcome.as_ref().is_err_and(|e| e.message.contains("left before prepare")));
        assert!(p.cancel(Duration::ZERO));
        assert!(matches!(p.submit(job(3)), Err(Refused::Stopped(_))), "no jobs after cancel");
    }

    #[test]
    fn cpu_stages_run_around_the_engine_in_order() {
        let mut p = Pipeline::start(Box::new(Staged3), 4, Box::new(|| Box::new(|| {}))).expect("threads");
        for id in 0..3 {
            assert!(p.submit(job(id)).is_ok());
        }
        let ids: Vec<u64> = (0..3)
            .map(|_| {
                let r = p.result_timeout(Duration::from_secs(5)).expect("result");
                assert_eq!(r.outcome.as_ref().map(|o| o.header.inliers), Ok(1600));
                r.id
            })
            .collect();
        assert_eq!(ids, [0, 1, 2]);
        p.shutdown();
    }
}
