//! A hostile client on iceoryx2 directly: it loans a request of 9 floats, writes a cofinet header for
//! 2 x N points (`t-overstated [N]`, 100,000 by default), then raises the element count in iceoryx2's own
//! request header (which the client writes and the service reads) to 6 N before sending, so that the
//! payload the service sees runs far past the client's data segment. Prints the answer's status code (or
//! `no answer`).

use cofinet_tests::raw::RawPorts;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The floats actually loaned.
const LOANED: usize = 9;

fn run(points: u32) -> Result<String, String> {
    let claimed = 6 * u64::from(points);
    let e = |what: &'static str| move |err: &dyn std::fmt::Debug| format!("{what}: {err:?}");
    let ports = RawPorts::open(LOANED)?;
    let request = ports.request(LOANED, (points, points), |_| 1.0)?;
    // The count in iceoryx2's header: the one 8-byte word that holds the loaned length.
    let base = std::ptr::from_ref(request.header()).cast::<u8>().cast_mut();
    let size = std::mem::size_of_val(request.header());
    let words: Vec<usize> = (0..size / 8)
        // SAFETY: reads within the header, 8-aligned as the header is.
        .filter(|&w| unsafe { base.add(8 * w).cast::<u64>().read_unaligned() } == LOANED as u64)
        .collect();
    let [word] = words[..] else { return Err(format!("{} words of the header hold {LOANED}", words.len())) };
    // SAFETY: writes one word inside the header of our own loaned request.
    unsafe { base.add(8 * word).cast::<u64>().write_unaligned(claimed) };
    let pending = request.send().map_err(|x| e("send")(&x))?;
    ports.wake.notify().map_err(|x| e("notify")(&x))?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if let Some(r) = pending.receive().map_err(|x| e("receive")(&x))? {
            let h = r.user_header();
            return Ok(format!("status {} {}", h.status, h.message.as_str()));
        }
        if !pending.is_connected() {
            return Ok("no answer: disconnected".into());
        }
        let _ = ports.reply.timed_wait(|_| {}, Duration::from_millis(50));
    }
    Ok("no answer".into())
}

fn main() -> ExitCode {
    let Some(points) = cofinet_tests::raw::points_arg(100_000) else {
        eprintln!("usage: t-overstated [POINTS]");
        return ExitCode::FAILURE;
    };
    match run(points) {
        Ok(line) => {
            println!("{line}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("t-overstated: {e}");
            ExitCode::FAILURE
        }
    }
}
