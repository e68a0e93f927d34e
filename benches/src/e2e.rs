//! `e2e`: the real service (model engine, shipped weights) under 1, 2, 4 and 8 producer processes in a
//! closed loop, then an open loop at a fixed rate; every request must get an answer.

use crate::child::Namespace;
use crate::data::{load_pair, stream_pairs};
use crate::error::{BenchError, client};
use crate::fleet::{self, FleetPlan, FleetResult};
use crate::latency::Percentiles;
use crate::plot::{self, COLOURS};
use crate::report::{Report, results_dir};
use crate::table::Table;
use cofinet_ipc_client::{Client, RegisterOptions};
use serde_json::json;
use std::collections::HashMap;
use std::time::Duration;

/// Producer counts of the closed loop.
pub const PRODUCERS: [usize; 4] = [1, 2, 4, 8];
/// Producers (and clients per producer) of the open loop.
const OPEN_PRODUCERS: usize = 8;
const OPEN_THREADS: usize = 1;

/// Which loops `e2e` runs.
#[derive(Debug, Clone, PartialEq)]
pub struct E2ePlan {
    /// Producer counts of the closed loop, in order.
    pub producers: Vec<usize>,
    /// Requests per producer of each closed loop (default: 10, or 2 with --quick and 3 for one producer).
    pub requests: Option<usize>,
    /// Open-loop rate, requests/s over the fleet (default: half the saturation throughput, the best
    /// closed-loop one); 0 skips the open loop.
    pub rate: Option<f64>,
}

/// Runs the e2e benchmark.
pub fn run(quick: bool, plan: &E2ePlan, device: &str) -> Result<Report, BenchError> {
    let (specs, origin) = stream_pairs()?;
    let ns = Namespace::new("e2e");
    let args: Vec<String> = ["--engine", "model", "--queue-depth", "16", "--idle-timeout", "900", "--device", device]
        .map(String::from)
        .to_vec();
    let _service = ns.start_service(&args, Duration::from_secs(180))?;
    let mut c = Client::connect(ns.client_options(Duration::from_secs(300), 320_000))
        .map_err(client("connecting to the model service"))?;
    let warm = load_pair(&specs[0], &mut HashMap::new())?;
    let first = c.register(&warm.src, &warm.tgt, &RegisterOptions::default()).map_err(client("the warm-up request"))?;

    let per = if quick { 2 } else { 10 };
    let mut runs: Vec<(String, FleetResult)> = Vec::new();
    for &p in &plan.producers {
        let requests = plan.requests.unwrap_or(if quick && p == 1 { 3 } else { per });
        let r = fleet::run(&ns, FleetPlan { producers: p, requests, rate: 0.0, threads: 1 })?;
        runs.push(("closed".into(), r));
    }
    let saturation = runs.iter().map(|(_, r)| r.throughput()).fold(0.0, f64::max);
    let rate = plan.rate.unwrap_or(0.5 * saturation);
    if rate > 0.0 {
        let requests = if quick { 3 } else { 15 };
        let open = FleetPlan { producers: OPEN_PRODUCERS, requests, rate, threads: OPEN_THREADS };
        runs.push((format!("open, {rate:.2} req/s"), fleet::run(&ns, open)?));
    }
    let status = c.status().map_err(client("asking the service's status"))?;

    let mut table = Table::new(
        "latency per request (send to answer), milliseconds",
        &[
            "loop",
            "producers",
            "requests",
            "ok",
            "busy",
            "rejected",
            "lost",
            "p50 ms",
            "p90 ms",
            "p99 ms",
            "max ms",
            "throughput req/s",
            "wall s",
        ],
    );
    let mut curves = Vec::new();
    let mut failures = Vec::new();
    for (mode, r) in &runs {
        let lat = r.ok_latencies_ms();
        let mut row = vec![
            json!(mode),
            json!(r.plan.producers),
            json!(r.expected()),
            json!(r.count("ok")),
            json!(r.count("busy")),
            json!(r.count("rejected")),
            json!(r.lost()),
        ];
        row.extend(crate::latency::cells(&Percentiles::of(&lat), 1.0));
        row.push(json!(r.throughput()));
        row.push(json!(r.wall_s()));
        table.push(row);
        curves.push(lat);
        failures.extend(r.failures.iter().cloned());
    }
    let sent: usize = runs.iter().map(|(_, r)| r.expected()).sum::<usize>() + 1;
    let x_max = curves.iter().flatten().copied().fold(0.0, f64::max);
    let tick = tick_ms(x_max);
    // The CPU's picture is e2e_cdf.png; another device's sits beside it, as its tables do.
    let png_name = if device == "cpu" { "e2e_cdf.png".to_string() } else { format!("e2e-{device}_cdf.png") };
    let png = results_dir().join(&png_name);
    std::fs::create_dir_all(results_dir()).map_err(crate::error::io("creating benches/results"))?;
    let labels: Vec<String> = runs.iter().map(|(m, r)| format!("{m}, {} producer(s)", r.plan.producers)).collect();
    plot::cdf(&png, &curves, &labels, tick)?;
    let legend: Vec<String> =
        labels.iter().zip(COLOURS.iter().cycle()).map(|(l, (c, _))| format!("{c}: {l}")).collect();
    table.caption = Some(format!(
        "![latency CDF]({png_name})\n\nCDF of the Ok latencies (x: 0 to {:.0} ms, grid every {tick:.0} ms; y: 0 to 1, grid at 0.5, 0.9, 0.99). Lines: {}. Closed loop: each producer sends its next request when the answer to the previous one came.{} Lost: no answer (timeout, disconnect, producer failure).",
        x_max * 1.05,
        legend.join("; "),
        match rate > 0.0 {
            true => format!(
                " Open loop: {OPEN_PRODUCERS} producers with {OPEN_THREADS} clients each send at fixed times; latency is counted from the scheduled time."
            ),
            false => " No open loop (--rate 0).".to_string(),
        }
    ));
    let mut facts = vec![
        ("input".into(), origin),
        ("producers".into(), "processes (this binary's hidden `producer` subcommand), one client each in the closed loop; producer i sends stream pairs i, i+P, i+2P, ...".into()),
        ("service".into(), format!("{} on {}, {}; queue depth 16; the server loop in a child of this binary", status.engine, status.device, status.weights)),
        ("warm-up".into(), format!("one request before the runs ({}, {:.0} ms)", warm.name, first.service_us as f64 / 1e3)),
        ("service's own count".into(), format!("{} ok, {} failed ({} busy) of {sent} sent", status.requests_ok, status.requests_failed, status.requests_busy)),
        ("mode".into(), match (plan.requests, quick) {
            (Some(n), _) => format!("--requests {n}: {n} request(s) per producer"),
            (None, true) => "--quick: 2-3 requests per producer (percentiles of so few are rough)".into(),
            (None, false) => "full: 10 requests per producer".into(),
        }),
    ];
    if !failures.is_empty() {
        facts.push(("producer failures".into(), failures.join("; ")));
    }
    Ok(Report {
        title: "e2e: model service under concurrent producers".into(),
        facts,
        rows: Vec::new(),
        tables: vec![table],
    })
}

/// A round grid step: about a tenth of `x_max`, 1, 2 or 5 times a power of ten.
fn tick_ms(x_max: f64) -> f64 {
    let raw = (x_max / 10.0).max(1.0);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|t| *t >= raw).unwrap_or(10.0 * p)
}
