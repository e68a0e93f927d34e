//! `cofinet-weights train`.

use cofinet_network::backend::{BackendError, DeviceChoice, select};
use cofinet_train::config::TrainConfig;
use cofinet_train::error::TrainError;
use cofinet_train::{Trainer, checkpoint, run};
use std::path::PathBuf;

use crate::sources::{SourceArgs, source_for, validation_pairs};

#[derive(clap::Args, Debug)]
pub(crate) struct TrainArgs {
    /// TOML configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (logs, plot, checkpoints).
    #[arg(long, default_value = "runs/cofinet")]
    out: PathBuf,
    /// Where the pairs come from.
    #[command(flatten)]
    pairs: SourceArgs,
    /// Total steps (one pair per step).
    #[arg(long)]
    steps: Option<u64>,
    /// Training voxel in metres (the model's first_subsampling_dl).
    #[arg(long)]
    voxel: Option<f32>,
    /// Cap of points per cloud after voxelisation.
    #[arg(long)]
    max_points: Option<usize>,
    /// Coarse node pairs sampled per step for the fine loss.
    #[arg(long)]
    corr_sel: Option<usize>,
    /// Initial learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Steps per epoch-equivalent (lr *= lr_decay after each).
    #[arg(long)]
    steps_per_epoch: Option<u64>,
    /// Checkpoint every N steps.
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Validate every N steps (0 = never).
    #[arg(long)]
    validate_every: Option<u64>,
    /// Number of validation pairs (held-in training pairs, or spread over --validate-scenes).
    #[arg(long)]
    validate_pairs: Option<usize>,
    /// Seed of model init, data and sampling.
    #[arg(long)]
    seed: Option<u64>,
    /// Use the small test network (widths 32/64/16, k = 32, 20 Sinkhorn iterations).
    #[arg(long)]
    tiny: bool,
    /// Resume from a checkpoint JSON or a checkpoints folder (weights, Adam state and step are restored;
    /// the stored config is used, only --steps may change it).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Start from trained weights with a fresh Adam: a project .safetensors (its .json next to it gives the
    /// config and step, e.g. the shipped weights/cofinet-indoor-light.safetensors; --config or --tiny
    /// replace that config) or an official .pth (config from --config / --tiny / the defaults, step 0);
    /// then the flags apply. For a run that still has its checkpoints folder, --resume is exact; this is not.
    #[arg(long, conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Device to train on: cpu, gpu (any wgpu adapter, software ones included) or auto (a hardware GPU when
    /// there is one, else the CPU). Validation always runs on the CPU.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn apply_flags(cfg: &mut TrainConfig, a: &TrainArgs) {
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = a.$f { cfg.$f = v; } )* };
    }
    set!(
        steps,
        voxel,
        max_points,
        corr_sel,
        lr,
        steps_per_epoch,
        checkpoint_every,
        validate_every,
        validate_pairs,
        seed
    );
    a.pairs.apply(cfg);
}

pub(crate) fn train(a: TrainArgs) -> Result<(), TrainError> {
    // Step 1: configuration.
    // --init with project weights continues their training config (from the JSON beside them); official
    // checkpoints carry none, so the config then comes from --config / --tiny / the defaults and the flags.
    let init_cfg = a.init.as_deref().and_then(checkpoint::config_for_weights);
    let mut cfg = match (&a.resume, &a.config, init_cfg) {
        (Some(r), _, _) => checkpoint::read_meta(r)?.0.config,
        (None, Some(p), _) => TrainConfig::from_toml_file(p)?,
        (None, None, _) if a.tiny => TrainConfig::tiny(),
        (None, None, Some(c)) => c,
        (None, None, None) => TrainConfig::default(),
    };
    // A resumed run keeps its stored configuration; only the total step count may change.
    match (&a.resume, a.steps) {
        (Some(_), Some(s)) => cfg.steps = s,
        (Some(_), None) => {}
        (None, _) => apply_flags(&mut cfg, &a),
    }
    cfg.validate()?;
    if a.print_config {
        print!("{}", toml::to_string(&cfg).map_err(|e| TrainError::Config(e.to_string()))?);
        return Ok(());
    }
    // Step 2: data, trainer (fresh or resumed).
    // A resumed run reads the data it was started with, unless --source says otherwise; runs from before
    // the source was stored must name it.
    if a.resume.is_some() && a.pairs.source.is_none() && cfg.source.is_none() {
        return Err(TrainError::Config("this checkpoint does not record its data source: give --source (and --data, --kinds) as the run was started".into()));
    }
    let spec = a.pairs.spec(cfg.source.as_ref());
    cfg.source = Some(spec.clone());
    let source = source_for(&spec, &cfg)?;
    eprintln!("data: {}", source.describe());
    let val = validation_pairs(&spec, &cfg, source.as_ref())?;
    let trainer = match (&a.resume, &a.init) {
        (Some(p), _) => {
            let mut t = checkpoint::resume(p, source, a.steps)?;
            t.cfg.source = Some(spec);
            t
        }
        (None, Some(w)) => checkpoint::warm_start(w, cfg, checkpoint::step_for_weights(w).unwrap_or(0), source)?,
        (None, None) => Trainer::new(cfg, source)?,
    };
    let choice: DeviceChoice = a.device.parse().map_err(|e: BackendError| TrainError::Config(e.to_string()))?;
    let selected = select(choice).map_err(|e| TrainError::Config(e.to_string()))?;
    eprintln!("device: {}", selected.description);
    let mut trainer = trainer.on_device(&selected.device);
    eprintln!(
        "training from step {} to {} (voxel {} m, <= {} points, corr_sel {}, k {})",
        trainer.step(),
        trainer.cfg.steps,
        trainer.cfg.voxel,
        trainer.cfg.max_points,
        trainer.cfg.corr_sel,
        trainer.cfg.model.patch_size
    );
    // Step 3: run and report.
    let s = run::run(&mut trainer, &a.out, &val, a.quiet)?;
    println!(
        "steps: {}  {:.2} s/step ({:.3} steps/s, incl. data, checkpoints, validation)",
        s.steps,
        s.secs_per_step,
        1.0 / s.secs_per_step.max(1e-9)
    );
    println!("peak memory: {}", s.peak_mib.map(|m| format!("{m:.0} MiB")).unwrap_or("unknown".into()));
    println!("loss: first 20 steps {:.4} -> last 20 steps {:.4}", s.first_loss, s.last_loss);
    if let Some(v) = &s.validation {
        println!("validation: IR {:.3} FMR {:.3} RR {:.3} on {} held-in pairs", v.inlier_ratio, v.fmr, v.rr, v.pairs);
    }
    if let Some(c) = &s.checkpoint {
        println!("checkpoint: {}", c.display());
    }
    println!(
        "logs: {0}/train.csv {0}/val.csv, plots {0}/loss.png (x: steps from 0, y: loss from 0) and {0}/validation.png",
        a.out.display()
    );
    Ok(())
}
