//! Soak: many producer processes, random sizes, malformed requests among them, clients killed mid-stream.
//! Nothing is lost or misrouted, every malformed request gets its typed error, the service's resident
//! memory stays flat and it still serves afterwards. The short run is part of the tests; the long one
//! (8 x 1,000 echo requests, 2 x 50 model requests) runs with `cargo test -p cofinet-tests --test soak --
//! --ignored`.

use cofinet_ipc_client::{Client, RegisterOptions};
use cofinet_tests::{Env, Proc, cloud};
use std::process::Stdio;
use std::time::Duration;

/// Resident memory of a process, MiB.
fn rss_mib(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("/proc status");
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS");
    kb / 1024.0
}

fn producer(env: &Env, seed: u64, count: usize, max_points: usize, model: bool) -> Proc {
    let mut c = env.command("t-soak");
    c.args([seed.to_string(), count.to_string(), max_points.to_string()]);
    if model {
        c.arg("model");
    }
    Proc::new(c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("start t-soak"))
}

/// Waits for every producer; returns the requests they got answered (ok + refused as asked).
fn answered(procs: Vec<Proc>, within: Duration, service: &Proc) -> usize {
    let mut total = 0;
    for mut p in procs {
        let status = p.wait_exit(within).unwrap_or_else(|| panic!("a producer hangs\n{}", service.log()));
        let (out, err) = p.output();
        assert!(status.success(), "producer failed: {out}{err}\n{}", service.log());
        let v: serde_json::Value = serde_json::from_str(out.trim()).expect("summary line");
        let (ok, refused) = (v["ok"].as_u64().expect("ok"), v["refused"].as_u64().expect("refused"));
        assert_eq!(ok + refused, v["sent"].as_u64().expect("sent"), "{v}");
        total += (ok + refused) as usize;
    }
    total
}

fn soak(echo_producers: usize, echo_requests: usize, model_requests: usize) {
    let max_points = 5000;
    let env = Env::new("soak");
    let service = env.start_service(&["--engine", "echo", "--max-points", "5000", "--queue-depth", "64"]);
    // Warm-up, so the baseline holds what one served client costs.
    assert_eq!(answered(vec![producer(&env, 100, 50, max_points, false)], Duration::from_secs(60), &service), 50);
    let start_rss = rss_mib(service.pid());
    let procs: Vec<Proc> =
        (1..=echo_producers as u64).map(|s| producer(&env, s, echo_requests, max_points, false)).collect();
    // Ghost retries: a client that gives up on each request at once (a 1 us timeout) and reconnects.
    let ghost_options = env.client_options(Duration::from_micros(1));
    let ghosts = std::thread::spawn(move || {
        let mut gave_up = 0;
        for i in 0..40 {
            let Ok(mut c) = Client::connect(ghost_options.clone()) else { continue };
            if c.register(&cloud(200, i as f32), &cloud(200, 0.5), &RegisterOptions::default()).is_err() {
                gave_up += 1;
            }
        }
        gave_up
    });
    // Two more producers killed with SIGKILL at a moment of their stream, a client killed with a request
    // provably in flight, hostile requests (an element count past the client's memory) and status probes
    // among the traffic.
    for (seed, after_ms) in [(900u64, 150u64), (901, 400)] {
        let mut victim = producer(&env, seed, 1_000_000, max_points, false);
        std::thread::sleep(Duration::from_millis(after_ms));
        victim.kill();
        // (Within the service's 5,000 points the overstated range may end in a mapping that happens to
        // follow the client's segment: then its points are read and checked like any others. A raw client
        // that takes over a ghost's port slot may see its channel closed by the ghost's request: see
        // `Client::register`, which resends then.)
        // And one killed with a request provably in flight: it SIGKILLs itself right after its send.
        let died = env.command("t-send-and-die").arg("5000").output().expect("run t-send-and-die");
        assert_eq!(std::os::unix::process::ExitStatusExt::signal(&died.status), Some(9), "{died:?}");
        let hostile = env.command("t-overstated").arg("5000").output().expect("run t-overstated");
        let probe = env.command("t-client").arg("status").output();
        let answer = String::from_utf8_lossy(&hostile.stdout);
        assert!(answer.starts_with("status ") || answer.starts_with("no answer: disconnected"), "{hostile:?}");
        assert!(probe.expect("run t-client status").status.success(), "status probe failed\n{}", service.log());
    }
    let gave_up = ghosts.join().expect("ghost thread");
    assert!(gave_up > 0, "no ghost gave up on a request");
    let got = answered(procs, Duration::from_secs(600), &service);
    assert_eq!(got, echo_producers * echo_requests, "requests lost");
    // The ghosts' requests leave the queue (skipped or answered to nobody).
    let mut probe = Client::probe(env.client_options(Duration::from_secs(10))).expect("probe");
    let start = std::time::Instant::now();
    while probe.status().expect("status").queue_depth > 0 {
        assert!(start.elapsed() < Duration::from_secs(30), "requests of gone clients stay in the queue");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Still serving, and what it counted.
    let mut c = env.client(Duration::from_secs(10)).expect("connect after the soak");
    let r = c.register(&cloud(100, 0.0), &cloud(100, 1.0), &RegisterOptions::default()).expect("still serving");
    assert!((r.transform[0][3] - 1.0).abs() < 1e-4);
    let status = c.status().expect("status");
    drop(c);
    let end_rss = rss_mib(service.pid());
    eprintln!(
        "soak: {echo_producers} x {echo_requests} echo requests; service RSS {start_rss:.1} MiB after warm-up, {end_rss:.1} MiB after; status ok {} failed {} busy {}",
        status.requests_ok, status.requests_failed, status.requests_busy
    );
    // A request carries up to 2 x 5,000 points (120 KB): a leak of a tenth of each would grow the service by
    // more than 8 MiB over the short run.
    let requests = (echo_producers * echo_requests) as f64;
    let per_request_kib = (end_rss - start_rss).max(0.0) * 1024.0 / requests;
    assert!(
        end_rss - start_rss < 8.0 && per_request_kib < 12.0,
        "resident memory grew from {start_rss:.1} to {end_rss:.1} MiB ({per_request_kib:.1} KiB a request)"
    );
    assert_eq!(status.requests_busy, 0);
    drop(service);
    // The model engine: two producers of room scans with malformed requests among them.
    if model_requests > 0 {
        let env = Env::new("soak-model");
        let service = env.start_service(&["--engine", "model", "--max-points", "20000"]);
        let loaded = rss_mib(service.pid());
        // Warm: the first requests size the network's buffers and the allocator's arenas.
        assert_eq!(answered(vec![producer(&env, 50, 2, 20_000, true)], Duration::from_secs(600), &service), 2);
        let warm = rss_mib(service.pid());
        let procs = (1..=2).map(|s| producer(&env, s, model_requests, 20_000, true)).collect();
        assert_eq!(answered(procs, Duration::from_secs(1800), &service), 2 * model_requests);
        let end = rss_mib(service.pid());
        eprintln!(
            "soak: 2 x {model_requests} model requests; service RSS {loaded:.1} MiB with the weights loaded, {warm:.1} MiB warm, {end:.1} MiB after"
        );
        // A warm service stays within a fixed budget, however many requests it has served.
        assert!(end - warm < 96.0, "a warm model service grew from {warm:.1} to {end:.1} MiB");
        assert!(end < loaded + 512.0, "a model service of {end:.1} MiB ({loaded:.1} MiB loaded)");
    }
}

#[test]
fn producers_with_malformed_requests_and_killed_peers_lose_nothing() {
    soak(8, 150, 4);
}

#[test]
#[ignore = "long soak: 8 x 1,000 echo and 2 x 50 model requests; run with cargo test --workspace --test soak -- --ignored"]
fn long_soak() {
    soak(8, 1000, 50);
}
