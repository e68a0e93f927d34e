//! A SLAM front-end, as a robotics stack would wire one: scans arrive at a fixed rate, each is registered
//! onto the previous one through the cofinet service, and a scan that arrives while the previous answer is
//! still out is skipped (a real-time front-end does not queue behind itself). N producer processes do this
//! at once, as N sensors on one machine would.
//!
//! ```sh
//! cargo run --example slam_frontend -- DIR --rate 5 --producers 2
//! ```
//! DIR holds the scans (ply, pcd, KITTI bin, npy), taken in natural file order. Needs a running service
//! (`cofinet-service`, or any `cofinet-client register` started one).

use cofinet_ipc_client::{Client, ClientOptions, RegisterOptions};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

struct Args {
    dir: PathBuf,
    rate_hz: f64,
    producers: usize,
    child: Option<usize>,
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut a = Args { dir: PathBuf::new(), rate_hz: 5.0, producers: 1, child: None };
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match arg.as_str() {
            "--rate" => a.rate_hz = value("--rate")?.parse().map_err(|e| format!("--rate: {e}"))?,
            "--producers" => a.producers = value("--producers")?.parse().map_err(|e| format!("--producers: {e}"))?,
            "--child" => a.child = Some(value("--child")?.parse().map_err(|e| format!("--child: {e}"))?),
            _ => a.dir = PathBuf::from(arg),
        }
    }
    if a.dir.as_os_str().is_empty() || a.rate_hz <= 0.0 {
        return Err("usage: slam_frontend DIR [--rate HZ] [--producers N]".into());
    }
    Ok(a)
}

/// One producer: publishes the scans at the rate, skipping any that arrive while an answer is out.
fn produce(args: &Args, id: usize) -> Result<(), String> {
    let scans = cofinet_ipc_client::odometry::list_scans(&args.dir)?;
    let clouds: Vec<Vec<[f32; 3]>> =
        scans.iter().map(|p| cofinet_io::read_points(p).map_err(|e| e.to_string())).collect::<Result<_, _>>()?;
    let busy = Arc::new(AtomicBool::new(false));
    let (work_tx, work_rx) = mpsc::channel::<(Vec<[f32; 3]>, Vec<[f32; 3]>, Instant)>();
    let (done_tx, done_rx) = mpsc::channel::<(f64, bool)>();
    let worker_busy = busy.clone();
    let worker = std::thread::spawn(move || {
        // A client is not Send (iceoryx2 ports): the thread that registers connects it.
        let Ok(mut client) = Client::connect(ClientOptions::default()) else {
            eprintln!("slam_frontend: no cofinet service is running");
            return;
        };
        for (src, tgt, sent) in work_rx {
            let confident = client.register(&src, &tgt, &RegisterOptions::default()).is_ok_and(|r| r.confident);
            let _ = done_tx.send((sent.elapsed().as_secs_f64() * 1e3, confident));
            worker_busy.store(false, Ordering::Release);
        }
    });
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let (start, mut skipped, mut previous) = (Instant::now(), 0, 0);
    for i in 1..clouds.len() {
        std::thread::sleep((start + period * i as u32).saturating_duration_since(Instant::now()));
        if busy.swap(true, Ordering::AcqRel) {
            skipped += 1; // the answer for the last scan is not back: drop this one
            continue;
        }
        let _ = work_tx.send((clouds[i].clone(), clouds[previous].clone(), Instant::now()));
        previous = i;
    }
    drop(work_tx);
    let _ = worker.join();
    let mut latencies: Vec<(f64, bool)> = done_rx.iter().collect();
    latencies.sort_by(|a, b| a.0.total_cmp(&b.0));
    let at = |q: f64| latencies.get(((latencies.len() as f64 - 1.0) * q).round() as usize).map_or(0.0, |l| l.0);
    println!(
        "producer {id}: {} scans at {} Hz: {} registered ({} confident), {skipped} skipped; latency p50 {:.0} ms, p99 {:.0} ms",
        clouds.len(),
        args.rate_hz,
        latencies.len(),
        latencies.iter().filter(|l| l.1).count(),
        at(0.5),
        at(0.99)
    );
    Ok(())
}

fn main() -> std::process::ExitCode {
    let result = parse().and_then(|args| match args.child {
        Some(id) => produce(&args, id),
        None => {
            // The parent starts the producers as processes of this same program and waits for them.
            let exe = std::env::current_exe().map_err(|e| e.to_string())?;
            let children: Vec<_> = (0..args.producers.max(1))
                .map(|k| {
                    std::process::Command::new(&exe)
                        .arg(&args.dir)
                        .args(["--rate", &args.rate_hz.to_string(), "--child", &k.to_string()])
                        .spawn()
                        .map_err(|e| e.to_string())
                })
                .collect::<Result<_, _>>()?;
            let failed = children
                .into_iter()
                .map(std::process::Child::wait_with_output)
                .filter(|o| !matches!(o, Ok(o) if o.status.success()))
                .count();
            if failed == 0 { Ok(()) } else { Err(format!("{failed} producer(s) failed")) }
        }
    });
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("slam_frontend: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
