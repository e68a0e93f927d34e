//! SIGTERM drains in-flight requests and exits cleanly.

use cofinet_ipc_client::{RegisterOptions, StatusCode};
use cofinet_tests::{Env, cloud, wait_in_flight};
use std::time::{Duration, Instant};

#[test]
fn sigterm_answers_in_flight_requests_then_exits_zero() {
    let env = Env::new("drain");
    let mut service = env.start_service(&["--engine", "slow", "--slow-ms", "600"]);
    let in_flight = env.occupy();
    let mut probe = env.client(Duration::from_secs(5)).expect("connect");
    wait_in_flight(&mut probe, 1);
    service.signal("TERM");
    // Once the service says it is draining (not ready), new work is refused with Busy at once.
    let start = Instant::now();
    while probe.status().expect("status while draining").ready {
        assert!(start.elapsed() < Duration::from_secs(5), "the service never started draining");
        std::thread::sleep(Duration::from_millis(5));
    }
    let t = Instant::now();
    let late = probe.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default());
    let e = late.expect_err("a request sent while draining must be refused");
    assert_eq!(e.status(), Some(StatusCode::Busy), "{e}");
    assert!(e.to_string().contains("shutting down"), "{e}");
    assert!(t.elapsed() < Duration::from_millis(500), "refused after {:?}", t.elapsed());
    drop(probe);
    let r = in_flight.join().expect("thread");
    assert!(r.is_ok(), "in-flight request was dropped: {r:?}\n{}", service.log());
    let status = service.wait_exit(Duration::from_secs(5)).expect("service exits after draining");
    assert!(status.success(), "exit {status:?}\n{}", service.log());
    assert!(env.iox_resources().is_empty(), "left behind: {:?}", env.iox_resources());
}

/// Past the drain timeout the service answers what is left, stops its pipeline without reading those
/// requests' shared memory after they are released, and exits non-zero; the waiting clients are told.
#[test]
fn requests_left_at_the_drain_timeout_are_answered_and_the_service_exits_nonzero() {
    let env = Env::new("drain-timeout");
    let mut service = env.start_service(&["--engine", "slow", "--slow-ms", "2500", "--drain-timeout", "1"]);
    let waiting: Vec<_> = (0..2)
        .map(|i| {
            let env = env.clone();
            std::thread::spawn(move || {
                let mut c = env.client(Duration::from_secs(20)).expect("connect");
                c.register(&cloud(10_000, i as f32), &cloud(10_000, 0.5), &RegisterOptions::default())
            })
        })
        .collect();
    let mut probe = env.client(Duration::from_secs(5)).expect("connect");
    wait_in_flight(&mut probe, 2);
    drop(probe);
    let t = Instant::now();
    service.signal("TERM");
    for w in waiting {
        let r = w.join().expect("thread");
        let e = r.expect_err("the slow engine cannot finish within the drain timeout");
        assert_eq!(e.status(), Some(StatusCode::Internal), "{e}");
        assert!(e.to_string().contains("stopped before finishing"), "{e}");
    }
    assert!(t.elapsed() < Duration::from_secs(4), "answered after {:?}", t.elapsed());
    let status = service.wait_exit(Duration::from_secs(10)).expect("service exits");
    assert!(!status.success(), "abandoned requests must make the exit status non-zero\n{}", service.log());
    assert!(service.log().contains("were still running"), "{}", service.log());
}
