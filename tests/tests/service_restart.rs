//! The service killed with SIGKILL and restarted: clients get a clear error within their timeout, then
//! work again against the new service.

use cofinet_ipc_client::{ClientError, RegisterOptions};
use cofinet_tests::{Env, cloud};
use std::time::{Duration, Instant};

#[test]
fn sigkilled_service_restarts_and_clients_recover() {
    let env = Env::new("restart");
    let mut first = env.start_service(&[]);
    let timeout = Duration::from_millis(800);
    let mut client = env.client(timeout).expect("connect");
    let (src, tgt) = (cloud(30, 0.0), cloud(30, 0.25));
    let opts = RegisterOptions::default();
    client.register(&src, &tgt, &opts).expect("first service answers");

    first.kill();
    let t = Instant::now();
    let err = client.register(&src, &tgt, &opts).expect_err("no service");
    let took = t.elapsed();
    assert!(
        matches!(err, ClientError::Timeout { .. } | ClientError::Disconnected { .. } | ClientError::NotRunning { .. }),
        "{err:?}"
    );
    assert!(took < timeout + Duration::from_millis(500), "error after {took:?}");
    assert!(
        err.to_string().contains(&format!("restart/register/v{}", cofinet_protocol::PROTOCOL_VERSION)),
        "the error names the service: {err}"
    );

    let second = env.start_service(&[]);
    let start = Instant::now();
    let r = loop {
        match client.register(&src, &tgt, &opts) {
            Ok(r) => break r,
            Err(e) => assert!(start.elapsed() < Duration::from_secs(10), "{e}\n{}", second.log()),
        }
    };
    assert!((r.transform[0][3] - 0.25).abs() < 1e-6);
    assert!(client.status().expect("status").ready);
}
