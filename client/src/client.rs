//! The client.

use crate::connection::{Connection, Ports};
use crate::error::ipc;
use crate::{ClientError, ClientOptions, PointWriter, Registration, ServiceStatus};
use cofinet_protocol::{
    Correspondence, FLOATS_PER_POINT, PROTOCOL_VERSION, RegisterOptions, RequestHeader, ResponseHeader, ServiceNames,
    StatusCode, StatusRequest,
};
use std::time::{Duration, Instant};

/// How many times [`Client::register`] sends a request again whose channel closed while the service kept
/// answering. Each of those closes is a request of a client that left, dropped by the service (one per
/// such request in this port's slot); a client's share of the queue bounds how many it left.
pub const MAX_RESENDS: u32 = 4;

/// A connection to the registration service.
///
/// Every call waits at most [`ClientOptions::timeout`]. After a timeout or a lost service the next call
/// reconnects, so a client survives a service restart. A `Client` is not `Send` (iceoryx2 ports are
/// single-threaded): create one per thread.
///
/// ```no_run
/// use cofinet_ipc_client::{Client, ClientOptions, RegisterOptions};
/// let mut client = Client::connect(ClientOptions::default())?;
/// let src = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let tgt = src.clone();
/// let r = client.register(&src, &tgt, &RegisterOptions::default())?;
/// println!("{:?}", r.transform);
/// # Ok::<(), cofinet_ipc_client::ClientError>(())
/// ```
pub struct Client {
    names: ServiceNames,
    options: ClientOptions,
    conn: Option<Connection>,
    next_request_id: u64,
    /// The last round trip (send to answer), for the adaptive spin of [`ClientOptions::spin`].
    last_round_trip: Option<Duration>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("service", &self.names.register)
            .field("connected", &self.conn.is_some())
            .finish()
    }
}

impl Client {
    /// Connects; [`ClientError::NotRunning`] when no service serves the prefix.
    pub fn connect(options: ClientOptions) -> Result<Self, ClientError> {
        let names = ServiceNames::resolve(options.prefix.as_deref());
        let conn = Connection::open(&names, &options, Ports::Register)?;
        // Request ids: unique per process and client, readable in the service's logs.
        let next_request_id = (u64::from(std::process::id()) << 32) | u64::from(rand_start());
        Ok(Self { names, options, conn: Some(conn), next_request_id, last_round_trip: None })
    }

    /// A client for status queries alone ([`Client::status`]): it holds none of the service's
    /// `max_clients` register slots, so a health probe answers however many producers are connected. A
    /// registration through it first reconnects with every port.
    pub fn probe(options: ClientOptions) -> Result<Self, ClientError> {
        let names = ServiceNames::resolve(options.prefix.as_deref());
        let conn = Connection::open(&names, &options, Ports::StatusOnly)?;
        let next_request_id = (u64::from(std::process::id()) << 32) | u64::from(rand_start());
        Ok(Self { names, options, conn: Some(conn), next_request_id, last_round_trip: None })
    }

    /// The service names this client talks to.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// Registers `src` onto `tgt` (copies both into shared memory: one memcpy each).
    ///
    /// A request whose channel closes while the service still answers status queries is sent again on
    /// the same port (see [`MAX_RESENDS`]).
    pub fn register(
        &mut self,
        src: &[[f32; 3]],
        tgt: &[[f32; 3]],
        options: &RegisterOptions,
    ) -> Result<Registration, ClientError> {
        self.register_with(src.len(), tgt.len(), options, |w| {
            w.extend_from_slice(src);
            w.extend_from_slice(tgt);
        })
    }

    /// Runs `send` (one request, its answer awaited) and sends it again, on the same port, while its
    /// channel closes under a service that still answers.
    ///
    /// iceoryx2 0.10 keys a request's channel by the client port's slot, a channel number and a request
    /// number that every port starts from 0, with no generation (upstream issue #1905). A port that takes
    /// over the slot of a client that left with requests in flight gets the numbers of that client's
    /// first requests, and when the service drops one of those the channel of ours with the same numbers
    /// reads as closed: the service then skips our request as one whose client left. The port's next
    /// request has the next number, so a request sent again on the same port no longer collides (a
    /// fresh connection could land in another such slot and collide again).
    fn resend_while_closed(
        &mut self,
        mut send: impl FnMut(&mut Self) -> Result<Registration, ClientError>,
    ) -> Result<Registration, ClientError> {
        let mut closed = 0;
        loop {
            match send(self) {
                Err(ClientError::Disconnected { service }) => {
                    if !self.answers_within(Duration::from_secs(1)) {
                        return Err(self.broken(ClientError::Disconnected { service }));
                    }
                    closed += 1;
                    if closed > MAX_RESENDS {
                        return Err(self.broken(ClientError::ChannelClosed { service, times: closed }));
                    }
                }
                other => return other,
            }
        }
    }

    /// Whether the service answers a status query within `limit` (at most the client's timeout).
    fn answers_within(&mut self, limit: Duration) -> bool {
        let timeout = self.options.timeout;
        self.options.timeout = timeout.min(limit);
        let alive = self.status().is_ok();
        self.options.timeout = timeout;
        alive
    }

    /// Zero-copy registration without zeroing: `fill` writes exactly `n_src` source points, then `n_tgt`
    /// target points through a [`PointWriter`] straight into the loaned request buffer. Nothing is sent
    /// (and [`ClientError::Input`] returned) if it wrote a different number. `fill` runs once more for each
    /// time the request is sent again (see [`Client::register`]).
    pub fn register_with(
        &mut self,
        n_src: usize,
        n_tgt: usize,
        options: &RegisterOptions,
        mut fill: impl FnMut(&mut PointWriter<'_>),
    ) -> Result<Registration, ClientError> {
        self.resend_while_closed(|c| c.send_filled(n_src, n_tgt, options, &mut fill))
    }

    /// One send of [`Client::register_with`] and its answer.
    fn send_filled(
        &mut self,
        n_src: usize,
        n_tgt: usize,
        options: &RegisterOptions,
        fill: &mut impl FnMut(&mut PointWriter<'_>),
    ) -> Result<Registration, ClientError> {
        let header = self.header(n_src, n_tgt, options)?;
        let conn = self.connection()?;
        let floats = n_src.saturating_add(n_tgt).saturating_mul(FLOATS_PER_POINT);
        let mut request = conn.register()?.loan_slice_uninit(floats).map_err(ipc("loaning the request"))?;
        *request.user_header_mut() = header;
        let mut writer = PointWriter::new(request.payload_mut());
        fill(&mut writer);
        if !writer.is_full() {
            let wrote = writer.written();
            return Err(ClientError::Input(format!(
                "the fill wrote {wrote} points, the request has room for {} + {}",
                n_src, n_tgt
            )));
        }
        // SAFETY: the writer wrote every float of the payload (checked just above).
        let request = unsafe { request.assume_init() };
        let pending = request.send().map_err(|e| self.broken(ipc("sending the request")(e)))?;
        self.wait_registration(header.request_id, pending)
    }

    /// Zero-copy registration: `coordinate(i)` is called once for every float `i` in order (source points
    /// first, `x y z` each, then the target points) and writes straight into the loaned request buffer
    /// (from the start again if the request is sent again, see [`Client::register`]).
    ///
    /// ```no_run
    /// # let mut client = cofinet_ipc_client::Client::connect(Default::default())?;
    /// // A producer that computes its points writes them into shared memory directly.
    /// let r = client.register_from_fn(1000, 1000, &Default::default(), |i| (i % 97) as f32 * 0.01)?;
    /// # Ok::<(), cofinet_ipc_client::ClientError>(())
    /// ```
    pub fn register_from_fn(
        &mut self,
        n_src: usize,
        n_tgt: usize,
        options: &RegisterOptions,
        coordinate: impl FnMut(usize) -> f32,
    ) -> Result<Registration, ClientError> {
        let mut coordinate = coordinate;
        self.register_with(n_src, n_tgt, options, |w| {
            for i in 0..n_src.saturating_add(n_tgt) {
                let f = 3 * i;
                w.push([coordinate(f), coordinate(f + 1), coordinate(f + 2)]);
            }
        })
    }

    /// Zero-copy registration with slices: `fill(src, tgt)` writes the points into the loaned request
    /// buffer (zero-initialised); it runs once more for each time the request is sent again (see
    /// [`Client::register`]).
    pub fn register_in_place(
        &mut self,
        n_src: usize,
        n_tgt: usize,
        options: &RegisterOptions,
        mut fill: impl FnMut(&mut [[f32; 3]], &mut [[f32; 3]]),
    ) -> Result<Registration, ClientError> {
        self.resend_while_closed(|c| {
            let header = c.header(n_src, n_tgt, options)?;
            let conn = c.connection()?;
            let mut request =
                conn.register()?.loan_slice((n_src + n_tgt) * FLOATS_PER_POINT).map_err(ipc("loaning the request"))?;
            *request.user_header_mut() = header;
            let (points, _) = request.payload_mut().as_chunks_mut::<FLOATS_PER_POINT>();
            let (src, tgt) = points.split_at_mut(n_src);
            fill(src, tgt);
            let pending = request.send().map_err(|e| c.broken(ipc("sending the request")(e)))?;
            c.wait_registration(header.request_id, pending)
        })
    }

    /// Sends `header` as given (only `reply_to` is set) with `payload`: for tests and tools that need to
    /// send what [`Client::register`] would refuse to build (wrong counts, another version).
    #[doc(hidden)]
    pub fn register_raw(&mut self, mut header: RequestHeader, payload: &[f32]) -> Result<Registration, ClientError> {
        // Sent again as given, as `register` does, when its channel closes under a live service.
        self.resend_while_closed(|c| {
            header.reply_to = c.connection()?.reply_to();
            c.send_and_wait(header, payload.len(), |i| payload[i])
        })
    }

    /// Asks the service for its status (liveness: any answer; readiness: [`ServiceStatus::ready`]).
    pub fn status(&mut self) -> Result<ServiceStatus, ClientError> {
        let timeout = self.options.timeout;
        let service = self.names.status.clone();
        let sent = {
            let conn = self.any_connection()?;
            conn.status.send_copy(StatusRequest::new(conn.reply_to())).inspect(|_| {
                let _ = conn.wake.notify();
            })
        };
        let pending = sent.map_err(|e| self.broken(ipc("sending the status query")(e)))?;
        let deadline = Instant::now() + timeout;
        loop {
            // The connection state is read before the receive: an answer sent before the server let the
            // query go is then already in the queue that receive reads.
            let connected = pending.is_connected();
            match pending.receive() {
                Ok(Some(r)) => return Ok(ServiceStatus::from(r.payload())),
                Ok(None) => {}
                Err(e) => return Err(self.broken(ipc("receiving the status")(e))),
            }
            if !connected {
                return Err(self.broken(ClientError::Disconnected { service }));
            }
            if !self.nap(deadline) {
                return Err(self.broken(ClientError::Timeout { service, after: timeout }));
            }
        }
    }

    fn header(&mut self, n_src: usize, n_tgt: usize, options: &RegisterOptions) -> Result<RequestHeader, ClientError> {
        let count = |n: usize, what| u32::try_from(n).map_err(|_| ClientError::Input(format!("{n} {what} points")));
        let mut h = RequestHeader::new(self.next_request_id, count(n_src, "src")?, count(n_tgt, "tgt")?);
        self.next_request_id = self.next_request_id.wrapping_add(1);
        options.encode(&mut h);
        h.reply_to = self.connection()?.reply_to();
        Ok(h)
    }

    fn send_and_wait(
        &mut self,
        header: RequestHeader,
        len: usize,
        coordinate: impl FnMut(usize) -> f32,
    ) -> Result<Registration, ClientError> {
        let conn = self.connection()?;
        let mut request = conn.register()?.loan_slice_uninit(len).map_err(ipc("loaning the request"))?;
        *request.user_header_mut() = header;
        let request = request.write_from_fn(coordinate);
        let pending = request.send().map_err(|e| self.broken(ipc("sending the request")(e)))?;
        self.wait_registration(header.request_id, pending)
    }

    fn wait_registration(
        &mut self,
        request_id: u64,
        pending: iceoryx2::pending_response::PendingResponse<
            iceoryx2::prelude::ipc::Service,
            [f32],
            RequestHeader,
            [Correspondence],
            ResponseHeader,
        >,
    ) -> Result<Registration, ClientError> {
        let timeout = self.options.timeout;
        let service = self.names.register.clone();
        if let Some(c) = &self.conn {
            let _ = c.wake.notify();
        }
        let sent = Instant::now();
        let deadline = sent + timeout;
        // Poll without sleeping while the answer may come soon: when the last one came within a few spin
        // windows (a margin, so that one slower answer does not end spinning for good), for `spin` plus
        // twice that last round trip (at most four windows), so that an answer a little slower than the
        // last still finds the client awake.
        let spin = self.options.spin.min(timeout);
        let window = match self.last_round_trip {
            None => spin,
            Some(r) if r < 4 * spin => (spin + 2 * r).min(4 * spin),
            Some(_) => Duration::ZERO,
        };
        loop {
            // Read before the receive, as in `status`: no answer can slip in between the two.
            let connected = pending.is_connected();
            match pending.receive() {
                // An answer meant for an earlier client of this port's slot (one that left with a
                // request in flight): not ours, dropped; ours follows on the same channel.
                Ok(Some(r))
                    if r.user_header().version == PROTOCOL_VERSION && r.user_header().request_id != request_id =>
                {
                    continue;
                }
                Ok(Some(r)) => {
                    self.last_round_trip = Some(sent.elapsed());
                    return decode(request_id, r.user_header(), r.payload());
                }
                Ok(None) => {}
                Err(e) => return Err(self.broken(ipc("receiving the response")(e))),
            }
            if sent.elapsed() < window {
                std::thread::yield_now();
                continue;
            }
            if !connected {
                // Kept connected: the caller asks whether the service is still there and, if it is, sends
                // again on this port (`resend_while_closed`).
                return Err(ClientError::Disconnected { service });
            }
            if !self.nap(deadline) {
                return Err(self.broken(ClientError::Timeout { service, after: timeout }));
            }
        }
    }

    /// Sleeps on the reply listener until notified, for at most 100 ms and never past `deadline`; false
    /// when the deadline has passed.
    fn nap(&self, deadline: Instant) -> bool {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return false;
        }
        if let Some(c) = &self.conn {
            let _ = c.reply.timed_wait(|_| {}, left.min(Duration::from_millis(100)));
        }
        true
    }

    /// The connection as it is, or a status-only one when there is none.
    fn any_connection(&mut self) -> Result<&Connection, ClientError> {
        if self.conn.is_none() {
            self.conn = Some(Connection::open(&self.names, &self.options, Ports::StatusOnly)?);
        }
        self.conn.as_ref().ok_or_else(|| ClientError::NotRunning { service: self.names.register.clone() })
    }

    /// The connection, opened with every port when there is none or only a status one.
    fn connection(&mut self) -> Result<&Connection, ClientError> {
        if self.conn.as_ref().is_none_or(|c| c.register.is_none()) {
            self.conn = None;
            self.conn = Some(Connection::open(&self.names, &self.options, Ports::Register)?);
        }
        self.conn.as_ref().ok_or_else(|| ClientError::NotRunning { service: self.names.register.clone() })
    }

    /// Drops the connection (the next call reconnects) and passes `e` on.
    fn broken(&mut self, e: ClientError) -> ClientError {
        self.conn = None;
        e
    }
}

fn decode(request_id: u64, h: &ResponseHeader, payload: &[Correspondence]) -> Result<Registration, ClientError> {
    if h.version != PROTOCOL_VERSION {
        return Err(ClientError::Protocol(format!(
            "service speaks protocol version {}, this client {PROTOCOL_VERSION}",
            h.version
        )));
    }
    if h.request_id != request_id {
        return Err(ClientError::Protocol(format!(
            "answer to request {} while waiting for {request_id}",
            h.request_id
        )));
    }
    match h.status_code() {
        Some(StatusCode::Ok) => {
            if h.n_correspondences as usize != payload.len() {
                return Err(ClientError::Protocol(format!(
                    "{} correspondences announced, {} sent",
                    h.n_correspondences,
                    payload.len()
                )));
            }
            Ok(Registration::from_wire(h, payload))
        }
        Some(code) => {
            let message = match h.message.as_str() {
                "" => code.message().to_owned(),
                m => m.to_owned(),
            };
            Err(ClientError::Rejected { code, message, request_id })
        }
        None => Err(ClientError::Protocol(format!("unknown status code {}", h.status))),
    }
}

/// A per-client start for request ids (time-based; uniqueness within a process comes from the pid half).
fn rand_start() -> u32 {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    t.subsec_nanos() ^ (t.as_secs() as u32).rotate_left(16)
}
