//! Signals that interrupt the service's wait (a pause and resume, a debugger attaching) do not stop it;
//! SIGINT does, cleanly.

use cofinet_client::RegisterOptions;
use cofinet_tests::{Env, cloud};
use std::time::Duration;

#[test]
fn stop_and_continue_leave_the_service_serving_and_sigint_stops_it() {
    let env = Env::new("signals");
    let mut service = env.start_service(&["--engine", "echo"]);
    let mut client = env.client(Duration::from_secs(5)).expect("connect");
    let (src, tgt) = (cloud(30, 0.0), cloud(30, 0.25));
    client
        .register(&src, &tgt, &RegisterOptions::default())
        .expect("answers before");
    for _ in 0..3 {
        service.signal("STOP");
        std::thread::sleep(Duration::from_millis(100));
        service.signal("CONT");
        std::thread::sleep(Duration::from_millis(100));
    }
    let r = client.register(&src, &tgt, &RegisterOptions::default());
    assert!(
        r.is_ok(),
        "the service stopped on SIGSTOP/SIGCONT: {r:?}\n{}",
        service.log()
    );
    assert!(
        service.wait_exit(Duration::from_millis(200)).is_none(),
        "still running"
    );
    service.signal("INT");
    let status = service
        .wait_exit(Duration::from_secs(5))
        .expect("SIGINT stops the service");
    assert!(status.success(), "exit {status:?}\n{}", service.log());
}
