//! One iceoryx2 client port with several requests in flight at once (what the client library never does,
//! a raw client may): `t-burst K` sends K small valid requests back-to-back, then prints the status code of
//! each answer in order of request, one line: `0 0 1 1`. The namespace comes from
//! `COFINET_SERVICE_PREFIX` and `COFINET_IOX2_PREFIX`, as for `t-client`.

use cofinet_protocol::{Correspondence, RequestHeader, ResponseHeader, ServiceNames, iox_config};
use iceoryx2::prelude::*;
use std::process::ExitCode;
use std::time::{Duration, Instant};

fn run(k: usize) -> Result<String, String> {
    let e = |what: &'static str| move |err: &dyn std::fmt::Debug| format!("{what}: {err:?}");
    let names = ServiceNames::resolve(std::env::var("COFINET_SERVICE_PREFIX").ok().as_deref());
    let config = iox_config(std::env::var("COFINET_IOX2_PREFIX").ok().as_deref()).map_err(|x| e("config")(&x))?;
    let node = NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|x| e("node")(&x))?;
    let iox = |n: &str| ServiceNames::iox(n).map_err(|x| e("name")(&x));
    let register = node
        .service_builder(&iox(&names.register)?)
        .request_response::<[f32], [Correspondence]>()
        .request_user_header::<RequestHeader>()
        .response_user_header::<ResponseHeader>()
        .open()
        .map_err(|x| e("register service")(&x))?;
    let wake = node.service_builder(&iox(&names.wake)?).event().open().map_err(|x| e("wake")(&x))?;
    let reply = node.service_builder(&iox(&names.reply)?).event().open().map_err(|x| e("reply")(&x))?;
    let notifier = wake.notifier_builder().create().map_err(|x| e("notifier")(&x))?;
    let listener = reply.listener_builder().create().map_err(|x| e("listener")(&x))?;
    let client = register.client_builder().initial_max_slice_len(60).create().map_err(|x| e("client")(&x))?;
    let mut pending = Vec::with_capacity(k);
    for i in 0..k {
        let request = client.loan_slice_uninit(60).map_err(|x| e("loan")(&x))?;
        let mut request = request;
        let mut header = RequestHeader::new(i as u64 + 1, 10, 10);
        header.reply_to = listener.id().value();
        *request.user_header_mut() = header;
        let request = request.write_from_fn(|j| (j % 3) as f32 + (j / 3) as f32 * 0.1);
        pending.push(request.send().map_err(|x| e("send")(&x))?);
        notifier.notify().map_err(|x| e("notify")(&x))?;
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
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(20));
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
