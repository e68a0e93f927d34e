//! The service on the wgpu backend, end to end: started with `--device gpu`, it reports the wgpu device in
//! `cofinet-client status --json` and registers the demo pair as the CPU does. Ignored in a plain
//! `cargo test` (it needs a GPU adapter); `.ci/run` installs lavapipe and runs it with
//! `cargo test --workspace --features gpu -- --ignored gpu_`.

use cofinet_tests::{Env, Proc};
use std::process::Stdio;
use std::time::Duration;

fn client_json(env: &Env, args: &[&str], timeout: Duration) -> serde_json::Value {
    let mut p = Proc::new(
        env.command("t-client")
            .args(["--no-spawn", "--timeout", &timeout.as_secs().to_string()])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start t-client"),
    );
    assert!(p.wait_exit(timeout + Duration::from_secs(10)).is_some(), "t-client {args:?} hangs");
    let (out, err) = p.output();
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("t-client {args:?}: {e}: {out} {err}"))
}

#[test]
#[ignore = "needs a GPU adapter: .ci/run runs it on lavapipe (cargo test --workspace --features gpu -- --ignored gpu_)"]
fn gpu_service_reports_wgpu_and_registers_the_demo_pair() {
    let env = Env::new("gpu");
    let service = env.start_service(&["--engine", "model", "--device", "gpu"]);
    let status = client_json(&env, &["status", "--json"], Duration::from_secs(10));
    let device = status["device"].as_str().unwrap_or_default().to_string();
    assert!(device.starts_with("gpu (wgpu/"), "status reports {device:?}: {status}");
    let seed = 11;
    let v = client_json(&env, &["register", "--demo", "--json", "--seed", &seed.to_string()], Duration::from_secs(600));
    assert_eq!(v["service"]["device"].as_str(), Some(device.as_str()), "{v}");
    // The demo's own ground truth: the client reports the pose errors against it.
    let (rre, rte) = (v["demo"]["rre_deg"].as_f64().expect("rre"), v["demo"]["rte_m"].as_f64().expect("rte"));
    eprintln!("wgpu ({device}): demo pair {seed} RRE {rre:.3} deg, RTE {rte:.4} m; log:\n{}", service.log());
    assert!(rre < 2.0 && rte < 0.05, "the GPU service's pose is off: RRE {rre} deg, RTE {rte} m");
    assert_eq!(v["confident"], true, "{v}");
}
