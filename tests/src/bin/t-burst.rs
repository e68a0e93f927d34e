//! One iceoryx2 client port with several requests in flight at once (what the client library never does,
//! a raw client may): `t-burst K` sends K small valid requests back-to-back, then prints the status code of
//! each answer in order of request, one line: `0 0 1 1`.

use cofinet_protocol::RequestHeader;
use cofinet_tests::raw::RawPorts;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn run(k: usize) -> Result<String, String> {
    let e = |what: &'static str| move |err: &dyn std::fmt::Debug| format!("{what}: {err:?}");
    let ports = RawPorts::open(60)?;
    let mut pending = Vec::with_capacity(k);
    for i in 0..k {
        let mut request = ports.client.loan_slice_uninit(60).map_err(|x| e("loan")(&x))?;
        let mut header = RequestHeader::new(i as u64 + 1, 10, 10);
        header.reply_to = ports.reply_to();
        *request.user_header_mut() = header;
        let request = request.write_from_fn(|j| (j % 3) as f32 + (j / 3) as f32 * 0.1);
        pending.push(request.send().map_err(|x| e("send")(&x))?);
        ports.wake.notify().map_err(|x| e("notify")(&x))?;
    }
    let mut codes = Vec::with_capacity(k);
    let deadline = Instant::now() + Duration::from_secs(60);
    for p in &pending {
        loop {
            if let Some(r) = p.receive().map_err(|x| e("receive")(&x))? {
                codes.push(r.user_header().status.to_string());
                break;
            }
            if Instant::now() > deadline || !p.is_connected() {
                codes.push("none".into());
                break;
            }
            let _ = ports.reply.timed_wait(|_| {}, Duration::from_millis(20));
        }
    }
    Ok(codes.join(" "))
}

fn main() -> ExitCode {
    let Some(k) = std::env::args().nth(1).and_then(|a| a.parse::<usize>().ok()) else {
        eprintln!("usage: t-burst K");
        return ExitCode::FAILURE;
    };
    match run(k) {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("t-burst: {e}");
            ExitCode::FAILURE
        }
    }
}
