"""A connection to the cofinet registration service over iceoryx2 shared memory."""

from __future__ import annotations

import contextlib
import ctypes as C
import itertools
import os
import time
from dataclasses import dataclass, field

import iceoryx2 as iox
import numpy as np

from . import _wire as w
from .errors import (
    ClientError,
    Disconnected,
    InputError,
    ProtocolError,
    Rejected,
    ServiceNotRunning,
    Timeout,
)

SERVICE_PREFIX_ENV = "COFINET_SERVICE_PREFIX"
IOX2_PREFIX_ENV = "COFINET_IOX2_PREFIX"

# iceoryx2's own messages (e.g. "No config file was loaded"): errors only, unless $IOX2_LOG_LEVEL says
# otherwise.
iox.set_log_level_from_env_or(iox.LogLevel.Error)

# A dtype with the memory layout of `Correspondence`, for reading the response payload as one array.
CORRESPONDENCE_DTYPE = np.dtype([("src", "<u4"), ("tgt", "<u4"), ("confidence", "<f4")])


@dataclass
class Registration:
    """The service's answer to one registration."""

    #: (4, 4) float64: maps source into target, ``tgt = transform @ [src, 1]``.
    transform: np.ndarray
    #: Whether the engine trusts the transform; if not, treat the registration as failed.
    confident: bool
    #: The fraction of the correspondences that fed the estimator which agree with the transform.
    confidence: float
    #: Those correspondences (a count), the verified overlap (the fraction of the prepared source within the
    #: refinement distance of the target) and the RMS residual (metres).
    inliers: int
    overlap: float
    inlier_rmse: float
    #: (6, 6) float64 information matrix over (rotation x, y, z; translation x, y, z), the convention of
    #: Open3D's ``get_information_matrix_from_point_clouds``: what a pose-graph edge needs.
    information: np.ndarray
    #: Why not, when not confident.
    doubt: str | None
    #: Answered after the request's ``deadline`` (the engine had started in time and finished late).
    late: bool
    #: Learned and geometric correspondences both fed the estimator, and the candidate of the geometric ones
    #: alone ends at this pose (one of the confidence rule's checks).
    geometric_agrees: bool
    #: Which candidate the transform is: ``learned``, ``geometric``, ``both`` (the estimator's pose on those
    #: correspondences) or ``guess`` (the request's guess refined by ICP, only with ``guess=``).
    pose_source: str
    #: Size of the consistency clique the pose was fitted on (the clique estimator), else 0.
    clique: int
    #: Source and target points the service dropped for a non-finite coordinate.
    dropped: tuple
    #: Microseconds per engine stage (``pyramid`` ... ``ransac``, ``total``), plus ``queue`` and ``service``.
    timings: dict
    #: Structured array with fields ``src``, ``tgt`` (indices as sent) and ``confidence``; empty unless
    #: asked for with ``correspondences=True``.
    correspondences: np.ndarray = field(repr=False)
    request_id: int = 0


@dataclass
class Status:
    """What the service reports about itself."""

    ready: bool
    pid: int
    engine: str
    device: str
    weights: str
    queue_depth: int
    queue_capacity: int
    max_points: int
    uptime_s: float
    requests_ok: int
    requests_failed: int
    requests_busy: int


_IDENTITY = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def _points(name: str, a) -> np.ndarray:
    """`a` as a C-contiguous (N, 3) float32 array: no copy when it is one already."""
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (N, 3), not {a.shape}")
    if a.shape[0] == 0:
        raise InputError(f"{name} has no points")
    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise InputError(f"{name} must hold real numbers, not {a.dtype}")
    return np.ascontiguousarray(a, dtype=np.float32)


def _rigid(guess) -> np.ndarray:
    """`guess` as a (4, 4) float64 rigid transform, checked as the service checks it (protocol's
    `check_rigid`): finite, last row (0, 0, 0, 1), an orthonormal rotation block (within 1e-3), no
    reflection."""
    g = np.asarray(guess, dtype=np.float64)
    if g.shape != (4, 4):
        raise InputError(f"guess must be a (4, 4) matrix, not {g.shape}")
    if not np.isfinite(g).all():
        raise InputError("guess has a non-finite entry")
    if not (g[3] == [0.0, 0.0, 0.0, 1.0]).all():
        raise InputError(f"guess: the last row is {g[3].tolist()}, not [0, 0, 0, 1]")
    r = g[:3, :3]
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-3:
        raise InputError("guess: the rotation block is not orthonormal")
    if np.linalg.det(r) < 0:
        raise InputError("guess: the rotation block is a reflection (determinant -1)")
    return g


# How many times `Client.register` sends a request again whose channel closed while the service kept
# answering (as the Rust client's MAX_RESENDS).
MAX_RESENDS = 4


class _Connection:
    """Ports on the service's four iceoryx2 services, and their node. ``status_only``: no register client, so
    the connection needs none of the service's ``max_clients`` slots (it reserves a few status slots for
    probes)."""

    def __init__(self, names: dict, iox_prefix: str | None, initial_points: int, status_only: bool = False):
        config = iox.config.global_config()
        if iox_prefix:
            config.global_cfg.prefix = iox.FileName.new(iox_prefix)
        self.node = (
            iox.NodeBuilder.new()
            .config(config)
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )
        # A killed service leaves its resources behind; whoever comes first cleans them.
        self.node.try_cleanup_dead_nodes()

        def opened(what, build):
            try:
                return build(self.node.service_builder(iox.ServiceName.new(names[what])))
            except (iox.RequestResponseOpenError, iox.EventOpenError) as e:
                if "DoesNotExist" in repr(e) or "DoesNotExist" in str(e):
                    raise ServiceNotRunning(names["register"]) from None
                raise ClientError(f"opening {names[what]}: {e!r}") from e

        register = opened(
            "register",
            lambda b: (
                b.request_response(iox.Slice[C.c_float], iox.Slice[w.Correspondence])
                .request_header(w.RequestHeader)
                .response_header(w.ResponseHeader)
                .open()
            ),
        )
        status = opened("status", lambda b: b.request_response(w.StatusRequest, w.StatusReport).open())
        self.wake = opened("wake", lambda b: b.event().open()).notifier_builder().create()
        self.reply = opened("reply", lambda b: b.event().open()).listener_builder().create()
        try:
            self.register = None
            if not status_only:
                self.register = (
                    register.client_builder()
                    .initial_max_slice_len(max(1, initial_points) * 2 * 3)
                    .allocation_strategy(iox.AllocationStrategy.PowerOfTwo)
                    .create()
                )
            self.status = status.client_builder().create()
        except iox.ClientCreateError as e:
            raise ClientError(f"creating a client of {names['register']}: {e!r} (too many clients?)") from e
        #: The id the service notifies when it answers us, as the two halves of the u128.
        self.reply_to = w.split_u128(self.reply.id.value)

    def close(self) -> None:
        for port in (self.register, self.status, self.wake, self.reply):
            if port is not None:
                port.delete()


class Client:
    """A connection to the registration service.

    ``prefix`` is the service name prefix (default ``$COFINET_SERVICE_PREFIX`` or ``cofinet``),
    ``iox_prefix`` the iceoryx2 file prefix (default ``$COFINET_IOX2_PREFIX`` or iceoryx2's own), ``timeout``
    the longest wait for one answer in seconds. ``spin``: as the Rust client's ``ClientOptions::spin``, poll
    for the answer for up to this long plus twice the last round trip (at most four times this) before
    sleeping on the reply event, while the last round trip was shorter than four times this (fast answers
    skip a wake-up; a CPU model's answers do not spin); 0 always sleeps. Raises :class:`ServiceNotRunning` when no service serves the
    prefix. After a timeout or a lost service the next call reconnects, so a client survives a service
    restart. A client is not thread-safe: create one per thread.

    >>> import numpy as np, cofinet_client
    >>> with cofinet_client.Client() as c:                          # doctest: +SKIP
    ...     r = c.register(src, tgt, icp=True)
    ...     print(r.transform, r.confident)
    """

    def __init__(
        self,
        prefix: str | None = None,
        iox_prefix: str | None = None,
        timeout: float = 60.0,
        initial_points: int = 65_536,
        spin: float = 0.002,
        status_only: bool = False,
    ):
        self.prefix = prefix or os.environ.get(SERVICE_PREFIX_ENV) or "cofinet"
        self.timeout = float(timeout)
        self.spin = min(float(spin), self.timeout)
        self._last_round_trip: float | None = None
        self._names = {k: f"{self.prefix}/{k}/v{w.PROTOCOL_VERSION}" for k in ("register", "status", "wake", "reply")}
        self.service = self._names["register"]
        self._iox_prefix = iox_prefix or os.environ.get(IOX2_PREFIX_ENV)
        self._initial_points = initial_points
        self._status_only = status_only
        self._conn: _Connection | None = self._open()
        # Request ids: unique per process and client, readable in the service's logs.
        start = (os.getpid() << 32) | (time.time_ns() & 0xFFFF_FFFF)
        self._ids = itertools.count(start)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Releases the ports (also done when the client is garbage collected)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    @classmethod
    def probe(cls, prefix: str | None = None, iox_prefix: str | None = None, timeout: float = 10.0) -> Client:
        """A client for :meth:`status` alone: it holds none of the service's ``max_clients`` register slots,
        so a health check answers however many producers are connected (as ``cofinet-client status``)."""
        return cls(prefix=prefix, iox_prefix=iox_prefix, timeout=timeout, status_only=True)

    def _open(self) -> _Connection:
        return _Connection(self._names, self._iox_prefix, self._initial_points, self._status_only)

    def _connection(self) -> _Connection:
        if self._conn is None:
            self._conn = self._open()
        return self._conn

    def register(
        self,
        src,
        tgt,
        *,
        preset: str = "default",
        voxel_size: float | None = None,
        samples: int | None = None,
        matches: str = "default",
        estimator: str = "default",
        icp: bool | None = None,
        correspondences: bool = False,
        keep_invalid: bool = False,
        deadline: float | None = None,
        guess=None,
    ) -> Registration:
        """Registers ``src`` onto ``tgt``: (N, 3) and (M, 3) arrays in metres.

        Each array is copied once, straight into the request's shared memory (no copy before that when it
        is C-contiguous float32). Options as the CLI's: ``preset`` (``default``, ``indoor_light``,
        ``indoor_3dmatch``, ``outdoor_kitti``; a service answers only its own), ``voxel_size`` in metres, ``samples`` learned correspondences for the estimator,
        ``matches`` (``default``, ``learned``, ``geometric`` or ``both``), ``estimator`` (``default``,
        ``ransac`` or ``clique``), ``icp`` (None: the preset's choice), ``correspondences`` (return them),
        ``keep_invalid`` (answer InvalidInput on a non-finite point instead of dropping it), ``deadline`` in seconds, ``guess`` a (4, 4) prior transform.
        Raises :class:`Rejected` when the service refuses the request, :class:`Timeout`,
        :class:`Disconnected`, :class:`InputError` before sending anything.
        """
        if self._status_only:
            raise ClientError("this client is a status probe (Client.probe): use Client() to register")
        src = _points("src", src)
        tgt = _points("tgt", tgt)
        if preset not in w.PRESETS:
            raise InputError(f"unknown preset {preset!r}: one of {', '.join(w.PRESETS)}")
        if matches not in w.MATCH_SOURCES:
            raise InputError(f"unknown matches {matches!r}: one of {', '.join(w.MATCH_SOURCES)}")
        if estimator not in w.ESTIMATORS:
            raise InputError(f"unknown estimator {estimator!r}: one of {', '.join(w.ESTIMATORS)}")
        flags = 0
        if icp is True:
            flags |= w.FLAG_ICP
        elif icp is False:
            flags |= w.FLAG_NO_ICP
        if correspondences:
            flags |= w.FLAG_CORRESPONDENCES
        if keep_invalid:
            flags |= w.FLAG_KEEP_INVALID
        if voxel_size is not None:
            with np.errstate(over="ignore"):
                v32 = np.float32(voxel_size)  # as sent: beyond f32 is inf, below its range 0
            if not (np.isfinite(v32) and v32 > 0):
                raise InputError(f"voxel_size {voxel_size} must be a positive number of metres")
        integral = isinstance(samples, (int, np.integer)) and not isinstance(samples, (bool, np.bool_))
        if samples is not None and not (integral and 0 < samples < 2**32):
            raise InputError(f"samples {samples!r} must be a positive integer")
        if deadline is not None and not (np.isfinite(deadline) and 0 < deadline < 2**32 / 1000):
            raise InputError(f"deadline {deadline!r} must be a positive number of seconds")
        for name, cloud in (("src", src), ("tgt", tgt)):
            if len(cloud) >= 2**32:
                raise InputError(f"{name} has {len(cloud)} points, more than a request can carry")
        if guess is not None:
            guess = _rigid(guess)
            flags |= w.FLAG_GUESS

        options = (flags, preset, voxel_size, samples, matches, estimator, deadline, guess)
        # A channel that closes while the service still answers was closed by a request of a client that
        # left from this port's slot (iceoryx2 issue #1905): sent again on the same port, whose next request
        # number no longer collides, as the Rust client does.
        for sent in range(MAX_RESENDS + 1):
            try:
                return self._register_once(src, tgt, options)
            except Disconnected:
                if sent == MAX_RESENDS or not self._answers_within(1.0):
                    self._conn = None
                    raise
        raise AssertionError("unreachable: the last send returns or raises")

    def _answers_within(self, limit: float) -> bool:
        """Whether the service answers a status query within `limit` seconds (at most the timeout)."""
        timeout, self.timeout = self.timeout, min(self.timeout, limit)
        try:
            self.status()
            return True
        except ClientError:
            return False
        finally:
            self.timeout = timeout

    def _register_once(self, src, tgt, options) -> Registration:
        """One send of :meth:`register` and its answer; a closed channel raises Disconnected with the
        connection kept."""
        flags, preset, voxel_size, samples, matches, estimator, deadline, guess = options
        conn = self._connection()
        floats = 3 * (len(src) + len(tgt))
        try:
            request = conn.register.loan_slice_uninit(floats)
        except iox.LoanError as e:
            raise ClientError(f"loaning {floats * 4} bytes of shared memory for the request: {e!r}") from e
        h = request.user_header().contents
        request_id = next(self._ids) & 0xFFFF_FFFF_FFFF_FFFF
        h.version = w.PROTOCOL_VERSION
        h.flags = flags
        h.request_id = request_id
        h.reply_to_lo, h.reply_to_hi = conn.reply_to
        h.n_src, h.n_tgt = len(src), len(tgt)
        h.preset = w.PRESETS[preset]
        h.voxel_size = voxel_size or 0.0
        h.samples = samples or 0
        h.matches = w.MATCH_SOURCES[matches]
        h.estimator = w.ESTIMATORS[estimator]
        h.deadline_ms = 0 if deadline is None else min(2**32 - 1, max(1, int(deadline * 1000)))
        h.guess[:] = _IDENTITY if guess is None else guess.ravel().tolist()
        payload = request.payload().data_ptr
        C.memmove(payload, src.ctypes.data, src.nbytes)
        C.memmove(payload + src.nbytes, tgt.ctypes.data, tgt.nbytes)
        pending = self._send(request.assume_init().send, conn)
        return _decode(request_id, self._wait(conn, pending, self.service, timed=True, request_id=request_id))

    def status(self) -> Status:
        """The service's status (liveness: any answer; readiness: ``ready``)."""
        conn = self._connection()
        q = w.StatusRequest(version=w.PROTOCOL_VERSION)
        q.reply_to_lo, q.reply_to_hi = conn.reply_to
        pending = self._send(lambda: conn.status.send_copy(q), conn)
        # The response owns the memory its payload's fields are read from: kept until they are copied out.
        response = self._wait(conn, pending, self._names["status"], timed=False)
        r = response.payload().contents
        status = Status(
            ready=bool(r.ready),
            pid=r.pid,
            engine=w._text(r.engine),
            device=w._text(r.device),
            weights=w._text(r.weights),
            queue_depth=r.queue_depth,
            queue_capacity=r.queue_capacity,
            max_points=r.max_points,
            uptime_s=r.uptime_s,
            requests_ok=r.requests_ok,
            requests_failed=r.requests_failed,
            requests_busy=r.requests_busy,
        )
        del r, response
        return status

    def _send(self, send, conn: _Connection):
        """Sends (`send()`) and wakes the service; a failed send drops the connection."""
        try:
            pending = send()
        except iox.LoanError as e:
            raise ClientError(f"loaning shared memory for the request: {e!r}") from e
        except (iox.RequestSendError, iox.SendError) as e:
            self._conn = None
            raise ClientError(f"sending the request to {self.service}: {e!r}") from e
        # As the Rust client: the request is sent; a failed wake-up is not reported as a failed send.
        with contextlib.suppress(iox.NotifierNotifyError):
            conn.wake.notify()
        return pending

    def _wait(self, conn: _Connection, pending, service: str, timed: bool, request_id: int | None = None):
        """The first response to `pending`: polled within the spin window, then sleeping on the reply event
        between polls. On a timeout or a closed channel the connection is dropped (the next call reconnects),
        except a registration's on a closed channel, which `register` may send again on.
        `service` names the service in errors; `timed`: the round trip sets the next spin window (the
        registrations' do, the status queries' do not); with `request_id`, answers to other requests are
        dropped."""
        sent = time.monotonic()
        deadline = sent + self.timeout
        last, spin = self._last_round_trip, self.spin
        if last is None:
            window = spin
        elif last < 4 * spin:
            window = min(spin + 2 * last, 4 * spin)
        else:
            window = 0.0
        while True:
            # Read before the receive: an answer sent before the server let the request go is then
            # already in the queue that receive reads.
            connected = pending.is_connected
            try:
                response = pending.receive()
            except iox.ReceiveError as e:
                self._conn = None
                raise ClientError(f"receiving the answer of {service}: {e!r}") from e
            if response is not None and request_id is not None and _foreign(response, request_id):
                # Meant for an earlier client of this port's slot (one that left with a request in
                # flight): not ours, dropped; ours follows on the same channel.
                del response
                continue
            if response is not None:
                if timed:
                    self._last_round_trip = time.monotonic() - sent
                return response
            now = time.monotonic()
            if now - sent < window:
                os.sched_yield()  # the core goes to the service when it needs it
                continue
            if not connected:
                if request_id is None:
                    self._conn = None  # released with the last reference to its pending request
                # A registration's connection is kept: `register` asks whether the service is still
                # there and sends again on the same port if it is.
                raise Disconnected(service)
            if now >= deadline:
                self._conn = None
                raise Timeout(service, self.timeout)
            # Interrupted (a signal): poll again.
            with contextlib.suppress(iox.ListenerWaitError):
                conn.reply.timed_wait(iox.Duration.from_secs_f64(min(deadline - now, 0.1)))


def _foreign(response, request_id: int) -> bool:
    """A registration answer of this protocol version that answers another request."""
    h = response.user_header().contents
    return h.version == w.PROTOCOL_VERSION and h.request_id != request_id


def _decode(request_id: int, response) -> Registration:
    h = response.user_header().contents
    if h.version != w.PROTOCOL_VERSION:
        raise ProtocolError(f"service speaks protocol version {h.version}, this client {w.PROTOCOL_VERSION}")
    if h.request_id != request_id:
        raise ProtocolError(f"answer to request {h.request_id} while waiting for {request_id}")
    if h.status != 0:
        if h.status not in w.STATUS:
            raise ProtocolError(f"unknown status code {h.status}")
        code, meaning = w.STATUS[h.status]
        raise Rejected(code, w._text(h.message) or meaning, request_id)
    # The element count from iceoryx2's own response header: the Python package's `payload()` slice of a
    # response counts bytes, not elements.
    n = response.header.number_of_elements
    if n != h.n_correspondences:
        raise ProtocolError(f"{h.n_correspondences} correspondences announced, {n} sent")
    if n:
        raw = (C.c_uint8 * (n * CORRESPONDENCE_DTYPE.itemsize)).from_address(response.payload_ptr)
        corr = np.frombuffer(raw, dtype=CORRESPONDENCE_DTYPE).copy()
    else:
        corr = np.zeros(0, dtype=CORRESPONDENCE_DTYPE)
    confident = bool(h.flags & w.FLAG_CONFIDENT)
    message = w._text(h.message)
    timings = {name: getattr(h.timings, name) for name in w.STAGE_NAMES}
    timings["queue"] = h.queue_us
    timings["service"] = h.service_us
    return Registration(
        transform=np.array(h.transform[:], dtype=np.float64).reshape(4, 4),
        confident=confident,
        late=bool(h.flags & w.FLAG_LATE),
        geometric_agrees=bool(h.flags & w.FLAG_GEOMETRIC_AGREES),
        confidence=h.confidence,
        inliers=h.inliers,
        overlap=h.overlap,
        inlier_rmse=h.inlier_rmse,
        information=np.array(h.information[:], dtype=np.float64).reshape(6, 6),
        doubt=message if (not confident and message) else None,
        pose_source=w.POSE_SOURCES.get(h.pose_source, f"unknown ({h.pose_source})"),
        clique=h.clique,
        dropped=(h.dropped[0], h.dropped[1]),
        timings=timings,
        correspondences=corr,
        request_id=request_id,
    )
