//! `transport`: round trips through the service's protocol with the model replaced by the echo engine,
//! iceoryx2 (the server loop in a child process) against a Unix socket with the same framing (echo server
//! in a child process), interleaved request by request in the same run.

use crate::child::{Namespace, Proc};
use crate::error::{BenchError, client, io};
use crate::latency::Percentiles;
use crate::report::Report;
use crate::table::Table;
use crate::uds::UdsClient;
use cofinet_client::{Client, RegisterOptions};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::process::Stdio;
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

/// The transports, each alive for the whole run.
struct Paths {
    iox: Client,
    uds: UdsClient,
    socket: std::path::PathBuf,
    _service: Proc,
    _uds_server: Proc,
}

impl Drop for Paths {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.socket);
    }
}

fn start(ns: &Namespace) -> Result<Paths, BenchError> {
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
    Ok(Paths { iox, uds, socket, _service: service, _uds_server: uds_server })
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

/// One round of the four paths on one pair; checks that both transports computed the same answer. `stall`
/// gets the machine's [`stalls`] over a window as long as this round's register_with round trip, `at` a
/// moment drawn from `rng` within it.
fn round(
    p: &mut Paths,
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    s: &mut [Samples; 4],
    stall: &mut Vec<[f64; 2]>,
    rng: &mut ChaCha8Rng,
) -> Result<(), BenchError> {
    let opts = RegisterOptions::default();
    let t = Instant::now();
    let copy = p.iox.register(src, tgt, &opts).map_err(client("iceoryx2 round trip"))?;
    s[0].add(t.elapsed(), copy.service_us, copy.timings.total, Duration::ZERO);
    // The in-place paths: the client's own writing of the points is timed apart (`filled`).
    let mut filled = Duration::ZERO;
    let t = Instant::now();
    let fill =
        |a: &mut [[f32; 3]], b: &mut [[f32; 3]]| filled = elapsed(|| (a.copy_from_slice(src), b.copy_from_slice(tgt)));
    let in_place =
        p.iox.register_in_place(src.len(), tgt.len(), &opts, fill).map_err(client("iceoryx2 in-place round trip"))?;
    s[1].add(t.elapsed(), in_place.service_us, in_place.timings.total, filled);
    let t = Instant::now();
    let fill = |w: &mut cofinet_client::PointWriter<'_>| {
        filled = elapsed(|| (w.extend_from_slice(src), w.extend_from_slice(tgt)))
    };
    let written =
        p.iox.register_with(src.len(), tgt.len(), &opts, fill).map_err(client("iceoryx2 register_with round trip"))?;
    let window = t.elapsed();
    s[2].add(window, written.service_us, written.timings.total, filled);
    // Past the service's polling (spin_us 1000 by default), then 0.2 ms of spinning before the probe: a
    // thread just woken from a sleep meets the kernel's deferred work first, a spinning client does not.
    std::thread::sleep(Duration::from_millis(2));
    stalls(Duration::from_micros(200), Duration::ZERO);
    stall.push(stalls(window, window.mul_f64(rng.random_range(0.0..1.0))));
    let t = Instant::now();
    let uds = p.uds.register(src, tgt)?;
    s[3].add(t.elapsed(), uds.service_us, uds.total_us, Duration::ZERO);
    let same = (0..3).all(|k| {
        (copy.transform[k][3] - uds.translation[k]).abs() < 1e-9
            && in_place.transform[k][3] == copy.transform[k][3]
            && written.transform[k][3] == copy.transform[k][3]
    });
    if !same {
        return Err(BenchError::Child(format!(
            "the transports disagree: iceoryx2 {:?}, uds {:?}",
            copy.transform, uds.translation
        )));
    }
    Ok(())
}

/// Runs the transport benchmark.
pub fn run(quick: bool) -> Result<Report, BenchError> {
    let ns = Namespace::new("transport");
    let mut paths = start(&ns)?;
    let names = [
        "iceoryx2, register (copy into shm)",
        "iceoryx2, register_in_place (zeroed loan)",
        "iceoryx2, register_with (PointWriter, no zeroing)",
        "Unix socket, same framing",
    ];
    let mut lat = Table::new(
        "round trip (client send to answer decoded), microseconds",
        &["payload", "transport", "n", "p50 us", "p90 us", "p99 us", "max us", "server p50 us", "echo engine p50 us"],
    );
    let mut over = Table::new(
        "transport overhead: round trip - server time - the client's writing of the points (in place and register_with), microseconds",
        &["payload", "transport", "n", "p50 us", "p90 us", "p99 us", "max us", "below 50 us p99"],
    );
    let mut ratio = Table::new(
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
    );
    for (i, (label, n)) in PAYLOADS.into_iter().enumerate() {
        let src = cloud(n / 2, 2 * i as u64);
        let tgt = cloud(n - n / 2, 2 * i as u64 + 1);
        let (mut s, mut stall): ([Samples; 4], Vec<[f64; 2]>) = Default::default();
        let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
        for _ in 0..10 {
            round(&mut paths, &src, &tgt, &mut s, &mut stall, &mut rng)?;
        }
        (s, stall) = Default::default();
        for _ in 0..reps(n, quick) {
            round(&mut paths, &src, &tgt, &mut s, &mut stall, &mut rng)?;
        }
        let p: Vec<Percentiles> = s.iter().map(|x| Percentiles::of(&x.rtt)).collect();
        for (k, name) in names.iter().enumerate() {
            let mut row = vec![json!(label), json!(name), json!(p[k].n)];
            row.extend(p[k].cells(1.0));
            row.push(json!(Percentiles::of(&s[k].server).p50));
            row.push(json!(Percentiles::of(&s[k].echo).p50));
            lat.push(row);
            let t = Percentiles::of(&s[k].transport);
            let mut row = vec![json!(label), json!(name), json!(t.n)];
            row.extend(t.cells(1.0));
            row.push(json!(if t.p99 < 50.0 { "yes" } else { "no" }));
            over.push(row);
        }
        // The machine under every row: its stalls in the same rounds (no IPC).
        let probes = [
            "machine, no IPC: longest stall of one spinning thread within a window as long as the register_with round trip",
            "machine floor, no IPC: how late one spinning thread notices a random moment of that window",
        ];
        for (k, probe) in probes.into_iter().enumerate() {
            let f = Percentiles::of(&stall.iter().map(|v| v[k]).collect::<Vec<_>>());
            let mut row = vec![json!(label), json!(probe), json!(f.n)];
            row.extend(f.cells(1.0));
            row.push(json!(if f.p99 < 50.0 { "yes" } else { "no" }));
            over.push(row);
        }
        ratio.push(vec![
            json!(label),
            json!(p[3].p50 / p[0].p50),
            json!(p[3].p99 / p[0].p99),
            json!(p[3].p50 / p[1].p50),
            json!(p[3].p99 / p[1].p99),
            json!(p[3].p50 / p[2].p50),
            json!(p[3].p99 / p[2].p99),
        ]);
    }
    lat.caption = Some(CAPTION.into());
    over.caption = Some(OVERHEAD.into());
    Ok(Report {
        title: "transport: iceoryx2 service vs Unix socket, echo engine".into(),
        facts: vec![
            ("payloads".into(), "1 KB = 85 points, 64 KB = 5,461, 600 KB = 51,200, 2.4 MB = 200,000 (12 bytes a point, split into src and tgt)".into()),
            ("rounds".into(), format!("the four paths alternate request by request; 10 warm-up rounds per payload; {}", if quick { "--quick (a fifth of the full count)" } else { "full count" })),
            ("iceoryx2 side".into(), "this binary's `serve` child runs cofinet_service::run with --engine echo: WaitSet wake-up, check_header, check_cloud on the points in shared memory (no copy), the 3-thread pipeline (prepare, engine, finish) reading them there, its waker, the response loan, the reply event".into()),
            ("Unix-socket side".into(), "this binary's `uds-echo` child: header + f32 payload bytes on one stream, bytes to floats, the same check_header and check_cloud, the same EchoEngine inline (no pipeline threads), the response header bytes back".into()),
            ("build".into(), "dev profile of the workspace (service, protocol, client and benches at opt-level 3, dependencies at 3)".into()),
        ],
        rows: Vec::new(),
        tables: vec![lat, over, ratio],
    })
}

const CAPTION: &str = "Round trip: from the client's call until its answer is decoded, including the client's copy of the points (into shared memory, into the socket buffer; in-place and register_with: a memcpy into the loaned buffer, zeroed first for register_in_place, not for register_with). Server: receipt to response as the server measured it (iceoryx2: after the request is in shared memory, the WaitSet woke the loop and it was received; Unix socket: after the payload was read). Echo engine: the centroid computation of both clouds (response timings.total), included in both the round trip and the server time.";

const OVERHEAD: &str = "What the transport itself costs: the round trip less the server's receipt-to-answer time (its checks, pipeline and echo engine, which a real model would replace) and, for register_in_place and register_with, less the time the client spends writing its points into the loaned buffer (a producer writes its scan somewhere in any case; with iceoryx2 it writes it into shared memory). What is left: loan, send, the wake-up event, the server's WaitSet wake-up and receive, the response loan and send, the reply event, the client's wake-up and decode. For register (copy) it includes the client's copy into shared memory; for the Unix socket the client's serialisation and the kernel's copies. The two machine rows are measured in the same rounds, 2 ms after each register_with round trip (the service's polling has ended, the other core is idle) and after 0.2 ms of spinning to warm up: one thread of the bench reads the clock in a loop for as long as that round trip took. Longest stall: the longest gap between two reads, what the VM and the kernel took from a running thread within such a window. Floor: how late the first read after a moment drawn at random within the window came, the delay a polling client meets when its answer arrives at a random moment (a round trip has at least two such moments: the service noticing the request, the client noticing the answer). Where the floor's p99 is near or above 50 us, this machine cannot show a transport under 50 us p99.";
