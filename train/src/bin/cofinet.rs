//! `cofinet train` and `cofinet eval`.

use clap::{Parser, Subcommand};
use cofinet::eval::PairKind;
use cofinet_model::CoFiNet;
use cofinet_model::backend::{BackendError, DeviceChoice, select};
use cofinet_model::registrar::{Estimator, MatchSource, PoseEstimator, Preset, RegistrarSettings};
use cofinet_train::augment::prepare_pair;
use cofinet_train::config::{SourceKind, SourceSpec, TrainConfig};
use cofinet_train::data::{
    CropSettings, CropSource, FolderSource, KittiSource, ListSource, MixedSource, NamedCloud, PairSource,
    SyntheticSource, TrainPair, cloud_name, distinct_clouds, read_entries,
};
use cofinet_train::error::TrainError;
use cofinet_train::eval::{format_table, load_inputs, run_eval, settings_for};
use cofinet_train::{Trainer, checkpoint, run};
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "cofinet",
    version,
    about = "Train and evaluate the CoFiNet point-cloud registration network on the CPU"
)]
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
    Train(Box<TrainArgs>),
    /// Register every pair of a pairs folder with given weights and report IR / FMR / RR / RRE / RTE.
    Eval(EvalArgs),
    /// Write weights (an official .pth or a .safetensors) as a project safetensors file, float32 or float16.
    Export(ExportArgs),
    /// Draw the loss curve of a train.csv (e.g. of a run stopped before its end) as a PNG.
    Plot(PlotArgs),
    /// Write pairs of a training source (augmented as in training) as a pairs folder with ground truth:
    /// held-in pairs for `cofinet eval` and `cofinet calibrate`.
    Pairs(PairsArgs),
    /// Register a pairs folder and score a grid of confidence rules: precision and recall of "confident",
    /// and the rule with the best recall at the precision asked.
    Calibrate(CalibrateArgs),
    /// Write a scan sequence with ground truth: the simulated depth camera walking through a procedural room,
    /// one PLY a frame (frame_000000.ply, ...) and poses_gt.txt (KITTI format: the pose of each frame in the
    /// frame of the first). Input for `cofinet-client odometry DIR --gt DIR/poses_gt.txt`.
    SynthSequence(SynthSequenceArgs),
}

#[derive(clap::Args, Debug)]
struct SynthSequenceArgs {
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Frames.
    #[arg(long, default_value_t = 20)]
    frames: usize,
    /// Camera travel per frame, metres.
    #[arg(long, default_value_t = 0.12)]
    step: f64,
    /// Largest heading change per frame, degrees.
    #[arg(long, default_value_t = 6.0)]
    turn_deg: f64,
    /// Seed of the room and the walk.
    #[arg(long, default_value_t = 1)]
    seed: u64,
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

/// Where pairs come from (training, and `cofinet pairs`).
#[derive(clap::Args, Debug)]
struct SourceArgs {
    /// Where training pairs come from (default: synthetic; a resumed run: the source stored in its
    /// checkpoint, with its --data, --kinds, --sequences and --info).
    #[arg(long, value_enum)]
    source: Option<SourceKind>,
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
    /// Crop pairs' centre distance as a fraction of the crop radius, MIN,MAX (default 0.3,0.8: overlap
    /// about 0.4-0.8; 0.3,1.3 adds low-overlap pairs down to about 0.15, as in 3DLoMatch).
    #[arg(long, value_parser = range_arg::<f32>)]
    crop_offset: Option<[f32; 2]>,
    /// Synthetic pairs' accepted overlap range MIN,MAX (default 0.3,0.8).
    #[arg(long, value_parser = range_arg::<f64>)]
    synth_overlap: Option<[f64; 2]>,
    /// Crop every distinct cloud of --data except these (comma-separated file names without extension,
    /// e.g. 3dmatch_hotel3_cloud_bin_15), keeping them unseen for `cofinet eval --clouds`. An empty value
    /// crops every cloud. Without the flag, crops come from the target cloud of each pair.
    #[arg(long, value_delimiter = ',', num_args = 0..)]
    hold_out: Option<Vec<String>>,
}

impl SourceArgs {
    /// The source these flags name, or `stored` (a resumed run's) when no --source is given.
    fn spec(&self, stored: Option<&SourceSpec>) -> SourceSpec {
        match (self.source, stored) {
            (None, Some(s)) => s.clone(),
            (kind, _) => SourceSpec {
                kind: kind.unwrap_or(SourceKind::Synthetic),
                data: self.data.clone(),
                kinds: self.kinds.clone(),
                sequences: self.sequences.clone(),
                info: self.info.clone(),
            },
        }
    }

    /// The data flags into `cfg` (they are stored in its checkpoints).
    fn apply(&self, cfg: &mut TrainConfig) {
        if let Some(r) = self.crop_offset {
            cfg.crop_offset = r;
        }
        if let Some(r) = self.synth_overlap {
            cfg.synth_overlap = r;
        }
        if let Some(h) = &self.hold_out {
            cfg.crop_hold_out = Some(h.iter().filter(|n| !n.is_empty()).cloned().collect());
        }
    }
}

#[derive(clap::Args, Debug)]
struct PairsArgs {
    /// Where the pairs come from, as for training.
    #[command(flatten)]
    pairs: SourceArgs,
    /// Output folder: <name>_src.ply, <name>_tgt.ply and pairs.json (kind indoor-rgbd, overlap at 1.5 voxels).
    #[arg(long)]
    out: PathBuf,
    /// Number of pairs.
    #[arg(long, default_value_t = 64)]
    count: usize,
    /// Seed of the pairs (use one the training run did not: its pairs are then held in, not seen).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Voxel and cap, noise and random rotation as in training (a training config's values).
    #[arg(long, default_value_t = 0.05)]
    voxel: f32,
}

#[derive(clap::Args, Debug)]
struct CalibrateArgs {
    /// Weights, as for eval.
    #[arg(long)]
    weights: PathBuf,
    /// A pairs folder (e.g. written by `cofinet pairs`).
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

#[derive(clap::Args, Debug)]
struct TrainArgs {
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
    /// Number of held-in synthetic validation pairs.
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
    preset: Option<Preset>,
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
    /// Which correspondences feed the pose estimator: learned, geometric (FPFH) or both (default: the preset's).
    #[arg(long)]
    matches: Option<MatchSource>,
    /// The pose estimator: ransac or clique (consistency-graph cliques), at the preset's inlier distance
    /// (default: the preset's).
    #[arg(long)]
    estimator: Option<Estimator>,
    /// Run every estimator on every correspondence source (RANSAC and cliques on learned, geometric and
    /// both) on the same network output per pair, and print one table per variant and kind, then per pair.
    #[arg(long, conflicts_with_all = ["matches", "estimator"])]
    ablation: bool,
    /// Scale both clouds (and the ground-truth translation) by this factor first, e.g. 15 for the 15 cm
    /// Stanford bunny at room scale.
    #[arg(long, default_value_t = 1.0)]
    scale: f32,
    /// Only the pairs made of these clouds alone (comma-separated file names without extension, e.g. the
    /// ones a training run held out with --hold-out).
    #[arg(long, value_delimiter = ',')]
    clouds: Option<Vec<String>>,
    /// Print the report as JSON instead of a table.
    #[arg(long)]
    json: bool,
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

/// Parses `MIN,MAX`.
fn range_arg<T: std::str::FromStr>(s: &str) -> Result<[T; 2], String> {
    let parse = |v: &str| v.trim().parse::<T>().map_err(|_| format!("'{v}' is not a number"));
    match s.split_once(',') {
        Some((lo, hi)) => Ok([parse(lo)?, parse(hi)?]),
        None => Err(format!("expected MIN,MAX, got '{s}'")),
    }
}

fn source_for(a: &SourceSpec, cfg: &TrainConfig) -> Result<Box<dyn PairSource>, TrainError> {
    let need_dir =
        || a.data.clone().ok_or_else(|| TrainError::Config("--data DIR is required for this --source".into()));
    Ok(match a.kind {
        SourceKind::Synthetic => Box::new(synthetic(cfg)),
        SourceKind::Folder => Box::new(FolderSource::open(&need_dir()?, &a.kinds, cfg.voxel)?),
        SourceKind::Kitti => Box::new(KittiSource::open(&need_dir()?, &a.sequences, cfg.voxel)?),
        SourceKind::List => {
            let info = a.info.as_ref().ok_or_else(|| {
                TrainError::Config("--source list needs --info PAIRS.pkl (e.g. configs/indoor/train_info.pkl)".into())
            })?;
            Box::new(ListSource::open(&need_dir()?, info, cfg.voxel, 0.3)?)
        }
        SourceKind::Crops => {
            Box::new(CropSource::new(crop_clouds(&need_dir()?, &a.kinds, cfg)?, crop_settings(cfg), cfg.seed)?)
        }
        SourceKind::Mixed => Box::new(MixedSource {
            sources: vec![
                Box::new(synthetic(cfg)),
                Box::new(CropSource::new(crop_clouds(&need_dir()?, &a.kinds, cfg)?, crop_settings(cfg), cfg.seed)?),
            ],
        }),
    })
}

/// The clouds crops are cut from (see `TrainConfig::crop_hold_out`).
fn crop_clouds(dir: &Path, kinds: &[String], cfg: &TrainConfig) -> Result<Vec<NamedCloud>, TrainError> {
    Ok(match &cfg.crop_hold_out {
        None => {
            FolderSource::open(dir, kinds, cfg.voxel)?.pairs().iter().map(|p| (p.name.clone(), p.tgt.clone())).collect()
        }
        Some(held) => {
            let clouds = distinct_clouds(dir, kinds, cfg.voxel, held)?;
            let names: Vec<&str> = clouds.iter().map(|c| c.0.as_str()).collect();
            eprintln!(
                "crops from {} clouds ({}); held out: {}",
                clouds.len(),
                names.join(", "),
                if held.is_empty() { "none".into() } else { held.join(", ") }
            );
            clouds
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
    let val = validation_pairs(source.as_ref(), cfg.validate_pairs)?;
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
    println!("logs: {0}/train.csv {0}/val.csv, plot {0}/loss.png (x: steps from 0, y: loss from 0)", a.out.display());
    Ok(())
}

fn eval(a: EvalArgs) -> Result<(), TrainError> {
    let mut settings = settings_for(&a.weights, a.ransac_iters);
    if let Some(preset) = a.preset {
        let mut p = RegistrarSettings::preset(preset);
        // The metrics need the correspondences; RANSAC iterations as asked.
        p.return_correspondences = true;
        if let (Some(n), PoseEstimator::Ransac(r)) = (a.ransac_iters, &mut p.estimator) {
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
    if let Some(m) = a.matches {
        settings.matches = m;
    }
    match a.estimator {
        Some(Estimator::Ransac) => settings.estimator = settings.ransac_estimator(),
        Some(Estimator::Clique) => settings.estimator = settings.clique_estimator(),
        None => {}
    }
    let (model, mut pairs) = load_inputs(&a.weights, &a.pairs, a.info.as_deref(), &a.kinds, &settings, a.scale)?;
    if let Some(clouds) = &a.clouds {
        // Only the pairs both of whose clouds are listed (e.g. the clouds a training run held out).
        let names: Vec<String> = read_entries(&a.pairs, &a.kinds)?
            .into_iter()
            .filter(|e| clouds.contains(&cloud_name(&e.src)) && clouds.contains(&cloud_name(&e.tgt)))
            .map(|e| e.name)
            .collect();
        pairs.retain(|p| names.contains(&p.name));
        if pairs.is_empty() {
            return Err(TrainError::Config(format!(
                "no pair of {} is made only of the clouds {}",
                a.pairs.display(),
                clouds.join(", ")
            )));
        }
    }
    let bar = if a.json { ProgressBar::hidden() } else { ProgressBar::new(pairs.len() as u64) };
    if a.ablation {
        let kinds: Vec<PairKind> = match a.info {
            Some(_) => vec![PairKind::Indoor; pairs.len()],
            None => {
                let entries = read_entries(&a.pairs, &a.kinds)?;
                let kind_of =
                    |name: &str| entries.iter().find(|e| e.name == name).map(|e| PairKind::from_name(&e.kind));
                pairs.iter().map(|p| kind_of(&p.name).unwrap_or(PairKind::Indoor)).collect()
            }
        };
        let results = cofinet_train::ablation::run(model, &settings, &pairs, &kinds, |name| {
            bar.set_message(name.to_owned());
            bar.inc(1);
        });
        bar.finish_and_clear();
        if a.json {
            println!("{}", serde_json::to_string_pretty(&results).map_err(|e| TrainError::Config(e.to_string()))?);
        } else {
            print!("{}", cofinet_train::ablation::format_tables(&results));
        }
        return Ok(());
    }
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
    let model =
        cofinet_model::checkpoint::load(CoFiNet::new(&settings.model, 0, &burn::prelude::Device::flex()), &a.weights)?;
    // Step 2: write, then carry the training JSON along (naming the new file).
    if a.f16 {
        cofinet_model::checkpoint::save_safetensors_f16(&model, &a.out)?;
    } else {
        cofinet_model::checkpoint::save_safetensors(&model, &a.out)?;
    }
    let json = a.weights.with_extension("json");
    if let Ok(text) = std::fs::read_to_string(&json) {
        let mut v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| TrainError::Config(format!("{}: {e}", json.display())))?;
        v["weights"] = a.out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().into();
        let out_json = a.out.with_extension("json");
        std::fs::write(&out_json, serde_json::to_string_pretty(&v).unwrap_or_default())
            .map_err(|e| TrainError::Config(format!("{}: {e}", out_json.display())))?;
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
    println!(
        "wrote {} ({} steps, axes labelled: x steps 0 to {last}, y loss 0 to {:.2}; light: per step, dark: mean of {})",
        a.out.display(),
        losses.len(),
        1.05 * max,
        a.window
    );
    Ok(())
}

fn pairs(a: PairsArgs) -> Result<(), TrainError> {
    let mut cfg = TrainConfig { voxel: a.voxel, seed: a.seed, ..TrainConfig::default() };
    a.pairs.apply(&mut cfg);
    cfg.validate()?;
    let source = source_for(&a.pairs.spec(None), &cfg)?;
    eprintln!("data: {}", source.describe());
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(a.seed);
    let names = cofinet_train::calibrate::write_pairs(
        source.as_ref(),
        0,
        a.count,
        "indoor-rgbd",
        1.5 * cfg.voxel as f64,
        &a.out,
        |p| prepare_pair(&p, &cfg, &mut rng),
    )?;
    println!("{} pairs written to {}", names.len(), a.out.join("pairs.json").display());
    Ok(())
}

fn calibrate(a: CalibrateArgs) -> Result<(), TrainError> {
    use cofinet_train::calibrate::{choose, score, sweep};
    let settings = settings_for(&a.weights, None);
    let (model, pairs) = load_inputs(&a.weights, &a.pairs, None, &a.kinds, &settings, 1.0)?;
    let current = settings.confidence;
    let bar = ProgressBar::new(pairs.len() as u64);
    let report = run_eval(&a.weights, model, settings, &pairs, |r| {
        bar.set_message(r.name.clone());
        bar.inc(1);
    });
    bar.finish_and_clear();
    let scored = sweep(&report.pairs);
    let chosen = choose(&scored, a.precision);
    let now = score(&current, &report.pairs);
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
            "{name:<9} inliers >= {:<4} fraction >= {:<5} clique >= {:<3} fitness >= {:<5}  flagged {:>3}, right {:>3}, registered {:>3}  precision {:.3} recall {:.3}",
            s.min_inliers,
            s.min_inlier_fraction,
            s.min_clique,
            s.min_fitness,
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

fn synth_sequence(a: SynthSequenceArgs) -> Result<(), TrainError> {
    use cofinet::synth::{SequenceSettings, make_sequence};
    let settings =
        SequenceSettings { frames: a.frames, step: a.step, turn_deg: a.turn_deg, ..SequenceSettings::default() };
    let seq = make_sequence(a.seed, &settings).map_err(|e| TrainError::Config(format!("synth-sequence: {e}")))?;
    std::fs::create_dir_all(&a.out).map_err(|e| TrainError::io(&a.out, e))?;
    for (i, frame) in seq.frames.iter().enumerate() {
        let path = a.out.join(format!("frame_{i:06}.ply"));
        cofinet::io::write_ply(&path, frame, cofinet::io::PlyFormat::BinaryLittleEndian)
            .map_err(|e| TrainError::io(&path, e))?;
    }
    let gt = a.out.join("poses_gt.txt");
    cofinet::io::write_kitti_poses(&gt, &seq.poses).map_err(|e| TrainError::io(&gt, e))?;
    let points: usize = seq.frames.iter().map(Vec::len).sum();
    println!(
        "{} frames ({} points on average) and {} written to {}",
        seq.frames.len(),
        points / seq.frames.len().max(1),
        gt.display(),
        a.out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train(a) => train(*a),
        Command::Eval(a) => eval(a),
        Command::Export(a) => export(a),
        Command::Plot(a) => plot(a),
        Command::Pairs(a) => pairs(a),
        Command::Calibrate(a) => calibrate(a),
        Command::SynthSequence(a) => synth_sequence(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
