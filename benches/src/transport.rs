//! `transport`: round trips through the service's protocol with the model replaced by the echo engine,
//! iceoryx2 (the server loop in a child process) against a Unix socket with the same framing (echo server
//! in a child process), in a random order each round, isolated and back-to-back, in the same run; with
//! `--python`, the Python client (python/, on iceoryx2's own Python package) as one more path.

use crate::child::{Namespace, Proc};
use crate::error::{BenchError, client, io};
use crate::latency::Percentiles;
use crate::report::Report;
use crate::table::Table;
use crate::uds::UdsClient;
use cofinet_ipc_client::{Client, RegisterOptions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

/// (label, points in both clouds together): 12 bytes per point.
const PAYLOADS: [(&str, usize); 4] =
    [("1 KB", 85), ("64 KB", 5_461), ("600 KB", 51_200), ("2.4 MB (2 x 100k points)", 200_000)];

/// Round trips per payload (full run, --quick).
fn reps(points: usize, quick: bool) -> usize {
    let full = if points >= 100_000 {
        300
    } else if points >= 50_000 {
        1000
    } else {
        3000
    };
    if quick { full / 5 } else { full }
}

/// Samples of one transport at one payload, microseconds.
#[derive(Default)]
struct Samples {
    rtt: Vec<f64>,
    server: Vec<f64>,
    echo: Vec<f64>,
    /// Round trip less the server's time and less the client's own writing of the points (in place).
    transport: Vec<f64>,
}

impl Samples {
    fn add(&mut self, rtt: Duration, server_us: u64, echo_us: u64, fill: Duration) {
        let us = |d: Duration| d.as_secs_f64() * 1e6;
        self.rtt.push(us(rtt));
        self.server.push(server_us as f64);
        self.echo.push(echo_us as f64);
        self.transport.push(us(rtt) - server_us as f64 - us(fill));
    }
}

fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(0.0..3.0)]).collect()
}

/// The Python client in a child process (benches/python/transport_peer.py): it times its own
/// `register()` calls, so the pipe to it is outside the measurement.
struct PythonPeer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    clouds: [std::path::PathBuf; 2],
}

impl PythonPeer {
    fn start(python: &Path, ns: &Namespace) -> Result<Self, BenchError> {
        let mut child = Command::new(python)
            .args(["-c", include_str!("../python/transport_peer.py")])
            .env("COFINET_SERVICE_PREFIX", &ns.prefix)
            .env("COFINET_IOX2_PREFIX", &ns.iox_prefix)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(io(format!("starting {}", python.display())))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            return Err(BenchError::Child("the Python peer has no pipes".into()));
        };
        let tmp = std::env::temp_dir();
        let clouds = ["src", "tgt"].map(|c| tmp.join(format!("cofinet-bench-{}-{c}.f32", ns.iox_prefix)));
        Ok(Self { child, stdin, stdout: BufReader::new(stdout), clouds })
    }

    /// One command, one answer line.
    fn ask(&mut self, command: &str) -> Result<String, BenchError> {
        let gone = |e: std::io::Error| BenchError::Child(format!("the Python peer: {e}"));
        writeln!(self.stdin, "{command}").map_err(gone)?;
        let mut line = String::new();
        if self.stdout.read_line(&mut line).map_err(gone)? == 0 {
            return Err(BenchError::Child("the Python peer exited (see its traceback above)".into()));
        }
        Ok(line)
    }

    /// The clouds of the next requests.
    fn load(&mut self, src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<(), BenchError> {
        for (path, cloud) in self.clouds.iter().zip([src, tgt]) {
            let bytes: Vec<u8> = cloud.as_flattened().iter().flat_map(|v| v.to_le_bytes()).collect();
            std::fs::write(path, bytes).map_err(io(format!("writing {}", path.display())))?;
        }
        let command = format!("load {} {}", self.clouds[0].display(), self.clouds[1].display());
        match self.ask(&command)?.trim() {
            "ok" => Ok(()),
            other => Err(BenchError::Child(format!("the Python peer answered {other:?} to load"))),
        }
    }

    /// One register(): the round trip it measured, the server and engine microseconds, the translation.
    fn register(&mut self) -> Result<(Duration, u64, u64, [f64; 3]), BenchError> {
        let line = self.ask("go")?;
        let bad = || BenchError::Child(format!("the Python peer answered {line:?}"));
        let v: Vec<f64> = line.split_whitespace().map(str::parse).collect::<Result<_, _>>().map_err(|_| bad())?;
        let [rtt, server, engine, x, y, z] = v[..] else { return Err(bad()) };
        Ok((Duration::from_secs_f64(rtt / 1e6), server as u64, engine as u64, [x, y, z]))
    }
}

impl Drop for PythonPeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        for cloud in &self.clouds {
            let _ = std::fs::remove_file(cloud);
        }
    }
}

/// The transports, each alive for the whole run.
struct Paths {
    iox: Client,
    uds: UdsClient,
    python: Option<PythonPeer>,
    socket: std::path::PathBuf,
    _service: Proc,
    _uds_server: Proc,
}

impl Drop for Paths {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.socket);
    }
}

fn start(ns: &Namespace, python: Option<&Path>) -> Result<Paths, BenchError> {
    let args: Vec<String> =
        ["--engine", "echo", "--queue-depth", "16", "--idle-timeout", "600"].map(String::from).to_vec();
    let service = ns.start_service(&args, Duration::from_secs(30))?;
    let socket = std::env::temp_dir().join(format!("cofinet-bench-{}.sock", ns.iox_prefix));
    let uds_args = vec!["uds-echo".to_string(), "--socket".into(), socket.display().to_string()];
    let child = ns.command(&uds_args)?.stdout(Stdio::null()).spawn().map_err(io("starting the uds-echo child"))?;
    let uds_server = Proc::new(child, "uds-echo");
    let uds = UdsClient::connect(&socket, Duration::from_secs(10))?;
    let iox = Client::connect(ns.client_options(Duration::from_secs(10), 200_000))
        .map_err(client("connecting to the echo service"))?;
    let python = python.map(|p| PythonPeer::start(p, ns)).transpose()?;
    Ok(Paths { iox, uds, python, socket, _service: service, _uds_server: uds_server })
}

/// How long `f` takes.
fn elapsed<T>(f: impl FnOnce() -> T) -> Duration {
    let t = Instant::now();
    let _ = f();
    t.elapsed()
}

/// The machine's own stalls, with no IPC and no other work, while this thread spins (the caller pauses
/// first, so that the service's polling has ended and the other core is idle), microseconds:
/// the longest gap between two consecutive clock reads within `window`, and how late the spinning thread
/// noticed the moment `at` (< `window`): the delay a poller such as the client meets when its answer
/// comes at a random moment.
fn stalls(window: Duration, at: Duration) -> [f64; 2] {
    let start = Instant::now();
    let (mut last, mut longest, mut late) = (start, Duration::ZERO, None);
    while last - start < window {
        let now = Instant::now();
        longest = longest.max(now - last);
        if late.is_none() && now - start >= at {
            late = Some(now - start - at);
        }
        last = now;
    }
    [longest, late.unwrap_or_default()].map(|d| d.as_secs_f64() * 1e6)
}

/// How a request meets the service: after a pause long enough for the service's polling to end (it has to
/// be woken), or right after the previous answer (it is still polling).
const PACES: [&str; 2] = ["isolated", "back-to-back"];

/// Pause before an isolated request: past the service's polling (spin_us 1000 by default).
const PAUSE: Duration = Duration::from_millis(2);

/// One request on path `k` (0 copy, 1 in place, 2 register_with, 3 socket, 4 Python); returns its
/// answer's translation and records the sample.
fn request(
    p: &mut Paths,
    k: usize,
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    s: &mut Samples,
) -> Result<[f64; 3], BenchError> {
    let opts = RegisterOptions::default();
    // The in-place paths: the client's own writing of the points is timed apart (`filled`).
    let mut filled = Duration::ZERO;
    if k == 4 {
        let peer = p.python.as_mut().ok_or_else(|| BenchError::Child("no Python peer".into()))?;
        let (rtt, service_us, engine_us, translation) = peer.register()?;
        s.add(rtt, service_us, engine_us, Duration::ZERO);
        return Ok(translation);
    }
    let t = Instant::now();
    let (service_us, engine_us, translation) = match k {
        0 => {
            let r = p.iox.register(src, tgt, &opts).map_err(client("iceoryx2 round trip"))?;
            (r.service_us, r.timings.total, [0, 1, 2].map(|i| r.transform[i][3]))
        }
        1 => {
            let fill = |a: &mut [[f32; 3]], b: &mut [[f32; 3]]| {
                filled = elapsed(|| (a.copy_from_slice(src), b.copy_from_slice(tgt)))
            };
            let r = p
                .iox
                .register_in_place(src.len(), tgt.len(), &opts, fill)
                .map_err(client("iceoryx2 in-place round trip"))?;
            (r.service_us, r.timings.total, [0, 1, 2].map(|i| r.transform[i][3]))
        }
        2 => {
            let fill = |w: &mut cofinet_ipc_client::PointWriter<'_>| {
                filled = elapsed(|| (w.extend_from_slice(src), w.extend_from_slice(tgt)))
            };
            let r = p
                .iox
                .register_with(src.len(), tgt.len(), &opts, fill)
                .map_err(client("iceoryx2 register_with round trip"))?;
            (r.service_us, r.timings.total, [0, 1, 2].map(|i| r.transform[i][3]))
        }
        _ => {
            let r = p.uds.register(src, tgt)?;
            (r.service_us, r.total_us, r.translation)
        }
    };
    s.add(t.elapsed(), service_us, engine_us, filled);
    Ok(translation)
}

/// One round on one pair: the paths in an order drawn from `rng`, each once isolated and once
/// back-to-back; checks that all computed the same answer. `stall` gets the machine's [`stalls`] over a
/// window as long as this round's isolated register_with round trip, at a moment drawn within it.
fn round(
    p: &mut Paths,
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    s: &mut [[Samples; 2]],
    stall: &mut Vec<[f64; 2]>,
    rng: &mut ChaCha8Rng,
) -> Result<(), BenchError> {
    let mut order: Vec<usize> = (0..s.len()).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let mut answers = vec![[0.0f64; 3]; s.len()];
    for k in order {
        std::thread::sleep(PAUSE);
        answers[k] = request(p, k, src, tgt, &mut s[k][0])?;
        let again = request(p, k, src, tgt, &mut s[k][1])?;
        if again != answers[k] {
            return Err(BenchError::Child(format!("path {k} answered the same request differently")));
        }
    }
    // After a pause and 0.2 ms of spinning (a thread just woken meets the kernel's deferred work first, a
    // spinning client does not): the machine alone, for as long as the isolated register_with took.
    let window = Duration::from_secs_f64(s[2][0].rtt.last().copied().unwrap_or(0.0) / 1e6);
    std::thread::sleep(PAUSE);
    stalls(Duration::from_micros(200), Duration::ZERO);
    stall.push(stalls(window, window.mul_f64(rng.random_range(0.0..1.0))));
    if answers.iter().any(|a| a.iter().zip(&answers[0]).any(|(x, y)| (x - y).abs() > 1e-9)) {
        return Err(BenchError::Child(format!("the transports disagree: {answers:?}")));
    }
    Ok(())
}

/// Runs the transport benchmark.
pub fn run(quick: bool, python: Option<&Path>) -> Result<Report, BenchError> {
    let ns = Namespace::new("transport");
    let mut paths = start(&ns, python)?;
    let mut names = vec![
        "iceoryx2, register (copy into shm)",
        "iceoryx2, register_in_place (zeroed loan)",
        "iceoryx2, register_with (PointWriter, no zeroing)",
        "Unix socket, same framing",
    ];
    if paths.python.is_some() {
        names.push("iceoryx2, Python client register (numpy, copy into shm)");
    }
    let mut t = Tables::new();
    for (i, (label, n)) in PAYLOADS.into_iter().enumerate() {
        let (s, stall) = measure(&mut paths, &names, i, n, quick)?;
        t.add(label, &names, &s, &stall);
    }
    let Tables { mut lat, mut over, ratio, py } = t;
    lat.caption = Some(CAPTION.into());
    over.caption = Some(OVERHEAD.into());
    Ok(Report {
        title: match python {
            Some(_) => "transport: iceoryx2 service (Rust and Python clients) vs Unix socket, echo engine".into(),
            None => "transport: iceoryx2 service vs Unix socket, echo engine".into(),
        },
        facts: facts(quick, python),
        rows: Vec::new(),
        tables: if py.rows.is_empty() { vec![lat, over, ratio] } else { vec![lat, over, ratio, py] },
    })
}

/// Every path's samples at each pace, and the machine's two stall probes of every round.
type Measured = (Vec<[Samples; 2]>, Vec<[f64; 2]>);

/// One payload's rounds (10 warm-up, then the counted ones): every path's samples at each pace, and the
/// machine's stalls in the same rounds.
fn measure(paths: &mut Paths, names: &[&str], i: usize, n: usize, quick: bool) -> Result<Measured, BenchError> {
    let src = cloud(n / 2, 2 * i as u64);
    let tgt = cloud(n - n / 2, 2 * i as u64 + 1);
    if let Some(peer) = paths.python.as_mut() {
        peer.load(&src, &tgt)?;
    }
    let fresh = || -> Measured { (names.iter().map(|_| Default::default()).collect(), Vec::new()) };
    let (mut s, mut stall) = fresh();
    let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
    for _ in 0..10 {
        round(paths, &src, &tgt, &mut s, &mut stall, &mut rng)?;
    }
    (s, stall) = fresh();
    for _ in 0..reps(n, quick) {
        round(paths, &src, &tgt, &mut s, &mut stall, &mut rng)?;
    }
    Ok((s, stall))
}

/// The report's tables, filled a payload at a time.
struct Tables {
    py: Table,
    lat: Table,
    over: Table,
    ratio: Table,
}

impl Tables {
    fn new() -> Self {
        Self {
            py: Table::new(
                "Python client - Rust client register (copy), the same requests in the same rounds, microseconds",
                &["payload", "pace", "Rust p50", "Python p50", "extra p50", "Rust p99", "Python p99", "extra p99"],
            ),
            lat: Table::new(
                "round trip (client send to answer decoded), microseconds",
                &[
                    "payload",
                    "transport",
                    "n",
                    "p50 us",
                    "p90 us",
                    "p99 us",
                    "max us",
                    "server p50 us",
                    "stages p50 us",
                ],
            ),
            over: Table::new(
                "transport overhead: round trip - server time - the client's writing of the points (in place and register_with), microseconds",
                &["payload", "transport", "n", "p50 us", "p90 us", "p99 us", "max us", "below 50 us p99"],
            ),
            ratio: Table::new(
                "Unix socket / iceoryx2 (above 1: iceoryx2 is faster)",
                &[
                    "payload",
                    "p50 vs copy",
                    "p99 vs copy",
                    "p50 vs in-place",
                    "p99 vs in-place",
                    "p50 vs register_with",
                    "p99 vs register_with",
                ],
            ),
        }
    }

    /// One payload's rows: round trips and overheads per path and pace, the machine's stalls, the Python
    /// client beside the Rust one, and the socket's ratios.
    fn add(&mut self, label: &str, names: &[&str], s: &[[Samples; 2]], stall: &[[f64; 2]]) {
        let Self { py, lat, over, ratio } = self;
        let mut p: Vec<[Percentiles; 2]> = names.iter().map(|_| Default::default()).collect();
        for (k, name) in names.iter().enumerate() {
            for (m, pace) in PACES.iter().enumerate() {
                let x = &s[k][m];
                p[k][m] = Percentiles::of(&x.rtt);
                let mut row = vec![json!(label), json!(format!("{name}, {pace}")), json!(p[k][m].n)];
                row.extend(crate::latency::cells(&p[k][m], 1.0));
                row.push(json!(Percentiles::of(&x.server).p50));
                row.push(json!(Percentiles::of(&x.echo).p50));
                lat.push(row);
                let t = Percentiles::of(&x.transport);
                let mut row = vec![json!(label), json!(format!("{name}, {pace}")), json!(t.n)];
                row.extend(crate::latency::cells(&t, 1.0));
                row.push(json!(if t.p99 < 50.0 { "yes" } else { "no" }));
                over.push(row);
            }
        }
        // The machine under every row: its stalls in the same rounds (no IPC).
        let probes = [
            "machine, no IPC: longest stall of one spinning thread within a window as long as the register_with round trip",
            "machine floor, no IPC: how late one spinning thread notices a random moment of that window",
        ];
        for (k, probe) in probes.into_iter().enumerate() {
            let f = Percentiles::of(&stall.iter().map(|v| v[k]).collect::<Vec<_>>());
            let mut row = vec![json!(label), json!(probe), json!(f.n)];
            row.extend(crate::latency::cells(&f, 1.0));
            row.push(json!(if f.p99 < 50.0 { "yes" } else { "no" }));
            over.push(row);
        }
        if p.len() > 4 {
            for (m, pace) in PACES.iter().enumerate() {
                let (rust, py_p) = (&p[0][m], &p[4][m]);
                py.push(vec![
                    json!(label),
                    json!(pace),
                    json!(rust.p50),
                    json!(py_p.p50),
                    json!(py_p.p50 - rust.p50),
                    json!(rust.p99),
                    json!(py_p.p99),
                    json!(py_p.p99 - rust.p99),
                ]);
            }
        }
        for (m, pace) in PACES.iter().enumerate() {
            ratio.push(vec![
                json!(format!("{label}, {pace}")),
                json!(p[3][m].p50 / p[0][m].p50),
                json!(p[3][m].p99 / p[0][m].p99),
                json!(p[3][m].p50 / p[1][m].p50),
                json!(p[3][m].p99 / p[1][m].p99),
                json!(p[3][m].p50 / p[2][m].p50),
                json!(p[3][m].p99 / p[2][m].p99),
            ]);
        }
    }
}

/// What ran, how and on what.
fn facts(quick: bool, python: Option<&Path>) -> Vec<(String, String)> {
    vec![
        ("payloads".into(), "1 KB = 85 points, 64 KB = 5,461, 600 KB = 51,200, 2.4 MB = 200,000 (12 bytes a point, split into src and tgt)".into()),
        ("rounds".into(), format!("each round runs the paths in a random order, each once isolated (after a 2 ms pause: the service has stopped polling and must be woken) and once back-to-back (right after that answer); 10 warm-up rounds per payload; {}", if quick { "--quick (a fifth of the full count)" } else { "full count" })),
        ("iceoryx2 side".into(), "this binary's `serve` child runs cofinet_daemon::run with --engine echo: WaitSet wake-up, check_header, then on the server thread (the echo engine runs inline: no pipeline threads) one copy of both clouds out of shared memory into kept buffers (a memory copy whose faults are caught), check_cloud on the copy, the EchoEngine, the response loan, the reply event".into()),
        ("Unix-socket side".into(), "this binary's `uds-echo` child: header + f32 payload bytes on one stream, bytes to floats, the same check_header and check_cloud, the same EchoEngine inline (no pipeline threads), the response header bytes back".into()),
        ("Python side".into(), match python {
            Some(p) => format!("{}: python/cofinet_client on iceoryx2's Python package, one numpy float32 array per cloud copied into the loaned request (ctypes.memmove); it times its own register() calls (perf_counter_ns), the pipe to it is outside the measurement", crate::python::versions(p, &[("numpy", "numpy")])),
            None => "not run (--python PYTHON adds it)".into(),
        }),
        ("build".into(), "dev profile of the workspace (service, protocol, client and benches at opt-level 3, dependencies at 3)".into()),
    ]
}

const CAPTION: &str = "Round trip: from the client's call until its answer is decoded, including the client's copy of the points (into shared memory, into the socket buffer; in-place and register_with: a memcpy into the loaned buffer, zeroed first for register_in_place, not for register_with). Server: receipt to response as the server measured it (iceoryx2: after the request is in shared memory, the WaitSet woke the loop and it was received; Unix socket: after the payload was read). Stages (response timings.total): the service's copy of the points out of shared memory, check_cloud and the echo engine's centroid; on the socket the same checks and centroid (its copy of the points is the read before receipt). Included in both the round trip and the server time.";

const OVERHEAD: &str = "What the transport itself costs: the round trip less the server's receipt-to-answer time (its checks, pipeline and echo engine, which a real model would replace) and, for register_in_place and register_with, less the time the client spends writing its points into the loaned buffer (a producer writes its scan somewhere in any case; with iceoryx2 it writes it into shared memory). What is left: loan, send, the wake-up event, the server's WaitSet wake-up and receive, the response loan and send, the reply event, the client's wake-up and decode. For register (copy) it includes the client's copy into shared memory; for the Unix socket the client's copy of the points into its send buffer and the kernel's copies. The two machine rows are measured in the same rounds, 2 ms after the round's last request (the service's polling has ended, the other core is idle) and after 0.2 ms of spinning to warm up: one thread of the bench reads the clock in a loop for as long as the round's isolated register_with round trip took. Longest stall: the longest gap between two reads, what the machine and the kernel took from a running thread within such a window. Floor: how late the first read after a moment drawn at random within the window came, the delay a polling client meets when its answer arrives at a random moment (a round trip has at least two such moments: the service noticing the request, the client noticing the answer). Where the floor's p99 is near or above 50 us, the machine cannot show a transport under 50 us p99.";
