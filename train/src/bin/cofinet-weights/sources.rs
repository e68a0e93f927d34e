//! The pair source `train` and `pairs` share: its flags, and the source they build.

use cofinet_train::config::{SourceKind, SourceSpec, TrainConfig};
use cofinet_train::data::{
    CropSettings, CropSource, FolderSource, FragmentSource, KittiSource, ListSource, MIN_OVERLAP, MixedSource,
    NamedCloud, PairSource, SyntheticSource, TrainPair, choose_scenes, distinct_clouds,
};
use cofinet_train::error::TrainError;
use std::path::{Path, PathBuf};

/// Where pairs come from (training, and `cofinet-weights pairs`).
#[derive(clap::Args, Debug)]
pub(crate) struct SourceArgs {
    /// Where training pairs come from (default: synthetic; a resumed run: the source stored in its
    /// checkpoint, with its --data, --kinds, --sequences and --info).
    #[arg(long, value_enum)]
    pub(crate) source: Option<SourceKind>,
    /// Pairs folder (pairs.json, or the 3DMatch benchmark layout) for --source folder / crops / mixed; for
    /// --source fragments the folder holding fragments/<scene>/ (e.g. ../shared/data/3dmatch-dev).
    #[arg(long)]
    pub(crate) data: Option<PathBuf>,
    /// Pair kinds to use from pairs.json (comma-separated; empty = all).
    #[arg(long, default_value = "indoor-rgbd", value_delimiter = ',')]
    pub(crate) kinds: Vec<String>,
    /// KITTI sequences for --source kitti (the seed trains on 00-05, validates on 06-07).
    #[arg(long, default_value = "00,01,02,03,04,05", value_delimiter = ',')]
    pub(crate) sequences: Vec<String>,
    /// Scenes of --source fragments (comma-separated; each a part of one scene folder's name, e.g.
    /// redkitchen,home_at).
    #[arg(long, value_delimiter = ',')]
    pub(crate) scenes: Vec<String>,
    /// Validate on fragment pairs of these scenes (--source fragments) instead of on training pairs, e.g.
    /// hotel3; they must not be among --scenes.
    #[arg(long, value_delimiter = ',')]
    pub(crate) validate_scenes: Option<Vec<String>>,
    /// Pair list (.pkl of src, tgt, rot, trans, overlap) for --source list; paths in it are relative to --data.
    #[arg(long)]
    pub(crate) info: Option<PathBuf>,
    /// Crop pairs' centre distance as a fraction of the crop radius, MIN,MAX (default 0.3,0.8: overlap
    /// about 0.4-0.8; 0.3,1.3 adds low-overlap pairs down to about 0.15, as in 3DLoMatch).
    #[arg(long, value_parser = range_arg::<f32>)]
    pub(crate) crop_offset: Option<[f32; 2]>,
    /// Synthetic pairs' accepted overlap range MIN,MAX (default 0.3,0.8).
    #[arg(long, value_parser = range_arg::<f64>)]
    pub(crate) synth_overlap: Option<[f64; 2]>,
    /// Crop every distinct cloud of --data except these (comma-separated file names without extension,
    /// e.g. 3dmatch_hotel3_cloud_bin_15), keeping them unseen for `cofinet-weights eval --clouds`. An empty value
    /// crops every cloud. Without the flag, crops come from the target cloud of each pair.
    #[arg(long, value_delimiter = ',', num_args = 0..)]
    pub(crate) hold_out: Option<Vec<String>>,
}

impl SourceArgs {
    /// The source these flags name, or `stored` (a resumed run's) when no --source is given.
    pub(crate) fn spec(&self, stored: Option<&SourceSpec>) -> SourceSpec {
        match (self.source, stored) {
            (None, Some(s)) => s.clone(),
            (kind, _) => SourceSpec {
                kind: kind.unwrap_or(SourceKind::Synthetic),
                data: self.data.clone(),
                kinds: self.kinds.clone(),
                sequences: self.sequences.clone(),
                info: self.info.clone(),
                scenes: self.scenes.clone(),
            },
        }
    }

    /// The data flags into `cfg` (they are stored in its checkpoints).
    pub(crate) fn apply(&self, cfg: &mut TrainConfig) {
        if let Some(r) = self.crop_offset {
            cfg.crop_offset = r;
        }
        if let Some(r) = self.synth_overlap {
            cfg.synth_overlap = r;
        }
        if let Some(v) = &self.validate_scenes {
            cfg.validate_scenes = v.iter().filter(|n| !n.is_empty()).cloned().collect();
        }
        if let Some(h) = &self.hold_out {
            cfg.crop_hold_out = Some(h.iter().filter(|n| !n.is_empty()).cloned().collect());
        }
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

pub(crate) fn source_for(a: &SourceSpec, cfg: &TrainConfig) -> Result<Box<dyn PairSource>, TrainError> {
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
        SourceKind::Fragments => Box::new(
            FragmentSource::open(&need_dir()?, &a.scenes, cfg.voxel, cfg.overlap_radius(), MIN_OVERLAP)?
                .shuffled(cfg.seed),
        ),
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

/// Validation pairs: with `validate_scenes`, pairs spread over the fragment pairs of those scenes (never
/// among the training scenes); else the first training pairs (held-in).
pub(crate) fn validation_pairs(
    spec: &SourceSpec,
    cfg: &TrainConfig,
    source: &dyn PairSource,
) -> Result<Vec<TrainPair>, TrainError> {
    let n = cfg.validate_pairs;
    if cfg.validate_scenes.is_empty() {
        let n = source.len().map_or(n, |l| l.min(n));
        return (0..n as u64).map(|i| source.pair(i).map_err(TrainError::from)).collect();
    }
    let dir = match (spec.kind, &spec.data) {
        (SourceKind::Fragments, Some(d)) => d,
        _ => return Err(TrainError::Config("--validate-scenes needs --source fragments with --data".into())),
    };
    let validation = choose_scenes(dir, &cfg.validate_scenes)?;
    let training = choose_scenes(dir, &spec.scenes)?;
    if let Some(both) = validation.iter().find(|s| training.contains(s)) {
        return Err(TrainError::Config(format!("scene {both} is both trained and validated on")));
    }
    let held = FragmentSource::open(dir, &cfg.validate_scenes, cfg.voxel, cfg.overlap_radius(), MIN_OVERLAP)?;
    eprintln!("validation: {n} of {}", held.describe());
    Ok(held.spread(n)?)
}
