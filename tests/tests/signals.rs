//! Signals that interrupt the service's wait (a pause and resume, a debugger attaching) do not stop it;
//! SIGINT does, cleanly.

use cofinet_ipc_client::RegisterOptions;
use cofinet_tests::{Env, cloud};
use std::time::Duration;

#[test]
fn stop_and_continue_leave_the_service_serving_and_sigint_stops_it() {
    let env = Env::new("signals");
    let mut service = env.start_service(&["--engine", "echo"]);
    let mut client = env.client(Duration::from_secs(5)).expect("connect");
    let (src, tgt) = (cloud(30, 0.0), cloud(30, 0.25));
    client.register(&src, &tgt, &RegisterOptions::default()).expect("answers before");
    for _ in 0..3 {
        service.signal("STOP");
        std::thread::sleep(Duration::from_millis(100));
        service.signal("CONT");
        std::thread::sleep(Duration::from_millis(100));
    }
    let r = client.register(&src, &tgt, &RegisterOptions::default());
    assert!(r.is_ok(), "the service stopped on SIGSTOP/SIGCONT: {r:?}\n{}", service.log());
    assert!(service.wait_exit(Duration::from_millis(200)).is_none(), "still running");
    service.signal("INT");
    let status = service.wait_exit(Duration::from_secs(5)).expect("SIGINT stops the service");
    assert!(status.success(), "exit {status:?}\n{}", service.log());
}

/// Back-to-back requests keep the server loop polling (few waits on the WaitSet, where SIGTERM is seen);
/// SIGTERM still stops it promptly and cleanly. (The loop also leaves its polling at every housekeeping
/// tick, so this holds however tightly the requests follow each other; here they leave gaps too.)
#[test]
fn sigterm_stops_a_service_under_back_to_back_requests() {
    let env = Env::new("signals-load");
    let mut service = env.start_service(&["--engine", "echo"]);
    let options = env.client_options(Duration::from_secs(5));
    let (src, tgt) = (cloud(30, 0.0), cloud(30, 0.25));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    // Clients are not Send: this one lives on the load thread.
    let load = std::thread::spawn(move || {
        let mut client = cofinet_ipc_client::Client::connect(options).expect("connect");
        let mut ok = 0usize;
        while !flag.load(std::sync::atomic::Ordering::Relaxed) {
            match client.register(&src, &tgt, &RegisterOptions::default()) {
                Ok(_) => ok += 1,
                Err(_) => break, // the service went away or answered Busy while draining
            }
        }
        ok
    });
    std::thread::sleep(Duration::from_millis(500));
    service.signal("TERM");
    let status = service.wait_exit(Duration::from_secs(3));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let ok = load.join().expect("load thread");
    let status =
        status.unwrap_or_else(|| panic!("SIGTERM under load did not stop the service within 3 s\n{}", service.log()));
    assert!(status.success(), "exit {status:?}\n{}", service.log());
    assert!(ok > 10, "only {ok} requests answered before SIGTERM");
}
