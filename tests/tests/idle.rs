//! A waiting service costs (almost) nothing: at most 10 ms of CPU in 10 idle seconds, with the model engine
//! loaded and the default housekeeping interval. On the CPU device in every test run; with `--device auto`
//! where a Vulkan driver exists (`.ci/run`'s GPU step, on lavapipe: the adapter probe must leave nothing
//! running); and with a client that stays connected between its requests, as a SLAM front-end does.

use cofinet_ipc_client::RegisterOptions;
use cofinet_tests::{Env, Proc, cloud};
use std::time::Duration;

/// CPU time of every thread of `pid` so far (`/proc/PID/task/*/schedstat`, nanoseconds on the CPU).
fn cpu_ns(pid: u32) -> u64 {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).expect("/proc task dir");
    tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

/// The CPU the service uses in 10 s after it is ready and has answered one status query.
fn idle_cost(device: &str) -> (Duration, Proc) {
    let env = Env::new(&format!("idle-{device}"));
    let service = env.start_service(&["--engine", "model", "--device", device, "--housekeeping-ms", "1000"]);
    env.wait_ready(&service, Duration::from_secs(120));
    // Let start-up work (the weights' first touch, the probe's threads winding down) settle.
    std::thread::sleep(Duration::from_secs(2));
    let before = cpu_ns(service.pid());
    std::thread::sleep(Duration::from_secs(10));
    let used = Duration::from_nanos(cpu_ns(service.pid()) - before);
    (used, service)
}

#[test]
fn a_waiting_service_on_the_cpu_costs_nothing() {
    let (used, service) = idle_cost("cpu");
    assert!(used <= Duration::from_millis(10), "{used:?} of CPU in 10 idle seconds\n{}", service.log());
}

#[test]
#[ignore = "needs a Vulkan driver: .ci/run runs it on lavapipe (cargo test --workspace --features gpu -- --ignored gpu_)"]
fn gpu_a_waiting_service_with_device_auto_costs_nothing() {
    let (used, service) = idle_cost("auto");
    assert!(used <= Duration::from_millis(10), "{used:?} of CPU in 10 idle seconds\n{}", service.log());
}

#[test]
fn a_service_waiting_on_a_connected_client_costs_nothing() {
    let env = Env::new("idle-connected");
    let service = env.start_service(&["--engine", "echo", "--housekeeping-ms", "1000"]);
    let mut client = env.client(Duration::from_secs(10)).expect("connect");
    let r = client.register(&cloud(50, 0.0), &cloud(50, 1.0), &RegisterOptions::default());
    assert!(r.is_ok(), "{r:?}\n{}", service.log());
    // Past the polling and the watch's busy pace (two housekeeping intervals after the last request).
    std::thread::sleep(Duration::from_secs(3));
    let before = cpu_ns(service.pid());
    std::thread::sleep(Duration::from_secs(10));
    let used = Duration::from_nanos(cpu_ns(service.pid()) - before);
    assert!(
        used <= Duration::from_millis(10),
        "{used:?} of CPU in 10 seconds with a client connected\n{}",
        service.log()
    );
    drop(client);
}
