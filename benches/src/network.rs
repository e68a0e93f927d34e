//! Per-stage times of one CoFiNet forward on the parity pair (random weights), on the CPU or the GPU.

use crate::data::{parity_pair, reference_dir};
use crate::error::BenchError;
use crate::report::{Report, Row, peak_rss_mib, stats};
use cofinet_model::backend::{BackendError, DeviceChoice, select};
use cofinet_model::pipeline::{MatchSettings, StageTimings, match_points};
use cofinet_model::{CoFiNet, ModelConfig};

/// Runs the network benchmark on `device` (cpu, gpu or auto).
pub fn run(reps: usize, device: &str) -> Result<Report, BenchError> {
    let choice: DeviceChoice = device.parse().map_err(|e: BackendError| BenchError::Data(e.to_string()))?;
    let selected = select(choice).map_err(|e| BenchError::Data(e.to_string()))?;
    let device = selected.device.clone();
    let pair = parity_pair().map_err(BenchError::Data)?;
    let mut model = CoFiNet::new(&ModelConfig::default(), 0, &device);
    let mut weights = "seeded random init".to_string();
    if let Some(dir) = reference_dir() {
        model = cofinet_model::checkpoint::load_pth(model, &dir.join("weights_random_seed0.pth"))
            .map_err(|e| BenchError::Data(e.to_string()))?;
        weights = "weights_random_seed0.pth".into();
    }
    let settings = MatchSettings::default();
    let _ = match_points(&model, &pair.src, &pair.tgt, &settings, &device); // warm-up
    let mut runs: Vec<(StageTimings, f64)> = Vec::new();
    for _ in 0..reps {
        let t = std::time::Instant::now();
        let out = match_points(&model, &pair.src, &pair.tgt, &settings, &device);
        runs.push((out.timings, t.elapsed().as_secs_f64() * 1e3));
    }
    let stage = |f: fn(&StageTimings) -> u64| stats(runs.iter().map(|r| f(&r.0) as f64 / 1e3).collect());
    let row = |name: &str, (median_ms, min_ms): (f64, f64), reference_ms: Option<f64>| Row {
        name: name.into(),
        median_ms,
        min_ms,
        reference_ms,
        target_ms: None,
    };
    let total = stats(runs.iter().map(|r| r.1).collect());
    let forward = stats(runs.iter().map(|r| r.1 - r.0.pyramid_us as f64 / 1e3).collect());
    Ok(Report {
        title: format!("CoFiNet forward, {}", selected.description),
        facts: vec![
            ("input".into(), format!("{}: {} + {} points", pair.origin, pair.src.len(), pair.tgt.len())),
            ("weights".into(), weights),
            ("threads".into(), rayon::current_num_threads().to_string()),
            ("repetitions".into(), reps.to_string()),
            (
                "peak RSS".into(),
                peak_rss_mib()
                    .map(|m| format!("{m:.0} MiB (reference: ~1.45-1.49 GB)"))
                    .unwrap_or_else(|| "n/a".into()),
            ),
        ],
        rows: vec![
            row("pyramid (preprocessing)", stage(|t| t.pyramid_us), Some(270.0)),
            row("upload", stage(|t| t.upload_us), None),
            row("KPConv encoder", stage(|t| t.encoder_us), Some(3320.0)),
            row("coarse attention + Sinkhorn", stage(|t| t.coarse_us), Some(121.0)),
            row("tau_c selection", stage(|t| t.selection_us), None),
            row("decoder", stage(|t| t.decoder_us), Some(70.0)),
            row("point-to-node + patches", stage(|t| t.patches_us), Some(91.0)),
            row("local attention + fine Sinkhorn", stage(|t| t.fine_us), Some(1750.0)),
            row("extraction", stage(|t| t.extraction_us), Some(67.0)),
            row("forward (all but pyramid)", forward, Some(5290.0)),
            row("total", total, Some(5560.0)),
        ],
        tables: Vec::new(),
    })
}
