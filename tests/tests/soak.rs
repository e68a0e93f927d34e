//! Soak: many producer processes, random sizes, malformed requests among them, clients killed mid-stream.
//! Nothing is lost or misrouted, every malformed request gets its typed error, the service's resident
//! memory stays flat and it still serves afterwards. The short run is part of the tests; the long one
//! (8 x 1,000 echo requests, 2 x 50 model requests) runs with `cargo test -p cofinet-tests --test soak --
//! --ignored`.

use cofinet_client::RegisterOptions;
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
    // Two more producers killed mid-stream with SIGKILL.
    for (seed, after_ms) in [(900u64, 150u64), (901, 400)] {
        let mut victim = producer(&env, seed, 1_000_000, max_points, false);
        std::thread::sleep(Duration::from_millis(after_ms));
        victim.kill();
    }
    let got = answered(procs, Duration::from_secs(600), &service);
    assert_eq!(got, echo_producers * echo_requests, "requests lost");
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
    assert!(end_rss - start_rss < 64.0, "resident memory grew from {start_rss:.1} to {end_rss:.1} MiB");
    assert_eq!(status.requests_busy, 0);
    drop(service);
    // The model engine: two producers of room scans with malformed requests among them.
    if model_requests > 0 {
        let env = Env::new("soak-model");
        let service = env.start_service(&["--engine", "model", "--max-points", "20000"]);
        let loaded = rss_mib(service.pid());
        let procs = (1..=2).map(|s| producer(&env, s, model_requests, 20_000, true)).collect();
        assert_eq!(answered(procs, Duration::from_secs(1800), &service), 2 * model_requests);
        eprintln!(
            "soak: 2 x {model_requests} model requests; service RSS {loaded:.1} MiB with the weights loaded, {:.1} MiB after",
            rss_mib(service.pid())
        );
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
