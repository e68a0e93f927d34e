//! A client that gave up must not break the next one. Each client here is a process of its own, as users
//! run them: four give up on a slow service and exit, and a fresh one started after they left (taking over
//! the port slot of one of them: iceoryx2 0.10 hands the first free slot out again) is answered, with its
//! own answer.

use cofinet_tests::{Env, Proc};
use rand::{RngExt, SeedableRng};
use std::process::Stdio;
use std::time::{Duration, Instant};

/// Rounds of each reproduction.
const ROUNDS: usize = 20;

/// Starts `t-client --no-spawn --timeout T register --demo --json --seed S`.
fn demo_client(env: &Env, timeout_s: u64, seed: u64) -> Proc {
    Proc::new(
        env.command("t-client")
            .args(["--no-spawn", "--timeout", &timeout_s.to_string(), "register", "--demo", "--json"])
            .args(["--seed", &seed.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start t-client"),
    )
}

/// Waits (at most a minute) until the service has nothing in flight, so that each round starts alike.
fn wait_idle(env: &Env) {
    let mut probe = cofinet_ipc_client::Client::probe(env.client_options(Duration::from_secs(5))).expect("probe");
    let start = Instant::now();
    while probe.status().map_or(u32::MAX, |s| s.queue_depth) > 0 {
        assert!(start.elapsed() < Duration::from_secs(60), "the queue never emptied");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The reproduction of the CLI: `ROUNDS` rounds of four `register --demo --timeout 1` processes started at
/// once against a `slow_ms` engine and a queue of four, then, after they exited and a random pause, one
/// `register --demo --timeout 30`; every fresh one succeeds.
fn fresh_client_after_four_that_gave_up(slow_ms: u64, seed: u64) {
    let env = Env::new(&format!("ghost-cli-{slow_ms}"));
    let slow = slow_ms.to_string();
    let service = env.start_service(&["--engine", "slow", "--slow-ms", &slow, "--queue-depth", "4"]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut failures = Vec::new();
    for round in 0..ROUNDS {
        wait_idle(&env);
        let mut ghosts: Vec<Proc> = (0..4).map(|i| demo_client(&env, 1, 10 + i)).collect();
        for g in &mut ghosts {
            let status = g.wait_exit(Duration::from_secs(30)).expect("a ghost exits after its timeout");
            assert!(!status.success(), "a ghost was answered within 1 s by a {slow_ms} ms engine");
        }
        std::thread::sleep(Duration::from_millis(rng.random_range(0..2000)));
        let mut fresh = demo_client(&env, 30, 1);
        let status = fresh.wait_exit(Duration::from_secs(60)).expect("the fresh client exits");
        let (out, err) = fresh.output();
        match serde_json::from_str::<serde_json::Value>(&out) {
            Ok(v) if status.success() && v["transform"].is_array() => {}
            _ => failures.push(format!("round {round}: {status}: {err}")),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {ROUNDS} fresh clients failed:\n{}\n{}",
        failures.len(),
        failures.join("\n"),
        service.log()
    );
}

#[test]
fn a_fresh_cli_client_after_four_that_gave_up_is_answered_1500_ms() {
    fresh_client_after_four_that_gave_up(1500, 1);
}

#[test]
fn a_fresh_cli_client_after_four_that_gave_up_is_answered_3000_ms() {
    fresh_client_after_four_that_gave_up(3000, 2);
}

/// The echo engine's transform for the demo pair of `seed`: the translation between the centroids.
fn echo_translation(seed: u64) -> [f64; 3] {
    let p = cofinet_tests::pair(seed);
    let centroid = |c: &[[f32; 3]]| {
        let mut m = [0.0f64; 3];
        for q in c {
            for k in 0..3 {
                m[k] += f64::from(q[k]) / c.len() as f64;
            }
        }
        m
    };
    let (s, t) = (centroid(&p.src), centroid(&p.tgt));
    [t[0] - s[0], t[1] - s[1], t[2] - s[2]]
}

/// Raw clients with one fixed request id each (the same id for all): four give up and leave, then a fresh
/// one with that same id takes over a slot of theirs. It gets the answer to its own points (the slow engine
/// echoes the centroids' offset, different for each seed), never a ghost's, in every round.
#[test]
fn a_raw_client_in_a_ghost_slot_gets_its_own_answer() {
    let env = Env::new("ghost-raw");
    let service = env.start_service(&["--engine", "slow", "--slow-ms", "1500", "--queue-depth", "4"]);
    let raw = |seed: u64, timeout_s: u64| {
        Proc::new(
            env.command("t-raw-client")
                .args([seed.to_string(), "1".into(), timeout_s.to_string()])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start t-raw-client"),
        )
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for round in 0..ROUNDS {
        wait_idle(&env);
        let mut ghosts: Vec<Proc> = (0..4).map(|i| raw(20 + i, 1)).collect();
        for g in &mut ghosts {
            let status = g.wait_exit(Duration::from_secs(30)).expect("a ghost exits after its timeout");
            assert!(!status.success(), "a ghost was answered within 1 s");
        }
        std::thread::sleep(Duration::from_millis(rng.random_range(0..1500)));
        let mut fresh = raw(5, 30);
        let status = fresh.wait_exit(Duration::from_secs(60)).expect("the fresh client exits");
        let (out, err) = fresh.output();
        assert!(status.success(), "round {round}: {err}\n{}", service.log());
        let v: serde_json::Value = serde_json::from_str(out.trim()).expect("one JSON answer");
        let t = &v["transform"];
        let got: Vec<f64> = (0..3).map(|k| t[k][3].as_f64().expect("a 4x4 transform")).collect();
        let want = echo_translation(5);
        for k in 0..3 {
            assert!(
                (got[k] - want[k]).abs() < 1e-4,
                "round {round}: the answer to other points: {got:?}, own {want:?}"
            );
        }
    }
}
