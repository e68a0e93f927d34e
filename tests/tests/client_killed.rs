//! A client killed mid-request: the service keeps serving and nothing leaks.

use cofinet_ipc_client::RegisterOptions;
use cofinet_tests::{Env, Proc, cloud};
use std::time::{Duration, Instant};

#[test]
fn killed_client_leaves_nothing_behind() {
    let env = Env::new("killed");
    let service = env.start_service(&["--engine", "slow", "--slow-ms", "300"]);
    // Warm up: one complete client process, so the baseline holds every service-side resource.
    let run_client = |wait: bool| {
        let mut p = Proc::new(
            env.command("t-client")
                .args(["--timeout", "10", "--no-spawn", "register", "--demo", "--seed", "3"])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .expect("start t-client"),
        );
        if wait {
            let s = p.wait_exit(Duration::from_secs(20)).expect("client finishes");
            assert!(s.success(), "warm-up client failed\n{}", service.log());
        }
        p
    };
    drop(run_client(true));
    let baseline = env.iox_resources();

    for _ in 0..3 {
        let mut victim = run_client(false);
        // Kill it while its request is in the slow engine.
        let start = Instant::now();
        let mut probe = env.client(Duration::from_secs(5)).expect("connect");
        while probe.status().expect("status").queue_depth == 0 {
            assert!(start.elapsed() < Duration::from_secs(10), "the victim's request never arrived");
            std::thread::sleep(Duration::from_millis(5));
        }
        drop(probe);
        victim.kill();
    }

    // Dead-node cleanup runs every 100 ms in the service: the resources return to the baseline (the wait is
    // generous because a loaded 2-core CI machine can delay the housekeeping tick by seconds).
    let start = Instant::now();
    loop {
        let now = env.iox_resources();
        if now.len() <= baseline.len() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "iceoryx2 resources grew from {} to {}:\n{:#?}\nbaseline {:#?}",
            baseline.len(),
            now.len(),
            now,
            baseline
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // The service still serves.
    let mut c = env.client(Duration::from_secs(5)).expect("connect");
    let r = c.register(&cloud(20, 0.0), &cloud(20, 2.0), &RegisterOptions::default());
    assert!(r.is_ok(), "{r:?}\n{}", service.log());
    drop(c);

    // (Dead nodes are removed by the service's housekeeping tick, and also by iceoryx2 itself whenever a
    // node is created or dropped: the log need not show who did it.)
}

/// A client that SIGKILLs itself right after sending 2 x 500,000 points (`t-send-and-die`): the service,
/// which needs a wake-up and then milliseconds to copy that request out of shared memory, reads the
/// memory of a client that is already dead. It processes the request (counted, answered to nobody) and
/// goes on serving.
#[test]
fn a_client_dead_before_its_points_are_read_is_processed_and_the_service_serves() {
    let env = Env::new("dead-read");
    let service = env.start_service(&["--engine", "echo"]);
    let mut probe = cofinet_ipc_client::Client::probe(env.client_options(Duration::from_secs(10))).expect("probe");
    for i in 1..=3u64 {
        let mut victim = Proc::new(
            env.command("t-send-and-die")
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("start t-send-and-die"),
        );
        let status = victim.wait_exit(Duration::from_secs(30)).expect("the victim ends");
        let (_, err) = victim.output();
        assert_eq!(std::os::unix::process::ExitStatusExt::signal(&status), Some(9), "{status:?} {err}");
        // Its request was received and processed: ok (answered to nobody) or failed as gone.
        let start = Instant::now();
        loop {
            let s = probe.status().expect("status");
            if s.requests_ok + s.requests_failed >= i {
                break;
            }
            assert!(start.elapsed() < Duration::from_secs(20), "request {i} never processed\n{}", service.log());
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let mut c = env.client(Duration::from_secs(10)).expect("connect");
    let r = c.register(&cloud(20, 0.0), &cloud(20, 2.0), &RegisterOptions::default());
    assert!(r.is_ok(), "{r:?}\n{}", service.log());
}
