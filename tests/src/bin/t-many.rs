//! Holds `N` clients of the service, each with one request in flight, until it is killed: for the test of
//! many clients SIGKILLed with requests in flight. Prints `sent N` once every request is out; the namespace
//! comes from `COFINET_SERVICE_PREFIX` and `COFINET_IOX2_PREFIX`, as for `t-client`.

use cofinet_ipc_client::{Client, ClientOptions, RegisterOptions};
use std::process::ExitCode;
use std::sync::{Arc, Barrier};
use std::time::Duration;

fn main() -> ExitCode {
    let Some(n) = std::env::args().nth(1).and_then(|a| a.parse::<usize>().ok()) else {
        eprintln!("usage: t-many N");
        return ExitCode::FAILURE;
    };
    let options = ClientOptions {
        prefix: std::env::var("COFINET_SERVICE_PREFIX").ok(),
        iox_prefix: std::env::var("COFINET_IOX2_PREFIX").ok(),
        timeout: Duration::from_secs(600),
        initial_points: 64,
        ..ClientOptions::default()
    };
    let connected = Arc::new(Barrier::new(n + 1));
    let workers: Vec<_> = (0..n)
        .map(|i| {
            let (options, connected) = (options.clone(), connected.clone());
            std::thread::spawn(move || {
                let client = Client::connect(options);
                connected.wait();
                let mut client = client.map_err(|e| format!("client {i}: {e}"))?;
                let cloud = cofinet_tests::cloud(10, i as f32);
                client
                    .register(&cloud, &cofinet_tests::cloud(10, 0.5), &RegisterOptions::default())
                    .map(|_| ())
                    .map_err(|e| format!("client {i}: {e}"))
            })
        })
        .collect();
    connected.wait();
    println!("sent {n}");
    for w in workers {
        if let Ok(Err(e)) = w.join() {
            eprintln!("t-many: {e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
