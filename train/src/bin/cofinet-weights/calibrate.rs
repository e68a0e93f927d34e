//! `cofinet-weights calibrate`.

use cofinet_train::error::TrainError;
use cofinet_train::eval::{format_table, load_inputs, run_eval, settings_for};
use indicatif::ProgressBar;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub(crate) struct CalibrateArgs {
    /// Weights, as for eval.
    #[arg(long)]
    weights: PathBuf,
    /// A pairs folder (e.g. written by `cofinet-weights pairs`).
    #[arg(long)]
    pairs: PathBuf,
    /// Pair kinds (comma-separated; empty = all).
    #[arg(long, default_value = "", value_delimiter = ',')]
    kinds: Vec<String>,
    /// Precision the chosen rule must reach on these pairs.
    #[arg(long, default_value_t = 0.95)]
    precision: f64,
    /// Print the chosen rule and the best rules as JSON.
    #[arg(long)]
    json: bool,
}

pub(crate) fn calibrate(a: CalibrateArgs) -> Result<(), TrainError> {
    use cofinet_train::calibrate::{choose, judged, score, sweep};
    let settings = settings_for(&a.weights, None);
    let (model, pairs) = load_inputs(&a.weights, &a.pairs, None, &a.kinds, &settings, 1.0)?;
    let current = settings.confidence;
    let bar = ProgressBar::new(pairs.len() as u64);
    let report = run_eval(&a.weights, model, settings, &pairs, |r| {
        bar.set_message(r.name.clone());
        bar.inc(1);
    });
    bar.finish_and_clear();
    let judged = judged(&report.pairs);
    let scored = sweep(&judged);
    let chosen = choose(&scored, a.precision);
    let now = score(&current, &judged);
    if a.json {
        let mut best: Vec<_> = scored.iter().filter(|s| s.precision() >= a.precision).copied().collect();
        best.sort_by(|x, y| y.recall().total_cmp(&x.recall()));
        best.truncate(20);
        let v = serde_json::json!({ "pairs": report.pairs.len(), "registered": now.registered, "precision_asked": a.precision, "current": now, "chosen": chosen, "best": best });
        println!("{}", serde_json::to_string_pretty(&v).map_err(|e| TrainError::Config(e.to_string()))?);
        return Ok(());
    }
    print!("{}", format_table(&report));
    let line = |name: &str, s: &cofinet_train::calibrate::Scored| {
        println!(
            "{name:<9} inliers >= {:<4} fraction >= {:<5} clique >= {:<3} overlap >= {:<5}  flagged {:>3}, right {:>3}, registered {:>3}  precision {:.3} recall {:.3}",
            s.min_inliers,
            s.min_inlier_fraction,
            s.min_clique,
            s.min_overlap,
            s.flagged,
            s.right,
            s.registered,
            s.precision(),
            s.recall()
        )
    };
    line("current", &now);
    match &chosen {
        Some(c) => line("chosen", c),
        None => println!("no rule of the grid reaches precision {} on these pairs", a.precision),
    }
    Ok(())
}
