//! The service's limits answer with what was exceeded: a request's deadline, the number of clients.

use cofinet_ipc_client::{ClientError, RegisterOptions, StatusCode};
use cofinet_tests::{Env, cloud, wait_in_flight};
use std::time::{Duration, Instant};

/// A request whose deadline passes while it waits behind a slow one is answered DeadlineExceeded without
/// running the engine; the same request without a deadline then succeeds.
#[test]
fn a_deadline_shorter_than_the_queue_wait_is_exceeded() {
    let env = Env::new("deadline");
    let _service = env.start_service(&["--engine", "slow", "--slow-ms", "800"]);
    let occupant = env.occupy();
    let mut client = env.client(Duration::from_secs(10)).expect("connect");
    wait_in_flight(&mut client, 1);
    let hurried = RegisterOptions { deadline: Some(Duration::from_millis(100)), ..RegisterOptions::default() };
    let t = Instant::now();
    let e = client.register(&cloud(10, 0.0), &cloud(10, 0.5), &hurried).expect_err("the deadline passes in the queue");
    assert_eq!(e.status(), Some(StatusCode::DeadlineExceeded), "{e}");
    assert!(e.to_string().contains("deadline"), "{e}");
    // Answered when it reached the engine, not after running it for another 800 ms.
    assert!(t.elapsed() < Duration::from_millis(1500), "answered after {:?}", t.elapsed());
    assert!(occupant.join().expect("occupant").is_ok());
    let patient = RegisterOptions { deadline: Some(Duration::from_secs(5)), ..RegisterOptions::default() };
    client.register(&cloud(10, 0.0), &cloud(10, 0.5), &patient).expect("a deadline that leaves time is met");
}

/// One client over `max_clients` is refused at connect with an error that names the limit; a client
/// slot freed by a disconnect is usable again.
#[test]
fn a_client_over_max_clients_is_told_the_limit() {
    let env = Env::new("max-clients");
    let _service = env.start_service(&["--engine", "echo", "--max-clients", "2"]);
    let first = env.client(Duration::from_secs(5)).expect("first client");
    let second = env.client(Duration::from_secs(5)).expect("second client");
    let third = env.client(Duration::from_secs(5));
    let Err(e) = third else { panic!("a third client must be refused with max_clients = 2") };
    assert!(matches!(e, ClientError::TooManyClients { max: 2, .. }), "{e:?}");
    assert!(e.to_string().contains("2 clients"), "{e}");
    drop(second);
    let mut again = env.client(Duration::from_secs(5)).expect("a freed slot is usable");
    again.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default()).expect("register");
    drop(first);
}

/// With every register slot taken, `cofinet-client status` (the deploy files' liveness probe) still
/// answers: a probe opens no register client. Before, it needed a free slot and failed.
#[test]
fn a_status_probe_answers_with_every_client_slot_taken() {
    let env = Env::new("probe");
    let _service = env.start_service(&["--engine", "echo", "--max-clients", "2"]);
    let mut first = env.client(Duration::from_secs(5)).expect("first client");
    let _second = env.client(Duration::from_secs(5)).expect("second client");
    assert!(matches!(env.client(Duration::from_secs(5)), Err(ClientError::TooManyClients { .. })));
    for _ in 0..3 {
        let out = env.command("t-client").args(["status", "--json"]).output().expect("run t-client status");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
        assert_eq!(v["ready"], true, "{v}");
    }
    let mut probe = cofinet_ipc_client::Client::probe(env.client_options(Duration::from_secs(5))).expect("probe");
    assert!(probe.status().expect("status").ready);
    // The register clients still work beside the probes.
    first.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default()).expect("register");
}
