//! Hidden `producer` subcommand: one process of the e2e benchmark. It loads its share of the stream,
//! connects one client per thread, says `ready`, waits for `go <unix µs>` on stdin, sends its requests
//! (closed loop: each waits for its answer; open loop: at fixed times, latency counted from the scheduled
//! time so that a late send is not hidden) and prints one JSON line with every outcome.

use crate::data::{StreamPair, load_pair, stream_pairs};
use crate::error::{BenchError, io};
use cofinet_ipc_client::{Client, ClientError, ClientOptions, RegisterOptions, StatusCode};
use serde_json::{Value, json};
use std::collections::HashMap;
use std::io::{BufRead, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Barrier, Mutex, OnceLock};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// What one producer does.
#[derive(clap::Args, Debug, Clone)]
pub struct ProducerArgs {
    /// This producer's number (0-based): request k uses stream pair `index + k * producers`.
    #[arg(long)]
    pub index: usize,
    /// Producers in the run.
    #[arg(long)]
    pub producers: usize,
    /// Requests to send.
    #[arg(long)]
    pub requests: usize,
    /// Requests per second of this producer; 0: closed loop.
    #[arg(long, default_value_t = 0.0)]
    pub rate: f64,
    /// Clients (threads) sending; more than one only makes sense in the open loop.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// Microseconds since the Unix epoch (the clock all producers share).
pub fn unix_us() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0)
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

/// Shared by the sending threads.
struct Shared<'a> {
    args: &'a ProducerArgs,
    pairs: &'a [StreamPair],
    next: AtomicUsize,
    start: OnceLock<Instant>,
    results: Mutex<Vec<Value>>,
    connected: Barrier,
    go: Barrier,
}

/// Runs the producer.
pub fn run(args: &ProducerArgs) -> Result<(), BenchError> {
    if args.producers == 0 || args.threads == 0 {
        return Err(BenchError::Data("--producers and --threads must be at least 1".into()));
    }
    let (specs, _) = stream_pairs()?;
    let mut cache = HashMap::new();
    let pairs = (0..args.requests)
        .map(|k| load_pair(&specs[(args.index + k * args.producers) % specs.len()], &mut cache))
        .collect::<Result<Vec<_>, _>>()?;
    let shared = Shared {
        args,
        pairs: &pairs,
        next: AtomicUsize::new(0),
        start: OnceLock::new(),
        results: Mutex::new(Vec::new()),
        connected: Barrier::new(args.threads + 1),
        go: Barrier::new(args.threads + 1),
    };
    std::thread::scope(|scope| -> Result<(), BenchError> {
        for _ in 0..args.threads {
            scope.spawn(|| worker(&shared));
        }
        shared.connected.wait();
        let handshake = wait_for_go();
        // Release the threads in any case; without a start time they record their requests as lost.
        if let Ok(at) = &handshake {
            let _ = shared.start.set(*at);
        }
        shared.go.wait();
        handshake.map(|_| ())
    })?;
    let results = shared.results.into_inner().unwrap_or_else(|e| e.into_inner());
    println!("{}", json!({"index": args.index, "results": results}));
    Ok(())
}

/// Says `ready` on stdout, reads `go <unix µs>` from stdin; the start as an `Instant`.
fn wait_for_go() -> Result<Instant, BenchError> {
    println!("ready");
    std::io::stdout().flush().map_err(io("writing ready"))?;
    let mut line = String::new();
    std::io::stdin().lock().read_line(&mut line).map_err(io("reading go"))?;
    let at: u64 = line
        .strip_prefix("go ")
        .and_then(|v| v.trim().parse().ok())
        .ok_or_else(|| BenchError::Child(format!("expected `go <unix us>`, got {line:?}")))?;
    Ok(Instant::now() + Duration::from_micros(at.saturating_sub(unix_us())))
}

fn worker(shared: &Shared<'_>) {
    let options =
        ClientOptions { timeout: Duration::from_secs(300), initial_points: 320_000, ..ClientOptions::default() };
    let client = Client::connect(options);
    shared.connected.wait();
    shared.go.wait();
    let (mut client, start) = match (client, shared.start.get()) {
        (Ok(c), Some(s)) => (c, *s),
        (c, _) => {
            let why = c.err().map(|e| format!("cannot connect: {e}")).unwrap_or_else(|| "no start signal".into());
            return drain_lost(shared, &why);
        }
    };
    let rate = shared.args.rate;
    // Producers interleave: producer i of P sends i/P of a period after producer 0, so the fleet's requests
    // arrive evenly at the total rate instead of in bursts of P.
    let phase = shared.args.index as f64 / shared.args.producers.max(1) as f64;
    loop {
        let k = shared.next.fetch_add(1, Ordering::Relaxed);
        let Some(pair) = shared.pairs.get(k) else { return };
        let scheduled =
            if rate > 0.0 { start + Duration::from_secs_f64((k as f64 + phase) / rate) } else { Instant::now() };
        std::thread::sleep(scheduled.saturating_duration_since(Instant::now()));
        let sent = Instant::now();
        let answer = client.register(&pair.src, &pair.tgt, &RegisterOptions::default());
        let done = Instant::now();
        let origin = if rate > 0.0 { scheduled } else { sent };
        let mut r = json!({"k": k, "pair": pair.name, "points": pair.src.len() + pair.tgt.len(),
            "sent_us": micros(sent - start), "done_us": micros(done - start), "latency_us": micros(done - origin)});
        match &answer {
            Ok(reg) => {
                r["outcome"] = json!("ok");
                r["service_us"] = json!(reg.service_us);
                r["queue_us"] = json!(reg.queue_us);
                r["total_us"] = json!(reg.timings.total);
            }
            Err(e) => {
                r["outcome"] = json!(outcome(e));
                r["detail"] = json!(e.to_string());
            }
        }
        push(shared, r);
    }
}

/// `busy`, `rejected` (answered with another failure) or `lost` (no answer).
fn outcome(e: &ClientError) -> &'static str {
    match e.status() {
        Some(StatusCode::Busy) => "busy",
        Some(_) => "rejected",
        None => "lost",
    }
}

fn push(shared: &Shared<'_>, r: Value) {
    shared.results.lock().unwrap_or_else(|e| e.into_inner()).push(r);
}

fn drain_lost(shared: &Shared<'_>, why: &str) {
    while shared.next.fetch_add(1, Ordering::Relaxed) < shared.pairs.len() {
        push(shared, json!({"outcome": "lost", "detail": why}));
    }
}
