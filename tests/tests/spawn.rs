//! `cofinet-client register` starts a service when none runs (unless `--no-spawn`).

use cofinet_tests::{Env, Proc, bin};
use std::process::Stdio;
use std::time::Duration;

#[test]
fn register_spawns_a_service_and_no_spawn_refuses() {
    let env = Env::new("spawn");
    let run = |extra: &[&str]| {
        let mut p = Proc::new(
            env.command("t-client")
                .env("COFINET_SERVICE_BIN", bin("t-service"))
                .args(["--timeout", "20"])
                .args(extra)
                .args(["register", "--demo", "--json"])
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start t-client"),
        );
        let status = p.wait_exit(Duration::from_secs(40)).expect("client finishes");
        (status, p.output())
    };
    let (status, (_, err)) = run(&["--no-spawn"]);
    assert!(!status.success());
    assert!(err.contains("no cofinet service is running"), "{err}");

    let (status, (out, err)) = run(&[]);
    assert!(status.success(), "{err}");
    assert!(err.contains("started") && err.contains("in the background"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["service"]["spawned"], true);
    let pid = v["service"]["pid"].as_u64().expect("pid");

    // The spawned service is reused, then stopped.
    let (status, (out, _)) = run(&["--no-spawn"]);
    assert!(status.success());
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["service"]["pid"].as_u64(), Some(pid));
    let _ = std::process::Command::new("kill").arg("-TERM").arg(pid.to_string()).status();
    let start = std::time::Instant::now();
    // Gone, or a zombie (its parent, the first t-client, has exited; PID 1 may not reap here).
    let alive = || std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "));
    while alive() {
        assert!(start.elapsed() < Duration::from_secs(5), "spawned service did not stop");
        std::thread::sleep(Duration::from_millis(20));
    }
}
