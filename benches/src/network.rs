//! Per-stage times of one CoFiNet forward on the parity pair (random weights), on the CPU or the GPU, and
//! with `--reference DIR` the authors' code on the same pair, its runs alternating with ours.

use crate::data::{parity_pair, reference_dir};
use crate::error::BenchError;
use crate::reference::{ReferencePeer, ReferenceRun};
use crate::report::{Report, Row, peak_rss_mib, stats};
use cofinet_network::backend::{BackendError, DeviceChoice, select};
use cofinet_network::pipeline::{MatchSettings, StageTimings, match_points};
use cofinet_network::{CoFiNet, ModelConfig};

/// Runs the network benchmark on `device` (cpu, gpu or auto), beside `reference` when given.
pub fn run(reps: usize, device: &str, reference: Option<&ReferencePeer>) -> Result<Report, BenchError> {
    let choice: DeviceChoice = device.parse().map_err(|e: BackendError| BenchError::Data(e.to_string()))?;
    let selected = select(choice).map_err(|e| BenchError::Data(e.to_string()))?;
    let device = selected.device.clone();
    let pair = parity_pair().map_err(BenchError::Data)?;
    let mut model = CoFiNet::new(&ModelConfig::default(), 0, &device);
    let mut weights = "seeded random init".to_string();
    if let Some(dir) = reference_dir() {
        model = cofinet_network::checkpoint::load_pth(model, &dir.join("weights_random_seed0.pth"))
            .map_err(|e| BenchError::Data(e.to_string()))?;
        weights = "weights_random_seed0.pth".into();
    }
    let settings = MatchSettings::default();
    let _ = match_points(&model, &pair.src, &pair.tgt, &settings, &device); // warm-up
    let mut runs: Vec<(StageTimings, f64)> = Vec::new();
    let mut theirs: Vec<ReferenceRun> = Vec::new();
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let out = match_points(&model, &pair.src, &pair.tgt, &settings, &device);
        runs.push((out.timings, t.elapsed().as_secs_f64() * 1e3));
        if let Some(r) = reference {
            theirs.push(r.run_once()?);
        }
    }
    let median = |v: Vec<f64>| cofinet_geometry::eval::Percentiles::median(&v);
    let ref_pyramid = median(theirs.iter().map(|r| r.pyramid_ms).collect());
    let ref_forward = median(theirs.iter().map(|r| r.forward_ms).collect());
    let ref_total = median(theirs.iter().map(|r| r.pyramid_ms + r.forward_ms).collect());
    let stage = |f: fn(&StageTimings) -> u64| stats(runs.iter().map(|r| f(&r.0) as f64 / 1e3).collect());
    let row = |name: &str, (median_ms, min_ms): (f64, f64), reference_ms: Option<f64>| Row {
        name: name.into(),
        median_ms,
        min_ms,
        reference_ms,
        target_ms: None,
    };
    let total = stats(runs.iter().map(|r| r.1).collect());
    let forward = stats(runs.iter().map(|r| r.1 - r.0.pyramid as f64 / 1e3).collect());
    Ok(Report {
        title: format!("CoFiNet forward, {}", selected.description),
        facts: vec![
            ("input".into(), format!("{}: {} + {} points", pair.origin, pair.src.len(), pair.tgt.len())),
            ("weights".into(), weights),
            ("threads".into(), rayon::current_num_threads().to_string()),
            ("repetitions".into(), reps.to_string()),
            ("peak RSS".into(), peak_rss_mib().map(|m| format!("{m:.0} MiB")).unwrap_or_else(|| "n/a".into())),
            (
                "reference".into(),
                reference.map_or_else(
                    || "not run (--reference DIR runs the authors' code beside ours)".into(),
                    ReferencePeer::describe,
                ),
            ),
        ],
        rows: vec![
            row("pyramid (preprocessing)", stage(|t| t.pyramid), ref_pyramid),
            row("upload", stage(|t| t.upload), None),
            row("KPConv encoder", stage(|t| t.encoder), None),
            row("coarse attention + Sinkhorn", stage(|t| t.coarse), None),
            row("tau_c selection", stage(|t| t.selection), None),
            row("decoder", stage(|t| t.decoder), None),
            row("point-to-node + patches", stage(|t| t.patches), None),
            row("local attention + fine Sinkhorn", stage(|t| t.fine), None),
            row("extraction", stage(|t| t.extraction), None),
            row("forward (all but pyramid)", forward, ref_forward),
            row("pyramid + forward", total, ref_total),
        ],
        tables: Vec::new(),
    })
}
