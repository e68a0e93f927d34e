//! A client that dies with its request unread: it sends a request of 2 x N points (`t-send-and-die [N]`,
//! 500,000 by default) on iceoryx2 directly, wakes the service and SIGKILLs itself at once. The service
//! needs milliseconds to copy that many points out of shared memory and a wake-up before it starts, so the
//! client is dead before the copy ends: the service reads the memory of a dead client. Exits only on error.

use cofinet_tests::raw::RawPorts;
use std::process::ExitCode;

fn run(points: u32) -> Result<(), String> {
    let e = |what: &'static str| move |err: &dyn std::fmt::Debug| format!("{what}: {err:?}");
    let floats = 6 * points as usize;
    let ports = RawPorts::open(floats)?;
    // A spread cloud (the service's checks accept it): a line of points, the target shifted.
    let request = ports.request(floats, (points, points), |i| (i / 3) as f32 * 1e-3 + (i % 3) as f32)?;
    let _pending = request.send().map_err(|x| e("send")(&x))?;
    ports.wake.notify().map_err(|x| e("notify")(&x))?;
    // SAFETY: kill(2) on this process; nothing runs after it.
    unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
    Err("still alive after SIGKILL".into())
}

fn main() -> ExitCode {
    let Some(points) = cofinet_tests::raw::points_arg(500_000) else {
        eprintln!("usage: t-send-and-die [POINTS]");
        return ExitCode::FAILURE;
    };
    if let Err(e) = run(points) {
        eprintln!("t-send-and-die: {e}");
    }
    ExitCode::FAILURE
}
