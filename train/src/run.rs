//! The training loop with a progress bar: steps, CSV rows, checkpoints every N steps, validation every N
//! steps on held-in pairs, the loss plot, and the measured steps/s and peak memory.

use crate::checkpoint;
use crate::data::TrainPair;
use crate::error::TrainError;
use crate::log::{RunLog, plot_losses, plot_validation, read_losses, read_validation};
use crate::memory::peak_rss_mib;
use crate::trainer::Trainer;
use crate::validate::{EvalSummary, evaluate, registrar_settings};
use burn::module::Module;
use burn::prelude::Device;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::Instant;

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Steps taken in this invocation.
    pub steps: u64,
    /// Mean seconds per step (data preparation included).
    pub secs_per_step: f64,
    /// Peak resident memory, MiB.
    pub peak_mib: Option<f64>,
    /// Mean loss of the first and last (up to) 20 steps of this invocation.
    pub first_loss: f32,
    /// See `first_loss`.
    pub last_loss: f32,
    /// Last validation.
    pub validation: Option<EvalSummary>,
    /// Last checkpoint JSON.
    pub checkpoint: Option<std::path::PathBuf>,
}

fn mean(v: &[f32]) -> f32 {
    if v.is_empty() { f32::NAN } else { v.iter().sum::<f32>() / v.len() as f32 }
}

/// Validates the current model on `pairs`.
pub fn validate(trainer: &Trainer, pairs: &[TrainPair]) -> EvalSummary {
    // Validation runs the CPU kernels whatever device trains (the service's default path).
    let model = trainer.model().valid().to_device(&Device::flex());
    evaluate(model, registrar_settings(&trainer.cfg), pairs, |_| {}).1
}

/// Runs `trainer` until `cfg.steps`, writing everything into `out`.
pub fn run(trainer: &mut Trainer, out: &Path, val_pairs: &[TrainPair], quiet: bool) -> Result<RunSummary, TrainError> {
    let mut log = RunLog::open(out)?;
    let total = trainer.cfg.steps;
    let start_step = trainer.step();
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(total) };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(start_step);
    let t0 = Instant::now();
    let (mut losses, mut validation, mut ckpt) = (Vec::new(), None, None);
    while trainer.step() < total {
        // Step 1: one update, logged.
        let r = trainer.train_step()?;
        log.step(&r)?;
        losses.push(r.loss);
        let done = trainer.step() - start_step;
        let sps = done as f64 / t0.elapsed().as_secs_f64().max(1e-9);
        let recent = mean(&losses[losses.len().saturating_sub(20)..]);
        bar.set_message(format!(
            "loss {:.3} (avg20 {recent:.3}, c {:.3}, f {}) lr {:.2e} {sps:.2} steps/s  {} pts",
            r.loss,
            r.coarse,
            r.fine.map(|f| format!("{f:.3}")).unwrap_or("-".into()),
            r.lr,
            r.points[0] + r.points[1]
        ));
        bar.set_position(trainer.step());
        let s = trainer.step();
        // Step 2: checkpoint and validation on schedule.
        let every = |n: u64| n > 0 && s.is_multiple_of(n);
        if every(trainer.cfg.checkpoint_every) || s == total {
            ckpt = Some(checkpoint::save(trainer, &out.join("checkpoints"))?);
        }
        if (every(trainer.cfg.validate_every) || (s == total && trainer.cfg.validate_every > 0))
            && !val_pairs.is_empty()
        {
            let v = validate(trainer, val_pairs);
            log.validation(s, &v)?;
            bar.println(format!(
                "step {s}: validation on {} held-in pairs: IR {:.3} FMR {:.3} RR {:.3}",
                v.pairs, v.inlier_ratio, v.fmr, v.rr
            ));
            validation = Some(v);
            // Plotted at once, so a run stopped at any point leaves its picture.
            plot_validation(&read_validation(&out.join("val.csv"))?, &out.join("validation.png"))?;
        }
    }
    bar.finish();
    // Step 3: the loss plot over the whole run (all invocations; the validation plot is drawn at each one).
    let all = read_losses(&out.join("train.csv"))?;
    plot_losses(&all, &out.join("loss.png"), 20)?;
    let steps = trainer.step() - start_step;
    Ok(RunSummary {
        steps,
        secs_per_step: t0.elapsed().as_secs_f64() / steps.max(1) as f64,
        peak_mib: peak_rss_mib(),
        first_loss: mean(&losses[..losses.len().min(20)]),
        last_loss: mean(&losses[losses.len().saturating_sub(20)..]),
        validation,
        checkpoint: ckpt,
    })
}
