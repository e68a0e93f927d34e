//! `stages`: per-stage breakdown of real requests from the service's response timings, plus what the
//! client sees on top (transport = round trip minus the engine's total).

use crate::child::Namespace;
use crate::data::{load_pair, stream_pairs};
use crate::error::{BenchError, client};
use crate::report::{Report, Row, stats};
use cofinet_ipc_client::{Client, RegisterOptions, StageTimings};
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Reads one stage's time.
type Field = fn(&StageTimings) -> u64;

/// Stage name and field, in pipeline order.
const STAGES: [(&str, Field); 11] = [
    ("pyramid (CPU, prepare thread)", |t| t.pyramid),
    ("upload", |t| t.upload),
    ("KPConv encoder", |t| t.encoder),
    ("coarse attention + Sinkhorn", |t| t.coarse),
    ("tau_c selection", |t| t.selection),
    ("decoder", |t| t.decoder),
    ("point-to-node + patches", |t| t.patches),
    ("fine Sinkhorn", |t| t.fine),
    ("extraction", |t| t.extraction),
    ("RANSAC + ICP (CPU, finish thread)", |t| t.ransac),
    ("engine total", |t| t.total),
];

/// Runs `n` requests (after one warm-up) through a model service and reports stage medians.
pub fn run(n: usize, device: &str) -> Result<Report, BenchError> {
    let n = n.max(1);
    let (specs, origin) = stream_pairs()?;
    let ns = Namespace::new("stages");
    let args: Vec<String> = ["--engine", "model", "--queue-depth", "4", "--idle-timeout", "900", "--device", device]
        .map(String::from)
        .to_vec();
    let _service = ns.start_service(&args, Duration::from_secs(180))?;
    let mut c = Client::connect(ns.client_options(Duration::from_secs(300), 320_000))
        .map_err(client("connecting to the model service"))?;
    let mut cache = HashMap::new();
    let mut samples = Vec::new();
    let mut points = Vec::new();
    for k in 0..=n {
        let pair = load_pair(&specs[k % specs.len()], &mut cache)?;
        let t = Instant::now();
        let r = c
            .register(&pair.src, &pair.tgt, &RegisterOptions::default())
            .map_err(client(format!("registering {}", pair.name)))?;
        let rtt_us = t.elapsed().as_secs_f64() * 1e6;
        if k > 0 {
            samples.push((r.timings, r.service_us as f64, rtt_us));
            points.push(pair.src.len() + pair.tgt.len());
        }
    }
    let ms = |f: &dyn Fn(&(StageTimings, f64, f64)) -> f64| stats(samples.iter().map(|s| f(s) / 1e3).collect());
    let row = |name: &str, (median_ms, min_ms): (f64, f64)| Row {
        name: name.into(),
        median_ms,
        min_ms,
        reference_ms: None,
        target_ms: None,
    };
    let mut rows: Vec<Row> = STAGES.iter().map(|(name, f)| row(name, ms(&|s| f(&s.0) as f64))).collect();
    rows.push(row("service bookkeeping (service time - engine total)", ms(&|s| s.1 - s.0.total as f64)));
    rows.push(row("transport (round trip - service time)", ms(&|s| s.2 - s.1)));
    rows.push(row("transport + bookkeeping (round trip - engine total)", ms(&|s| s.2 - s.0.total as f64)));
    rows.push(row("client round trip", ms(&|s| s.2)));
    let (mean_points, _) = stats(points.iter().map(|p| *p as f64).collect());
    Ok(Report {
        title: "stages: per-stage medians of real requests through the service".into(),
        facts: vec![
            ("input".into(), format!("{origin}; median {mean_points:.0} points per request (both clouds)")),
            ("requests".into(), format!("{n} after one warm-up, one at a time from one client (no queueing)")),
            (
                "service".into(),
                "model engine, shipped weights (indoor_light), CPU; the server loop in a child of this binary".into(),
            ),
            (
                "columns".into(),
                "median and min over the requests of each stage separately (the medians need not add up)".into(),
            ),
        ],
        rows,
        tables: Vec::new(),
    })
}
