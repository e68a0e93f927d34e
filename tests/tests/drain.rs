//! SIGTERM drains in-flight requests and exits cleanly.

use cofinet_client::{RegisterOptions, StatusCode};
use cofinet_tests::{Env, cloud};
use std::time::{Duration, Instant};

#[test]
fn sigterm_answers_in_flight_requests_then_exits_zero() {
    let env = Env::new("drain");
    let mut service = env.start_service(&["--engine", "slow", "--slow-ms", "600"]);
    let env2 = env.clone();
    let in_flight = std::thread::spawn(move || {
        let mut c = env2.client(Duration::from_secs(10)).expect("connect");
        c.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default())
    });
    let mut probe = env.client(Duration::from_secs(5)).expect("connect");
    let start = Instant::now();
    while probe.status().expect("status").queue_depth == 0 {
        assert!(start.elapsed() < Duration::from_secs(5), "request never arrived");
        std::thread::sleep(Duration::from_millis(5));
    }
    service.signal("TERM");
    // While draining, new work is refused with Busy rather than left hanging.
    let late = probe.register(&cloud(10, 0.0), &cloud(10, 0.5), &RegisterOptions::default());
    if let Err(e) = &late {
        assert!(e.status() == Some(StatusCode::Busy) || e.status().is_none(), "{e}");
    }
    drop(probe);
    let r = in_flight.join().expect("thread");
    assert!(r.is_ok(), "in-flight request was dropped: {r:?}\n{}", service.log());
    let status = service.wait_exit(Duration::from_secs(5)).expect("service exits after draining");
    assert!(status.success(), "exit {status:?}\n{}", service.log());
    assert!(env.iox_resources().is_empty(), "left behind: {:?}", env.iox_resources());
}
