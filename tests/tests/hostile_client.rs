//! Clients that break the rules on purpose, on iceoryx2 directly: the service answers them and keeps
//! serving everyone else.

use cofinet_ipc_client::RegisterOptions;
use cofinet_tests::{Env, cloud};
use std::time::Duration;

/// A raw client that loans 9 floats and claims 600,000 in iceoryx2's own request header (the payload the
/// service sees then runs far past the client's data segment) is answered InvalidInput, and the service,
/// which would read unmapped memory otherwise, goes on serving.
#[test]
fn an_overstated_element_count_is_refused_not_read() {
    let env = Env::new("overstated");
    let mut service = env.start_service(&["--engine", "echo", "--max-points", "100000"]);
    let mut raw = cofinet_tests::Proc::new(
        env.command("t-overstated")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("start t-overstated"),
    );
    assert!(raw.wait_exit(Duration::from_secs(30)).is_some(), "t-overstated hangs");
    let (out, err) = raw.output();
    let invalid = cofinet_protocol::StatusCode::InvalidInput as u32;
    assert!(out.starts_with(&format!("status {invalid} ")), "{out:?} {err:?}");
    assert!(out.contains("shared memory"), "{out:?}");
    assert!(service.wait_exit(Duration::from_millis(200)).is_none(), "the service died: {}", service.log());
    let mut client = env.client(Duration::from_secs(10)).expect("connect after the hostile request");
    let r = client.register(&cloud(100, 0.0), &cloud(100, 0.5), &RegisterOptions::default()).expect("register");
    assert!((r.transform[0][3] - 0.5).abs() < 1e-6, "{:?}", r.transform);
}
