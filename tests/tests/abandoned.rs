//! Requests whose clients gave up hold no slot of the queue and are not run; an answer after its deadline
//! says so.

use cofinet_ipc_client::{Client, ClientError, RegisterOptions};
use cofinet_tests::{Env, cloud, wait_in_flight};
use std::time::{Duration, Instant};

/// Four clients time out after 1 s against a 3 s engine and a queue of 4, and leave. A fresh client is
/// then answered (before, it was told Busy: "4 requests in flight, the queue holds 4"), and of the four
/// only the one already in the engine ran, its answer sent to nobody.
#[test]
fn requests_of_clients_that_gave_up_hold_no_slot_and_are_not_run() {
    let env = Env::new("abandoned");
    let _service = env.start_service(&["--engine", "slow", "--slow-ms", "3000", "--queue-depth", "4"]);
    // Connected before the ghosts leave, so that it does not take over a ghost's port slot (iceoryx2 0.10
    // keys response channels by slot and per-port request number; see the README's trust model).
    let mut fresh = env.client(Duration::from_secs(30)).expect("connect");
    let ghosts: Vec<_> = (0..4)
        .map(|i| {
            let options = env.client_options(Duration::from_secs(1));
            std::thread::spawn(move || {
                let mut c = Client::connect(options).expect("connect");
                let e = c.register(&cloud(10, i as f32), &cloud(10, 0.5), &RegisterOptions::default());
                drop(c);
                e
            })
        })
        .collect();
    let mut probe = env.client(Duration::from_secs(10)).expect("connect");
    wait_in_flight(&mut probe, 4);
    for g in ghosts {
        let e = g.join().expect("ghost").expect_err("the ghost gives up after 1 s");
        assert!(matches!(e, cofinet_ipc_client::ClientError::Timeout { .. }), "{e}");
    }
    let t = Instant::now();
    let r = fresh.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default());
    assert!(r.is_ok(), "a fresh client after four ghosts: {r:?}");
    // At most the rest of the ghost in the engine, then its own 3 s: not four ghosts' 12 s.
    assert!(t.elapsed() < Duration::from_secs(8), "answered after {:?}", t.elapsed());
    let s = probe.status().expect("status");
    assert!(s.requests_ok <= 2, "{} requests ran to the end (the fresh one and at most one ghost)", s.requests_ok);
    assert_eq!(s.queue_depth, 0);
}

/// A request whose engine run starts before its deadline and ends after it is answered, marked late; one
/// without a deadline is not.
#[test]
fn an_answer_after_the_deadline_is_marked_late() {
    let env = Env::new("late");
    let _service = env.start_service(&["--engine", "slow", "--slow-ms", "600"]);
    let mut client = env.client(Duration::from_secs(10)).expect("connect");
    let hurried = RegisterOptions { deadline: Some(Duration::from_millis(200)), ..RegisterOptions::default() };
    let r = client.register(&cloud(10, 0.0), &cloud(10, 0.5), &hurried).expect("started in time");
    assert!(r.late, "answered after {} us with a deadline of 200 ms", r.service_us);
    let r = client.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default()).expect("register");
    assert!(!r.late);
    let busy = RegisterOptions { deadline: Some(Duration::from_secs(30)), ..RegisterOptions::default() };
    assert!(!client.register(&cloud(10, 0.0), &cloud(10, 0.5), &busy).expect("register").late);
}

/// 140 clients with a request each, all SIGKILLed at once: more dead connections with requests in flight
/// than iceoryx2's default expired-connection buffer (128) holds, which was fatal on the service's main
/// thread and left it alive answering nobody. The service goes on answering and registering.
#[test]
fn many_clients_killed_with_requests_in_flight_leave_the_service_serving() {
    let env = Env::new("many-killed");
    let mut service =
        env.start_service(&["--engine", "slow", "--slow-ms", "20000", "--queue-depth", "200", "--max-clients", "200"]);
    let mut many = cofinet_tests::Proc::new(
        env.command("t-many").arg("140").stdout(std::process::Stdio::piped()).spawn().expect("start t-many"),
    );
    let mut probe = env.client(Duration::from_secs(10)).expect("connect");
    let start = Instant::now();
    while probe.status().expect("status").queue_depth < 100 {
        assert!(start.elapsed() < Duration::from_secs(120), "the requests never arrived");
        std::thread::sleep(Duration::from_millis(20));
    }
    many.kill();
    let start = Instant::now();
    loop {
        assert!(service.wait_exit(Duration::ZERO).is_none(), "the service exited: {}", service.log());
        // iceoryx2 removes the dead clients' connections on the serving thread, which takes a while: a
        // status query may time out meanwhile, and the client reconnects for the next one.
        let depth = match probe.status() {
            Ok(s) => s.queue_depth,
            Err(ClientError::Timeout { .. }) => u32::MAX,
            Err(e) => panic!("status after the kill: {e}\n{}", service.log()),
        };
        if depth == 0 {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "{depth} requests still in flight\n{}", service.log());
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut client = env.client(Duration::from_secs(60)).expect("connect");
    let r = client.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default());
    assert!(r.is_ok(), "{r:?}");
    assert!(service.wait_exit(Duration::from_millis(200)).is_none(), "{}", service.log());
}

/// One raw client port with four requests at once, beside one more connected client, against a queue of
/// four: it gets its share (4 over 2 clients) and Busy for the rest, so the other client still finds room.
#[test]
fn one_client_gets_no_more_than_its_share_of_the_queue() {
    let env = Env::new("share");
    let _service = env.start_service(&["--engine", "slow", "--slow-ms", "300", "--queue-depth", "4"]);
    let mut other = env.client(Duration::from_secs(10)).expect("connect");
    let out = env.command("t-burst").arg("4").output().expect("run t-burst");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let codes = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    let busy = (cofinet_protocol::StatusCode::Busy as u32).to_string();
    let got: Vec<&str> = codes.split(' ').collect();
    assert_eq!(got.iter().filter(|c| **c == "0").count(), 2, "{codes}");
    assert_eq!(got.iter().filter(|c| **c == busy).count(), 2, "{codes}");
    other.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default()).expect("the other client has room");
}
