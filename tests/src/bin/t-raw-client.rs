//! A client process that sends the demo pair of a seed under fixed request ids (`register_raw`), so that
//! several processes can send the same ids at once. `t-raw-client SEED COUNT [TIMEOUT_S]` uses the ids
//! 1..=COUNT, waits at most TIMEOUT_S (default 180) for each answer and prints one JSON line per answer:
//! `{"request_id": .., "transform": [[..]; 4]}`; the namespace comes from `COFINET_SERVICE_PREFIX` and
//! `COFINET_IOX2_PREFIX`, as for `t-client`.

use cofinet_ipc_client::{Client, ClientOptions};
use cofinet_protocol::RequestHeader;
use std::process::ExitCode;
use std::time::Duration;

fn run(seed: u64, count: u64, timeout_s: u64) -> Result<(), String> {
    let options = ClientOptions {
        prefix: std::env::var("COFINET_SERVICE_PREFIX").ok(),
        iox_prefix: std::env::var("COFINET_IOX2_PREFIX").ok(),
        timeout: Duration::from_secs(timeout_s),
        ..ClientOptions::default()
    };
    let mut client = Client::connect(options).map_err(|e| format!("connecting: {e}"))?;
    let p = cofinet_tests::pair(seed);
    let payload: Vec<f32> = p.src.iter().chain(&p.tgt).flatten().copied().collect();
    let (n_src, n_tgt) = (p.src.len() as u32, p.tgt.len() as u32);
    for id in 1..=count {
        let r = client
            .register_raw(RequestHeader::new(id, n_src, n_tgt), &payload)
            .map_err(|e| format!("request {id}: {e}"))?;
        println!("{}", serde_json::json!({ "request_id": r.request_id, "transform": r.transform }));
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<u64> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let (seed, count, timeout_s) = match args[..] {
        [seed, count] => (seed, count, 180),
        [seed, count, timeout_s] => (seed, count, timeout_s),
        _ => {
            eprintln!("usage: t-raw-client SEED COUNT [TIMEOUT_S]");
            return ExitCode::FAILURE;
        }
    };
    match run(seed, count, timeout_s) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("t-raw-client: {e}");
            ExitCode::FAILURE
        }
    }
}
