//! `cofinet-client register` starts a service when none runs (unless `--no-spawn`).

use cofinet_tests::{Env, Proc, bin};
use std::process::Stdio;
use std::time::Duration;

#[test]
fn register_spawns_a_service_and_no_spawn_refuses() {
    let env = Env::new("spawn");
    let run = |extra: &[&str], register: &[&str]| {
        let mut p = Proc::new(
            env.command("t-client")
                .env("COFINET_SERVICE_BIN", bin("t-service"))
                .args(["--timeout", "20"])
                .args(extra)
                .args(["register", "--demo", "--json"])
                .args(register)
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start t-client"),
        );
        let status = p.wait_exit(Duration::from_secs(40)).expect("client finishes");
        (status, p.output())
    };
    let (status, (_, err)) = run(&["--no-spawn"], &[]);
    assert!(!status.success());
    assert!(err.contains("no cofinet service is running"), "{err}");

    let (status, (out, err)) = run(&[], &[]);
    assert!(status.success(), "{err}");
    assert!(err.contains("started") && err.contains("in the background"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["service"]["spawned"], true);
    let pid = v["service"]["pid"].as_u64().expect("pid");

    // The spawned service is reused (and the aligned pair written: a coloured PLY, a PNG), then stopped.
    let dir = std::env::temp_dir().join(format!("cofinet-spawn-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (ply, png) = (dir.join("aligned.ply"), dir.join("aligned.png"));
    let (status, (out, err)) =
        run(&["--no-spawn"], &["--save-aligned", ply.to_str().expect("utf-8"), "--png", png.to_str().expect("utf-8")]);
    assert!(status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["service"]["pid"].as_u64(), Some(pid));
    let demo = cofinet_tests::pair(v["demo"]["seed"].as_u64().expect("demo seed"));
    let points = cofinet_io::read_ply(&ply).expect("aligned PLY");
    assert_eq!(points.len(), demo.src.len() + demo.tgt.len());
    assert_eq!(points[demo.src.len()..], demo.tgt[..], "the target follows the aligned source, unmoved");
    let bytes = std::fs::read(&ply).expect("aligned PLY");
    let header = String::from_utf8_lossy(&bytes[..400.min(bytes.len())]);
    assert!(header.contains("property uchar red") && header.contains("property uchar blue"), "{header}");
    // The last vertex (a target point) is blue, the first (a source point) orange.
    assert_eq!(bytes[bytes.len() - 3..], [31, 119, 180]);
    let body = bytes.windows(11).position(|w| w == b"end_header\n").expect("end_header") + 11;
    assert_eq!(bytes[body + 12..body + 15], [255, 127, 14]);
    assert!(std::fs::metadata(&png).expect("PNG").len() > 10_000);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::process::Command::new("kill").arg("-TERM").arg(pid.to_string()).status();
    let start = std::time::Instant::now();
    // Gone, or a zombie (its parent, the first t-client, has exited; PID 1 may not reap here).
    let alive = || std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| !s.contains(") Z "));
    while alive() {
        assert!(start.elapsed() < Duration::from_secs(5), "spawned service did not stop");
        std::thread::sleep(Duration::from_millis(20));
    }
}
