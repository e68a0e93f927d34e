//! `cofinet-weights eval`.

use cofinet_geometry::eval::PairKind;
use cofinet_registrar::{Estimator, MatchSource, PoseEstimator, Preset, RegistrarSettings};
use cofinet_train::data::{cloud_name, read_entries};
use cofinet_train::error::TrainError;
use cofinet_train::eval::{format_table, load_inputs, run_eval, settings_for};
use indicatif::ProgressBar;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub(crate) struct EvalArgs {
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

pub(crate) fn eval(a: EvalArgs) -> Result<(), TrainError> {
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
