//! The event loop: one thread owns every iceoryx2 port and sleeps on a WaitSet until a client or the
//! pipeline wakes it, or the housekeeping interval passes.

use crate::cleanup::{DeadNodes, remove_dead_nodes};
use crate::clouds::{Clouds, SharedClouds};
use crate::engine::{Engine, RegisterOutput};
use crate::error::{ServiceError, ipc_err};
use crate::pipeline::{Job, JobResult, Pipeline, Refused, WakerFactory};
use crate::validate::{Rejection, check_header};
use crate::{Config, DeadNodeWatch, Limits, Pace, Stats};
use cofinet_protocol::{
    Correspondence, FLOATS_PER_POINT, FixedText, IpcError, PROTOCOL_VERSION, RequestHeader, ResponseFlags,
    ResponseHeader, ServiceNames, StatusCode, StatusReport, StatusRequest, iox_config,
};
use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tracing::{debug, info, warn};

type RegServer = Server<ipc::Service, [f32], RequestHeader, [Correspondence], ResponseHeader>;
type RegActive = ActiveRequest<ipc::Service, [f32], RequestHeader, [Correspondence], ResponseHeader>;
type RegService = iceoryx2::service::port_factory::request_response::PortFactory<
    ipc::Service,
    [f32],
    RequestHeader,
    [Correspondence],
    ResponseHeader,
>;
type StatusServer = Server<ipc::Service, StatusRequest, (), StatusReport, ()>;
type StatusService =
    iceoryx2::service::port_factory::request_response::PortFactory<ipc::Service, StatusRequest, (), StatusReport, ()>;
type EventService = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Why [`run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT or SIGTERM.
    Signal,
    /// No request for `idle_timeout_s`.
    IdleTimeout,
}

/// What the service did before it stopped.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Why it stopped.
    pub reason: StopReason,
    /// Requests answered Ok.
    pub ok: u64,
    /// Requests answered otherwise.
    pub failed: u64,
    /// In-flight requests left unanswered when the drain timeout passed.
    pub abandoned: usize,
}

struct InFlight {
    active: RegActive,
    request_id: u64,
    reply_to: u128,
    received: Instant,
    /// The job's flag, set here when the requester has disconnected (the pipeline then skips it).
    gone: Arc<AtomicBool>,
    deadline: Option<Duration>,
}

/// Everything the loop touches, borrowed from `run`'s stack.
struct Loop<'a> {
    config: &'a Config,
    register: &'a RegService,
    server: &'a RegServer,
    status: &'a StatusServer,
    reply: &'a Notifier<ipc::Service>,
    pipeline: &'a mut Pipeline,
    in_flight: HashMap<u64, InFlight>,
    /// The register service's clients, as `mark_gone` last listed them.
    connected: Vec<UniqueClientId>,
    next_id: u64,
    stats: Stats,
    started: Instant,
    last_activity: Instant,
    draining: bool,
}

/// Status clients (health probes, `cofinet-client status`) the services admit beyond `max_clients`: a
/// probe opens no register client, so it finds a slot when every register slot is taken.
const STATUS_PROBES: usize = 8;

/// Housekeeping intervals without a request after which the dead-node watch slows down ([`Pace::Seldom`]):
/// a client that dies with nothing in flight holds only its slot.
const QUIET: u32 = 2;

/// Serves until SIGINT/SIGTERM (then drains) or the idle timeout. Builds every iceoryx2 resource, cleans
/// those of dead nodes first, and starts the pipeline on `engine`.
pub fn run(config: &Config, engine: Box<dyn Engine>) -> Result<RunSummary, ServiceError> {
    config.validate()?;
    let names = ServiceNames::resolve(config.service_prefix.as_deref());
    let mut iox = iox_config(None)?;
    // Connections of clients that left with requests in flight wait here until those are answered; a
    // full buffer is fatal in iceoryx2. At most `2 * queue_depth` jobs are in flight (live and left).
    iox.defaults.request_response.server_expired_connection_buffer = (2 * config.limits.queue_depth).max(128);
    let node = NodeBuilder::new().config(&iox).create::<ipc::Service>().map_err(ipc_err("creating the node"))?;
    remove_dead_nodes(&node);
    let ports = Ports::open(&node, &names, &config.limits)?;
    // Dead clients are looked for on a thread of their own: the listing takes milliseconds that this
    // loop would not answer in.
    let watch = DeadNodeWatch::start(iox.clone(), Duration::from_millis(config.housekeeping_ms))?;
    let limits = &config.limits;
    let mut pipeline = Pipeline::start(engine, limits.queue_depth, waker_factory(iox.clone(), names.wake.clone()))?;
    let info = pipeline.info().clone();
    info!(
        prefix = %names.prefix, engine = %info.name, device = %info.device, weights = %info.weights,
        max_points = limits.max_points, max_clients = limits.max_clients, queue_depth = limits.queue_depth,
        "cofinet-service ready on {}", names.register
    );
    let mut state = Loop {
        config,
        register: &ports.register,
        server: &ports.server,
        status: &ports.status,
        reply: &ports.reply,
        pipeline: &mut pipeline,
        in_flight: HashMap::new(),
        connected: Vec::with_capacity(limits.max_clients),
        next_id: 1,
        stats: Stats::default(),
        started: Instant::now(),
        last_activity: Instant::now(),
        draining: false,
    };
    let reason = serve(&mut state, &ports, &node, &watch)?;
    info!(?reason, in_flight = state.in_flight.len(), "stopping: draining in-flight requests");
    let left = state.drain(Duration::from_secs(config.drain_timeout_s));
    let summary = RunSummary { reason, ok: state.stats.ok, failed: state.stats.failed, abandoned: left.len() };
    drop(state);
    release(pipeline, left, config.drain_timeout_s);
    info!(ok = summary.ok, failed = summary.failed, abandoned = summary.abandoned, "cofinet-service stopped");
    Ok(summary)
}

/// The service's iceoryx2 ports: the register service and its server, the status service and its server,
/// the wake event's listener (clients and the finish thread wake the loop) and the reply event's notifier
/// (the loop wakes waiting clients). The event services are kept for as long as their ports.
struct Ports {
    register: RegService,
    server: RegServer,
    status_service: StatusService,
    status: StatusServer,
    _wake: EventService,
    wake_listener: Listener<ipc::Service>,
    _reply: EventService,
    reply: Notifier<ipc::Service>,
}

impl Ports {
    fn open(node: &Node<ipc::Service>, names: &ServiceNames, limits: &Limits) -> Result<Self, ServiceError> {
        let max_nodes = limits.max_clients + STATUS_PROBES + 8;
        let register = node
            .service_builder(&ServiceNames::iox(&names.register)?)
            .request_response::<[f32], [Correspondence]>()
            .request_user_header::<RequestHeader>()
            .response_user_header::<ResponseHeader>()
            .max_clients(limits.max_clients)
            .max_servers(1)
            .max_nodes(max_nodes)
            .open_or_create()
            .map_err(ipc_err("opening the register service"))?;
        let server = register
            .server_builder()
            .initial_max_slice_len(1024)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| {
                IpcError::new("creating the register server (is another cofinet-service serving this prefix?)", &e)
            })?;
        let status_service = node
            .service_builder(&ServiceNames::iox(&names.status)?)
            .request_response::<StatusRequest, StatusReport>()
            .max_clients(limits.max_clients + STATUS_PROBES)
            .max_servers(1)
            .max_nodes(max_nodes)
            .open_or_create()
            .map_err(ipc_err("opening the status service"))?;
        let status = status_service.server_builder().create().map_err(ipc_err("creating the status server"))?;
        let wake = node
            .service_builder(&ServiceNames::iox(&names.wake)?)
            .event()
            .max_notifiers(limits.max_clients + STATUS_PROBES + 4)
            .max_listeners(2)
            .max_nodes(max_nodes)
            .open_or_create()
            .map_err(ipc_err("opening the wake event service"))?;
        let wake_listener = wake.listener_builder().create().map_err(ipc_err("creating the wake listener"))?;
        let reply_service = node
            .service_builder(&ServiceNames::iox(&names.reply)?)
            .event()
            .max_listeners(limits.max_clients + STATUS_PROBES + 4)
            .max_notifiers(4)
            .max_nodes(max_nodes)
            .open_or_create()
            .map_err(ipc_err("opening the reply event service"))?;
        let reply = reply_service.notifier_builder().create().map_err(ipc_err("creating the reply notifier"))?;
        let (_wake, _reply) = (wake, reply_service);
        Ok(Self { register, server, status_service, status, _wake, wake_listener, _reply, reply })
    }
}

/// The loop: wait for a signal or the housekeeping interval, handle what is pending, keep house; until
/// SIGINT/SIGTERM or the idle timeout.
fn serve(
    state: &mut Loop<'_>,
    ports: &Ports,
    node: &Node<ipc::Service>,
    watch: &DeadNodeWatch,
) -> Result<StopReason, ServiceError> {
    let config = state.config;
    let waitset = WaitSetBuilder::new().create::<ipc::Service>().map_err(ipc_err("creating the waitset"))?;
    let _wake_guard = waitset.attach_notification(&ports.wake_listener).map_err(ipc_err("attaching the listener"))?;
    let housekeeping = Duration::from_millis(config.housekeeping_ms);
    let _tick = waitset.attach_interval(housekeeping).map_err(ipc_err("attaching the interval"))?;
    let mut last_housekeeping = Instant::now();
    let spin = Duration::from_micros(config.spin_us);
    // The last piece of work. While it is within `spin` (the polling left only for a housekeeping tick) the
    // WaitSet is asked for signals alone (zero timeout), so sustained traffic never meets a sleeping loop.
    let mut last_work = Instant::now().checked_sub(spin).unwrap_or_else(Instant::now);
    loop {
        let timeout = if last_work.elapsed() < spin { Duration::ZERO } else { Duration::MAX };
        let run = waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map_err(ipc_err("waiting on the waitset"))?;
        match run {
            WaitSetRunResult::TerminationRequest => return Ok(StopReason::Signal),
            // Any signal that interrupts the wait (SIGSTOP/SIGCONT, a debugger or profiler attaching)
            // ends up here; SIGINT and SIGTERM are reported as TerminationRequest by the next call.
            WaitSetRunResult::Interrupt => continue,
            _ => {}
        }
        let poll = Poll { spin, housekeeping, last_housekeeping };
        poll.pump(state, &ports.wake_listener, &mut last_work);
        if last_housekeeping.elapsed() >= housekeeping {
            last_housekeeping = Instant::now();
            if let Some(reason) = keep_house(state, ports, node, watch) {
                return Ok(reason);
            }
        }
    }
}

/// How long the loop keeps polling after work, and when it last kept house.
struct Poll {
    spin: Duration,
    housekeeping: Duration,
    last_housekeeping: Instant,
}

impl Poll {
    /// Handles what is pending; keeps polling for `spin` after the last piece of work (not after a wake
    /// that brought none, such as an idle housekeeping tick), so a request that follows soon skips a
    /// wake-up. The listener is drained once, when the polling ends (or the WaitSet wakes at once again),
    /// and everything is looked at once more after that drain, so no notification is lost: one after the
    /// drain wakes the next wait. Under sustained traffic the polling ends at every housekeeping tick, so
    /// the housekeeping and the WaitSet's check for SIGINT/SIGTERM still run.
    fn pump(&self, state: &mut Loop<'_>, wake_listener: &Listener<ipc::Service>, last_work: &mut Instant) {
        loop {
            let worked = state.pump();
            if worked {
                *last_work = Instant::now();
            }
            let tick = self.last_housekeeping.elapsed() >= self.housekeeping;
            if tick || (!worked && last_work.elapsed() >= self.spin) {
                if let Err(e) = wake_listener.try_wait(|_| {}) {
                    warn!("draining the wake listener failed: {e:?}");
                }
                if state.pump() {
                    *last_work = Instant::now();
                    if !tick {
                        continue;
                    }
                }
                return;
            }
            if !worked {
                std::thread::yield_now();
            }
        }
    }
}

/// One housekeeping tick: the dead-node watch's pace, dead clients' cleanup, the idle timeout.
fn keep_house(
    state: &mut Loop<'_>,
    ports: &Ports,
    node: &Node<ipc::Service>,
    watch: &DeadNodeWatch,
) -> Option<StopReason> {
    let config = state.config;
    let housekeeping = Duration::from_millis(config.housekeeping_ms);
    // A client that died stays among a service's clients until its node is cleaned up, so with no client on
    // either service and nothing in flight there is nothing to clean, and an idle service skips the scan of
    // iceoryx2's node files; clients that have been quiet for a while are looked at every few intervals only.
    let clients =
        ports.register.dynamic_config().number_of_clients() + ports.status_service.dynamic_config().number_of_clients();
    let watching = clients > 0 || !state.in_flight.is_empty();
    let quiet = state.in_flight.is_empty() && state.last_activity.elapsed() >= QUIET * housekeeping;
    watch.set_pace(match (watching, quiet) {
        (false, _) => Pace::Off,
        (true, false) => Pace::Often,
        (true, true) => Pace::Seldom,
    });
    if watching && watch.take_dead_seen() {
        // Find the dead first, then take in what is queued, then clean: the cleanup removes a dead client's
        // requests with its node, and a request it sent just before it died is still to be served.
        let dead = DeadNodes::find(node.config());
        state.receive_requests();
        state.mark_gone();
        dead.remove();
    } else if watching {
        state.mark_gone();
    }
    let idle = config.idle_timeout()?;
    (state.in_flight.is_empty() && state.last_activity.elapsed() >= idle).then_some(StopReason::IdleTimeout)
}

/// Stops the pipeline. Requests left unanswered after the drain keep their shared memory mapped while an
/// engine call may still read them.
fn release(mut pipeline: Pipeline, left: Vec<InFlight>, drain_timeout_s: u64) {
    if left.is_empty() {
        pipeline.shutdown();
    } else if pipeline.cancel(Duration::from_secs(drain_timeout_s.max(1))) {
        // No thread reads the abandoned requests' shared memory any more.
        drop(left);
    } else {
        // An engine call is still reading them: keep their memory mapped until the process exits.
        warn!(abandoned = left.len(), "the engine is still busy; its requests' shared memory stays mapped until exit");
        std::mem::forget(left);
    }
}

/// The finish thread's waker: its own node and a notifier on the wake service.
fn waker_factory(iox: iceoryx2::config::Config, wake_name: String) -> WakerFactory {
    Box::new(move || {
        let make = || -> Result<(Node<ipc::Service>, Notifier<ipc::Service>), String> {
            let node = NodeBuilder::new()
                .config(&iox)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map_err(|e| format!("{e:?}"))?;
            let name = ServiceNames::iox(&wake_name).map_err(|e| e.to_string())?;
            let service = node.service_builder(&name).event().open().map_err(|e| format!("{e:?}"))?;
            let notifier = service.notifier_builder().create().map_err(|e| format!("{e:?}"))?;
            Ok((node, notifier))
        };
        match make() {
            Ok((node, notifier)) => Box::new(move || {
                let _keep = &node;
                if let Err(e) = notifier.notify() {
                    warn!("cannot wake the server thread: {e:?}");
                }
            }),
            Err(e) => {
                warn!("no waker for the pipeline ({e}); results wait for the housekeeping tick");
                Box::new(|| {})
            }
        }
    })
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

impl Loop<'_> {
    /// Handles everything pending: finished jobs, new requests, status queries. True when there was any.
    fn pump(&mut self) -> bool {
        let worked = self.finish_results();
        worked | self.receive_requests() | self.answer_status()
    }

    /// Answers every finished job; true when there was one.
    fn finish_results(&mut self) -> bool {
        let mut any = false;
        while let Some(result) = self.pipeline.try_result() {
            self.finish(result);
            any = true;
        }
        any
    }

    /// Accepts every waiting request, answering what has finished after each (an inline engine's job at
    /// once, so that it holds no queue slot while the next is admitted); true when there was one.
    fn receive_requests(&mut self) -> bool {
        let mut any = false;
        loop {
            match self.server.receive() {
                Ok(Some(active)) => {
                    self.accept(active);
                    self.finish_results();
                    any = true;
                }
                Ok(None) => return any,
                Err(e) => {
                    warn!("receiving a request failed: {e:?}");
                    return any;
                }
            }
        }
    }

    fn accept(&mut self, active: RegActive) {
        let received = Instant::now();
        self.last_activity = received;
        let header = *active.user_header();
        let rid = header.request_id;
        debug!(request_id = rid, n_src = header.n_src, n_tgt = header.n_tgt, "request received");
        if self.draining {
            return self.reject(
                &active,
                &header,
                received,
                Rejection::new(StatusCode::Busy, "the service is shutting down"),
            );
        }
        // The payload's length is the client's word (its chunk header): bounded by what this service
        // accepts before anything else, and no point is read on this thread.
        let payload = active.payload();
        let most = 2 * self.config.limits.max_points as usize * FLOATS_PER_POINT;
        if payload.len() > most {
            let msg = format!(
                "the payload holds {} floats, this service accepts at most {most} (2 x {} points)",
                payload.len(),
                self.config.limits.max_points
            );
            return self.reject(&active, &header, received, Rejection::new(StatusCode::TooLarge, msg));
        }
        let options = match check_header(&header, payload.len(), &self.config.limits) {
            Ok(o) => o,
            Err(r) => return self.reject(&active, &header, received, r),
        };
        if let Err(msg) = self.admit(&active) {
            return self.reject(&active, &header, received, Rejection::new(StatusCode::Busy, msg));
        }
        // No copy here: the pipeline's prepare thread copies the points out of shared memory and checks them.
        let (src, tgt) = payload.split_at(header.n_src as usize * FLOATS_PER_POINT);
        // SAFETY: `active` owns this payload and goes into `in_flight` below; it leaves it only after the
        // pipeline has handed this job back (`finish`), or after `Pipeline::cancel` has stopped every
        // thread (`run`), or never (forgotten when the engine cannot be stopped); the pipeline reads it once,
        // to copy it (a client that writes it after sending changes only what that copy reads, never what
        // was checked). If `submit` fails the job comes back here and is dropped before `active`.
        let shared =
            unsafe { SharedClouds::new(src.as_chunks::<FLOATS_PER_POINT>().0, tgt.as_chunks::<FLOATS_PER_POINT>().0) };
        let id = self.next_id;
        self.next_id += 1;
        let gone = Arc::new(AtomicBool::new(false));
        let job = Job { id, request_id: rid, clouds: Clouds::Shared(shared), options, received, gone: gone.clone() };
        if let Err(refused) = self.pipeline.submit(job) {
            let r = match refused {
                Refused::Full(_) => Rejection::new(StatusCode::Busy, "the pipeline is full of requests still leaving"),
                Refused::Stopped(_) => Rejection::new(StatusCode::Internal, "the engine pipeline has stopped"),
            };
            return self.reject(&active, &header, received, r);
        }
        let (reply_to, deadline) = (header.reply_to, options.deadline);
        self.in_flight.insert(id, InFlight { active, request_id: rid, reply_to, received, gone, deadline });
    }

    /// Marks the jobs whose requester has disconnected, so that the pipeline skips them and they hold no
    /// slot of the queue; true when there was one.
    /// A job counts as gone when its request's channel has closed or its client port is no longer among
    /// the service's clients: iceoryx2 keys a channel by the port's slot, which a new client may take over.
    fn mark_gone(&mut self) -> bool {
        if self.in_flight.is_empty() {
            return false;
        }
        let connected = &mut self.connected;
        connected.clear();
        self.register.dynamic_config().list_clients(|c| {
            connected.push(c.client_id);
            CallbackProgression::Continue
        });
        let connected = &self.connected;
        let mut any = false;
        for f in self.in_flight.values() {
            if !f.gone.load(Ordering::Relaxed) && (!f.active.is_connected() || !connected.contains(&f.active.origin()))
            {
                debug!(request_id = f.request_id, "the client left: its job is skipped");
                f.gone.store(true, Ordering::Release);
                any = true;
            }
        }
        any
    }

    /// Whether a request of `active`'s client fits: the live jobs (of clients still connected) fill at most
    /// the queue, and no client holds more than its share of it (the queue depth over the connected
    /// clients, at least one).
    fn admit(&mut self, active: &RegActive) -> Result<(), String> {
        self.mark_gone();
        let depth = self.config.limits.queue_depth;
        let live = || self.in_flight.values().filter(|f| !f.gone.load(Ordering::Relaxed));
        let in_flight = live().count();
        if in_flight >= depth {
            return Err(format!("{in_flight} requests in flight, the queue holds {depth}"));
        }
        if self.in_flight.len() >= 2 * depth {
            return Err(format!(
                "{} requests of clients that left are still being dropped",
                self.in_flight.len() - in_flight
            ));
        }
        let clients = self.register.dynamic_config().number_of_clients().max(1);
        let share = (depth / clients).max(1);
        let origin = active.origin();
        let mine = live().filter(|f| f.active.origin() == origin).count();
        if mine >= share {
            return Err(format!(
                "this client has {mine} requests in flight, its share of the queue ({depth} over {clients} clients)"
            ));
        }
        Ok(())
    }

    fn reject(&mut self, active: &RegActive, header: &RequestHeader, received: Instant, r: Rejection) {
        let busy = r.code == StatusCode::Busy;
        if busy {
            debug!(request_id = header.request_id, "busy: {}", r.message);
        } else {
            warn!(request_id = header.request_id, status = r.code.name(), "rejected: {}", r.message);
        }
        let mut h = ResponseHeader::failure(header.request_id, r.code, &r.message);
        h.service_us = micros(received.elapsed());
        self.respond(active, header.request_id, header.reply_to, &h, &[]);
        self.stats.record_failure(busy);
    }

    fn finish(&mut self, result: JobResult) {
        self.mark_gone();
        let Some(f) = self.in_flight.remove(&result.id) else {
            warn!(job = result.id, "result for an unknown job");
            return;
        };
        if f.gone.load(Ordering::Acquire) {
            debug!(request_id = f.request_id, "the client left: no answer");
            self.stats.record_failure(false);
            return;
        }
        let service_us = micros(f.received.elapsed());
        match result.outcome.and_then(|o| check_output(&o).map(|()| o)) {
            Ok(out) => {
                let mut h = ok_header(f.request_id, &out, result.queue_us, service_us);
                if f.deadline.is_some_and(|d| f.received.elapsed() > d) {
                    h.flags |= ResponseFlags::LATE;
                }
                info!(
                    request_id = f.request_id,
                    inliers = out.header.inliers,
                    overlap = out.header.overlap,
                    total_us = out.timings.total,
                    queue_us = result.queue_us,
                    service_us,
                    "registered"
                );
                let corr = if h.n_correspondences > 0 { &out.correspondences[..] } else { &[] };
                self.respond(&f.active, f.request_id, f.reply_to, &h, corr);
                self.stats.record_ok(&out.timings, result.queue_us, service_us);
            }
            Err(r) => {
                warn!(request_id = f.request_id, status = r.code.name(), "failed: {}", r.message);
                let mut h = ResponseHeader::failure(f.request_id, r.code, &r.message);
                h.queue_us = result.queue_us;
                h.service_us = service_us;
                self.respond(&f.active, f.request_id, f.reply_to, &h, &[]);
                self.stats.record_failure(false);
            }
        }
    }

    fn respond(
        &self,
        active: &RegActive,
        request_id: u64,
        reply_to: u128,
        h: &ResponseHeader,
        corr: &[Correspondence],
    ) {
        if !active.is_connected() {
            debug!(request_id, "client gone before the answer");
            return;
        }
        let sent = active.loan_slice_uninit(corr.len()).map_err(|e| format!("{e:?}")).and_then(|mut r| {
            *r.user_header_mut() = *h;
            r.write_from_slice(corr).send().map_err(|e| format!("{e:?}"))
        });
        match sent {
            Ok(()) => notify(self.reply, reply_to),
            Err(e) => warn!(request_id, "cannot send the response: {e}"),
        }
    }

    /// Answers every waiting status query; true when there was one.
    fn answer_status(&mut self) -> bool {
        let mut any = false;
        loop {
            match self.status.receive() {
                Ok(Some(active)) => {
                    any = true;
                    let query = *active.payload();
                    let report = self.report();
                    match active.send_copy(report) {
                        Ok(()) => notify(self.reply, query.reply_to),
                        Err(e) => warn!("cannot answer a status query: {e:?}"),
                    }
                }
                Ok(None) => return any,
                Err(e) => {
                    warn!("receiving a status query failed: {e:?}");
                    return any;
                }
            }
        }
    }

    fn report(&self) -> StatusReport {
        let info = self.pipeline.info();
        StatusReport {
            version: PROTOCOL_VERSION,
            ready: u32::from(!self.draining),
            pid: std::process::id(),
            queue_depth: u32::try_from(self.in_flight.len()).unwrap_or(u32::MAX),
            queue_capacity: u32::try_from(self.config.limits.queue_depth).unwrap_or(u32::MAX),
            max_points: self.config.limits.max_points,
            uptime_s: self.started.elapsed().as_secs_f64(),
            requests_ok: self.stats.ok,
            requests_failed: self.stats.failed,
            requests_busy: self.stats.busy,
            engine: FixedText::new(&info.name),
            device: FixedText::new(&info.device),
            weights: FixedText::new(&info.weights),
            stages: self.stats.stage_stats(),
            queue: self.stats.queue_stats(),
            service: self.stats.service_stats(),
        }
    }

    /// Answers the in-flight requests as they finish (new ones get Busy) until none is left or `timeout`
    /// passes; answers those left with Internal and returns them (the pipeline may still read their
    /// shared memory, so the caller decides when they may go).
    fn drain(&mut self, timeout: Duration) -> Vec<InFlight> {
        self.draining = true;
        let deadline = Instant::now() + timeout;
        while !self.in_flight.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            if let Some(result) = self.pipeline.result_timeout(left.min(Duration::from_millis(50))) {
                self.finish(result);
            }
            self.receive_requests();
            self.answer_status();
        }
        let left: Vec<InFlight> = self.in_flight.drain().map(|(_, f)| f).collect();
        for f in &left {
            let h = ResponseHeader::failure(f.request_id, StatusCode::Internal, "the service stopped before finishing");
            if f.active.is_connected()
                && let Ok(mut r) = f.active.loan_slice_uninit(0)
            {
                *r.user_header_mut() = h;
                let _ = r.write_from_slice(&[]).send();
                notify(self.reply, f.reply_to);
            }
        }
        left
    }
}

/// Wakes exactly the listener `reply_to` names.
fn notify(reply: &Notifier<ipc::Service>, reply_to: u128) {
    if reply_to == 0 {
        return;
    }
    reply.for_each_listener(|monofier, details| {
        if details.listener_id.value() == reply_to {
            if let Err(e) = monofier.notify() {
                debug!("cannot wake client listener: {e:?}");
            }
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
}

/// An engine result the service will not pass on.
fn check_output(out: &RegisterOutput) -> Result<(), Rejection> {
    if out.header.transform.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Rejection::new(StatusCode::Internal, "the engine returned a non-finite transform"))
    }
}

/// The engine's header with what only the server knows: the request, its times, the payload's length.
fn ok_header(request_id: u64, out: &RegisterOutput, queue_us: u64, service_us: u64) -> ResponseHeader {
    ResponseHeader {
        version: PROTOCOL_VERSION,
        status: StatusCode::Ok as u32,
        request_id,
        n_correspondences: u32::try_from(out.correspondences.len()).unwrap_or(u32::MAX),
        queue_us,
        service_us,
        timings_us: out.timings.as_array(),
        ..out.header
    }
}
