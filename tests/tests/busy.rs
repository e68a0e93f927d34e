//! A full queue answers Busy at once.

use cofinet_ipc_client::{RegisterOptions, StatusCode};
use cofinet_tests::{Env, cloud, wait_in_flight};
use std::time::{Duration, Instant};

#[test]
fn full_queue_answers_busy_immediately() {
    let env = Env::new("busy");
    let _service = env.start_service(&["--engine", "slow", "--slow-ms", "1500", "--queue-depth", "1"]);
    let opts = RegisterOptions::default();
    let occupant = env.occupy();
    let mut client = env.client(Duration::from_secs(10)).expect("connect");
    // Wait until the occupant's request is in flight.
    wait_in_flight(&mut client, 1);
    let t = Instant::now();
    let err = client.register(&cloud(10, 0.0), &cloud(10, 0.5), &opts).expect_err("busy");
    let took = t.elapsed();
    assert_eq!(err.status(), Some(StatusCode::Busy), "{err}");
    assert!(took < Duration::from_millis(500), "Busy took {took:?}");
    let first = occupant.join().expect("occupant thread");
    assert!(first.is_ok(), "{first:?}");
    assert_eq!(client.status().expect("status").requests_busy, 1);
}
