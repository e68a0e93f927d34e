//! `cofinet train` and `cofinet eval`.

use clap::{Parser, Subcommand, ValueEnum};
use cofinet_train::config::TrainConfig;
use cofinet_train::data::{CropSettings, CropSource, FolderSource, KittiSource, ListSource, MixedSource, PairSource, SyntheticSource, TrainPair};
use cofinet_model::CoFiNet;
use cofinet_train::error::TrainError;
use cofinet_train::eval::{format_table, load_inputs, run_eval, settings_for};
use cofinet_model::registrar::RegistrarSettings;
use cofinet_train::{Trainer, checkpoint, run};
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "cofinet", version, about = "Train and evaluate the CoFiNet point-cloud registration network on the CPU")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train CoFiNet (losses of the paper, Adam, exponential lr decay) on synthetic, folder or cropped pairs.
    ///
    /// Settings come from the defaults, then --config TOML (any subset of the fields printed by
    /// --print-config), then the flags. Writes OUT/train.csv, OUT/val.csv, OUT/loss.png and
    /// OUT/checkpoints/step_*.{safetensors,optim.bpk,json} (+ latest.json).
    Train(TrainArgs),
    /// Register every pair of a pairs folder with given weights and report IR / FMR / RR / RRE / RTE.
    Eval(EvalArgs),
    /// Write weights (an official .pth or a .safetensors) as a project safetensors file, float32 or float16.
    Export(ExportArgs),
    /// Draw the loss curve of a train.csv (e.g. of a run stopped before its end) as a PNG.
    Plot(PlotArgs),
}

#[derive(clap::Args, Debug)]
struct PlotArgs {
    /// A train.csv written by `cofinet train`.
    #[arg(long)]
    csv: PathBuf,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Moving-average window in steps (the dark line).
    #[arg(long, default_value_t = 50)]
    window: usize,
}

#[derive(clap::Args, Debug)]
struct ExportArgs {
    /// Input weights: an official .pth (3DMatch architecture) or a .safetensors (its .json next to it gives
    /// the architecture, and is copied next to the output).
    #[arg(long)]
    weights: PathBuf,
    /// Output .safetensors.
    #[arg(long)]
    out: PathBuf,
    /// Store float16 (half the size; loaded back as float32).
    #[arg(long)]
    f16: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum SourceKind {
    /// Endless synthetic indoor rooms (cofinet::synth).
    Synthetic,
    /// The pairs of a folder with pairs.json (--data).
    Folder,
    /// Synthetic pairs interleaved with crops of the folder's scans (--data).
    Mixed,
    /// Two overlapping crops of each single scan of a pairs folder (--data), randomly moved.
    Crops,
    /// KITTI odometry (--data ROOT with sequences/ and poses/, --sequences): scans >= 10 m apart.
    Kitti,
    /// The reference's pair list (--info, e.g. configs/indoor/train_info.pkl) over its fragments under --data
    /// (e.g. data/indoor, holding train/<scene>/cloud_bin_K.pth), pairs with overlap >= 0.3, loaded one at a time.
    List,
}

#[derive(clap::Args, Debug)]
struct TrainArgs {
    /// TOML configuration file.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output folder (logs, plot, checkpoints).
    #[arg(long, default_value = "runs/cofinet")]
    out: PathBuf,
    /// Where training pairs come from.
    #[arg(long, value_enum, default_value = "synthetic")]
    source: SourceKind,
    /// Pairs folder (pairs.json, or the 3DMatch benchmark layout) for --source folder / crops / mixed.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Pair kinds to use from pairs.json (comma-separated; empty = all).
    #[arg(long, default_value = "indoor-rgbd", value_delimiter = ',')]
    kinds: Vec<String>,
    /// KITTI sequences for --source kitti (the seed trains on 00-05, validates on 06-07).
    #[arg(long, default_value = "00,01,02,03,04,05", value_delimiter = ',')]
    sequences: Vec<String>,
    /// Pair list (.pkl of src, tgt, rot, trans, overlap) for --source list; paths in it are relative to --data.
    #[arg(long)]
    info: Option<PathBuf>,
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
    /// Number of held-in synthetic validation pairs.
    #[arg(long)]
    validate_pairs: Option<usize>,
    /// Seed of model init, data and sampling.
    #[arg(long)]
    seed: Option<u64>,
    /// Crop pairs' centre distance as a fraction of the crop radius, MIN,MAX (default 0.3,0.8: overlap
    /// about 0.4-0.8; 0.3,1.3 adds low-overlap pairs down to about 0.15, as in 3DLoMatch).
    #[arg(long, value_parser = range_arg::<f32>)]
    crop_offset: Option<[f32; 2]>,
    /// Synthetic pairs' accepted overlap range MIN,MAX (default 0.3,0.8).
    #[arg(long, value_parser = range_arg::<f64>)]
    synth_overlap: Option<[f64; 2]>,
    /// Use the small test network (widths 32/64/16, k = 32, 20 Sinkhorn iterations).
    #[arg(long)]
    tiny: bool,
    /// Resume from a checkpoint JSON or a checkpoints folder (weights, Adam state and step are restored;
    /// the stored config is used, only --steps may change it).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Start from trained weights (a .safetensors with its .json next to it, e.g. the shipped
    /// weights/cofinet-indoor-light.safetensors) with a fresh Adam: their config and step are used, then
    /// the flags. For a run that still has its checkpoints folder, --resume is exact; this is not.
    #[arg(long, conflicts_with_all = ["resume", "config", "tiny"])]
    init: Option<PathBuf>,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::Args, Debug)]
struct EvalArgs {
    /// Weights: a .safetensors checkpoint (its step_*.json next to it selects architecture and voxel) or an
    /// official .pth (3DMatch preset).
    #[arg(long)]
    weights: PathBuf,
    /// Pairs folder: a pairs.json, or the 3DMatch / 3DLoMatch benchmark layout (scene folders of
    /// cloud_bin_K.ply with a gt.log in the scene folder or in <scene>-evaluation/), or with --info the data
    /// root of a pair list.
    #[arg(long)]
    pairs: PathBuf,
    /// The reference's pair list (.pkl, e.g. configs/indoor/3DMatch.pkl or 3DLoMatch.pkl) over the fragments
    /// under --pairs (e.g. data/indoor with test/<scene>/cloud_bin_K.pth); every listed pair is evaluated.
    #[arg(long)]
    info: Option<PathBuf>,
    /// Pair kinds (comma-separated; empty = all).
    #[arg(long, default_value = "indoor-rgbd", value_delimiter = ',')]
    kinds: Vec<String>,
    /// Register with a named preset (indoor_3dmatch, indoor_light, outdoor_kitti). Default: the preset of the
    /// weights' training voxel (what the service does with them: indoor_light for the shipped weights), else
    /// their training-validation settings; official .pth weights: indoor_3dmatch.
    #[arg(long)]
    preset: Option<String>,
    /// RANSAC iterations (default: the preset's).
    #[arg(long)]
    ransac_iters: Option<usize>,
    /// Cap of points per cloud after voxelisation (default: the preset's).
    #[arg(long)]
    max_points: Option<usize>,
    /// Refine every RANSAC pose by point-to-plane ICP within one voxel (what `cofinet-client register --icp`
    /// asks the service for; the indoor_light preset does it by default).
    #[arg(long, conflicts_with = "no_icp")]
    icp: bool,
    /// Score the RANSAC poses unrefined (the paper's protocol), even with a preset that refines.
    #[arg(long)]
    no_icp: bool,
    /// Scale both clouds (and the ground-truth translation) by this factor first, e.g. 15 for the 15 cm
    /// Stanford bunny at room scale.
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    json: bool,
}

fn apply_flags(cfg: &mut TrainConfig, a: &TrainArgs) {
    macro_rules! set {
        ($($f:ident),*) => { $( if let Some(v) = a.$f { cfg.$f = v; } )* };
    }
    set!(steps, voxel, max_points, corr_sel, lr, steps_per_epoch, checkpoint_every, validate_every, validate_pairs, seed);
    if let Some(r) = a.crop_offset {
        cfg.crop_offset = r;
    }
    if let Some(r) = a.synth_overlap {
        cfg.synth_overlap = r;
    }
}

/// Parses `MIN,MAX`.
fn range_arg<T: std::str::FromStr>(s: &str) -> Result<[T; 2], String> {
    let parse = |v: &str| v.trim().parse::<T>().map_err(|_| format!("'{v}' is not a number"));
    match s.split_once(',') {
        Some((lo, hi)) => Ok([parse(lo)?, parse(hi)?]),
        None => Err(format!("expected MIN,MAX, got '{s}'")),
    }
}

fn source_for(a: &TrainArgs, cfg: &TrainConfig) -> Result<Box<dyn PairSource>, TrainError> {
    let need_dir = || a.data.clone().ok_or_else(|| TrainError::Config("--data DIR is required for this --source".into()));
    Ok(match a.source {
        SourceKind::Synthetic => Box::new(synthetic(cfg)),
        SourceKind::Folder => Box::new(FolderSource::open(&need_dir()?, &a.kinds, cfg.voxel)?),
        SourceKind::Kitti => Box::new(KittiSource::open(&need_dir()?, &a.sequences, cfg.voxel)?),
        SourceKind::List => {
            let info = a.info.as_ref().ok_or_else(|| TrainError::Config("--source list needs --info PAIRS.pkl (e.g. configs/indoor/train_info.pkl)".into()))?;
            Box::new(ListSource::open(&need_dir()?, info, cfg.voxel, 0.3)?)
        }
        SourceKind::Crops => {
            let folder = FolderSource::open(&need_dir()?, &a.kinds, cfg.voxel)?;
            let clouds = folder.pairs().iter().map(|p| (p.name.clone(), p.tgt.clone())).collect();
            Box::new(CropSource::new(clouds, crop_settings(cfg), cfg.seed)?)
        }
        SourceKind::Mixed => {
            let folder = FolderSource::open(&need_dir()?, &a.kinds, cfg.voxel)?;
            let clouds = folder.pairs().iter().map(|p| (p.name.clone(), p.tgt.clone())).collect();
            Box::new(MixedSource {
                sources: vec![
                    Box::new(synthetic(cfg)),
                    Box::new(CropSource::new(clouds, crop_settings(cfg), cfg.seed)?),
                ],
            })
        }
    })
}

/// Synthetic rooms with the configured overlap range.
fn synthetic(cfg: &TrainConfig) -> SyntheticSource {
    let mut source = SyntheticSource::new(cfg.seed.wrapping_add(1_000));
    source.settings.overlap_range = (cfg.synth_overlap[0], cfg.synth_overlap[1]);
    source
}

/// Crops with the configured centre distances.
fn crop_settings(cfg: &TrainConfig) -> CropSettings {
    CropSettings { offset: (cfg.crop_offset[0], cfg.crop_offset[1]), ..CropSettings::default() }
}

/// Held-in validation pairs: the first synthetic training pairs (or the folder's first pairs).
fn validation_pairs(source: &dyn PairSource, n: usize) -> Result<Vec<TrainPair>, TrainError> {
    let n = source.len().map_or(n, |l| l.min(n));
    (0..n as u64).map(|i| source.pair(i).map_err(TrainError::from)).collect()
}

fn train(a: TrainArgs) -> Result<(), TrainError> {
    // Step 1: configuration.
    let init_cfg = || {
        let w = a.init.as_deref().unwrap_or(Path::new(""));
        checkpoint::config_for_weights(w).ok_or_else(|| TrainError::Config(format!("--init {}: no training config in {}", w.display(), w.with_extension("json").display())))
    };
    let mut cfg = match (&a.resume, &a.config) {
        (Some(r), _) => checkpoint::read_meta(r)?.0.config,
        (None, _) if a.init.is_some() => init_cfg()?,
        (None, Some(p)) => TrainConfig::from_toml_file(p)?,
        (None, None) if a.tiny => TrainConfig::tiny(),
        (None, None) => TrainConfig::default(),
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
    let source = source_for(&a, &cfg)?;
    eprintln!("data: {}", source.describe());
    let val = validation_pairs(source.as_ref(), cfg.validate_pairs)?;
    let mut trainer = match (&a.resume, &a.init) {
        (Some(p), _) => checkpoint::resume(p, source, a.steps)?,
        (None, Some(w)) => checkpoint::warm_start(w, cfg, checkpoint::step_for_weights(w).unwrap_or(0), source)?,
        (None, None) => Trainer::new(cfg, source)?,
    };
    eprintln!("training from step {} to {} (voxel {} m, <= {} points, corr_sel {}, k {})", trainer.step(), trainer.cfg.steps, trainer.cfg.voxel, trainer.cfg.max_points, trainer.cfg.corr_sel, trainer.cfg.model.patch_size);
    // Step 3: run and report.
    let s = run::run(&mut trainer, &a.out, &val, a.quiet)?;
    println!("steps: {}  {:.2} s/step ({:.3} steps/s, incl. data, checkpoints, validation)", s.steps, s.secs_per_step, 1.0 / s.secs_per_step.max(1e-9));
    println!("peak memory: {}", s.peak_mib.map(|m| format!("{m:.0} MiB")).unwrap_or("unknown".into()));
    println!("loss: first 20 steps {:.4} -> last 20 steps {:.4}", s.first_loss, s.last_loss);
    if let Some(v) = &s.validation {
        println!("validation: IR {:.3} FMR {:.3} RR {:.3} on {} held-in pairs", v.inlier_ratio, v.fmr, v.rr, v.pairs);
    }
    if let Some(c) = &s.checkpoint {
        println!("checkpoint: {}", c.display());
    }
    println!("logs: {0}/train.csv {0}/val.csv, plot {0}/loss.png (x: steps from 0, y: loss from 0)", a.out.display());
    Ok(())
}

fn eval(a: EvalArgs) -> Result<(), TrainError> {
    let mut settings = settings_for(&a.weights, a.ransac_iters);
    if let Some(name) = &a.preset {
        let mut p = RegistrarSettings::preset(name).ok_or_else(|| TrainError::Config(format!("unknown preset {name:?} (indoor_3dmatch, indoor_light, outdoor_kitti)")))?;
        // The metrics need the correspondences; RANSAC iterations as asked.
        p.return_correspondences = true;
        if let (Some(n), Some(r)) = (a.ransac_iters, p.ransac.as_mut()) {
            r.max_iterations = n;
        }
        settings = p;
    }
    if let Some(n) = a.max_points {
        settings.max_points = n;
    }
    if a.icp && settings.icp.is_none() {
        settings.icp = Some(settings.default_icp());
    }
    if a.no_icp {
        settings.icp = None;
    }
    let (model, pairs) = load_inputs(&a.weights, &a.pairs, a.info.as_deref(), &a.kinds, &settings, a.scale)?;
    let bar = if a.json { ProgressBar::hidden() } else { ProgressBar::new(pairs.len() as u64) };
    let report = run_eval(&a.weights, model, settings, &pairs, |r| {
        bar.set_message(r.name.clone());
        bar.inc(1);
    });
    bar.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report).map_err(|e| TrainError::Config(e.to_string()))?);
    } else {
        print!("{}", format_table(&report));
    }
    Ok(())
}

fn export(a: ExportArgs) -> Result<(), TrainError> {
    // Step 1: the architecture (from the JSON next to the weights, else the 3DMatch model) and the weights.
    let settings = settings_for(&a.weights, None);
    let model = cofinet_model::checkpoint::load(CoFiNet::new(&settings.model, 0, &burn::prelude::Device::flex()), &a.weights)?;
    // Step 2: write, then carry the training JSON along (naming the new file).
    if a.f16 {
        cofinet_model::checkpoint::save_safetensors_f16(&model, &a.out)?;
    } else {
        cofinet_model::checkpoint::save_safetensors(&model, &a.out)?;
    }
    let json = a.weights.with_extension("json");
    if let Ok(text) = std::fs::read_to_string(&json) {
        let mut v: serde_json::Value = serde_json::from_str(&text).map_err(|e| TrainError::Config(format!("{}: {e}", json.display())))?;
        v["weights"] = a.out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().into();
        let out_json = a.out.with_extension("json");
        std::fs::write(&out_json, serde_json::to_string_pretty(&v).unwrap_or_default()).map_err(|e| TrainError::Config(format!("{}: {e}", out_json.display())))?;
    }
    let bytes = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    println!("wrote {} ({}, {:.1} MB)", a.out.display(), if a.f16 { "float16" } else { "float32" }, bytes as f64 / 1e6);
    Ok(())
}

fn plot(a: PlotArgs) -> Result<(), TrainError> {
    let losses = cofinet_train::log::read_losses(&a.csv)?;
    cofinet_train::log::plot_losses(&losses, &a.out, a.window)?;
    let max = losses.iter().map(|p| p.1).filter(|v| v.is_finite()).fold(0.0f32, f32::max);
    let last = losses.last().map_or(0, |p| p.0);
    println!("wrote {} ({} steps, axes labelled: x steps 0 to {last}, y loss 0 to {:.2}; light: per step, dark: mean of {})", a.out.display(), losses.len(), 1.05 * max, a.window);
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(a) => train(a),
        Command::Eval(a) => eval(a),
        Command::Export(a) => export(a),
        Command::Plot(a) => plot(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
