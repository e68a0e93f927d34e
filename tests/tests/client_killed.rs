//! A client killed mid-request: the service keeps serving and nothing leaks.

use cofinet_client::RegisterOptions;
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
