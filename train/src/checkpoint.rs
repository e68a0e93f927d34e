//! Checkpoints: `step_NNNNNNN.safetensors` (weights, official key names, via cofinet-network),
//! `step_NNNNNNN.optim.bpk` (Adam moments and step counts, burn's optimizer record) and `step_NNNNNNN.json`
//! (step, lr, config, and the parameter ids the optimizer record is keyed by). `latest.json` names the newest.
//!
//! burn keys optimizer state by parameter id, and a freshly built model gets fresh ids; on resume the saved ids
//! are written back into the loaded model before the optimizer record is applied, so the Adam moments line up.

use crate::config::TrainConfig;
use crate::data::PairSource;
use crate::error::TrainError;
use crate::trainer::{Trainer, make_optimizer};
use burn::prelude::*;
use burn::store::ModuleSnapshot;
use cofinet_network::CoFiNet;
use cofinet_network::checkpoint::{load_safetensors, save_safetensors};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The JSON side of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Steps taken (the next step to run).
    pub step: u64,
    /// Learning rate of the next step.
    pub lr: f64,
    /// The run's configuration (architecture, voxel, schedule).
    pub config: TrainConfig,
    /// Weights file name (same folder).
    pub weights: String,
    /// Optimizer state file name (same folder).
    pub optimizer: String,
    /// Module path -> parameter id.
    pub param_ids: BTreeMap<String, u64>,
}

fn write_json(path: &Path, meta: &CheckpointMeta) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(meta).map_err(|e| TrainError::io(path, e))?;
    std::fs::write(path, text).map_err(|e| TrainError::io(path, e))
}

/// Reads a checkpoint JSON (a `step_*.json`, `latest.json`, or a folder holding `latest.json`).
pub fn read_meta(path: &Path) -> Result<(CheckpointMeta, PathBuf), TrainError> {
    let file = if path.is_dir() { path.join("latest.json") } else { path.to_path_buf() };
    let text = std::fs::read_to_string(&file).map_err(|e| TrainError::io(&file, e))?;
    let meta: CheckpointMeta =
        serde_json::from_str(&text).map_err(|e| TrainError::io(&file, format!("not a checkpoint JSON: {e}")))?;
    let dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok((meta, dir))
}

/// Module path -> parameter id of every parameter.
fn param_ids(model: &CoFiNet) -> BTreeMap<String, u64> {
    model.collect(None, None, false).into_iter().filter_map(|t| t.param_id.map(|id| (t.name, id))).collect()
}

/// Gives the model's parameters the saved ids (values unchanged). Checkpoints written before every
/// attention projection had its own parameter recorded one id for q, k, v and merge; only the first
/// parameter (in name order) of such a group takes the saved id and the Adam state keyed by it, the others
/// keep their fresh ids and start with fresh moments. Returns how many saved ids were not reused.
fn restore_param_ids(model: &mut CoFiNet, ids: &BTreeMap<String, u64>) -> Result<usize, TrainError> {
    let mut tensors = model.collect(None, None, false);
    tensors.sort_by(|a, b| a.name.cmp(&b.name));
    let mut taken = std::collections::HashSet::new();
    let mut shared = 0;
    for t in &mut tensors {
        if let Some(&id) = ids.get(&t.name) {
            if taken.insert(id) {
                t.param_id = Some(id);
            } else {
                shared += 1;
            }
        }
    }
    let result = model.apply(tensors, None, None, false);
    match result.errors.first() {
        Some(e) => Err(TrainError::Config(format!("restoring parameter ids: {e}"))),
        None => Ok(shared),
    }
}

/// Writes a checkpoint of `trainer` into `dir`; returns the JSON path.
pub fn save(trainer: &Trainer, dir: &Path) -> Result<PathBuf, TrainError> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let stem = format!("step_{:07}", trainer.step);
    // Step 1: weights and optimizer state.
    let weights = format!("{stem}.safetensors");
    save_safetensors(&trainer.model, &dir.join(&weights))?;
    let optimizer = format!("{stem}.optim.bpk");
    let opath = dir.join(&optimizer);
    trainer.optim.save(&opath).map_err(|e| TrainError::Optimizer { path: opath.clone(), message: format!("{e:?}") })?;
    // Step 2: metadata, then the latest pointer.
    let meta = CheckpointMeta {
        step: trainer.step,
        lr: trainer.cfg.lr_at(trainer.step),
        config: trainer.cfg.clone(),
        weights,
        optimizer,
        param_ids: param_ids(&trainer.model),
    };
    let json = dir.join(format!("{stem}.json"));
    write_json(&json, &meta)?;
    write_json(&dir.join("latest.json"), &meta)?;
    Ok(json)
}

/// Rebuilds a trainer from a checkpoint (weights, Adam state, step). `steps` overrides the total step count.
pub fn resume(path: &Path, source: Box<dyn PairSource>, steps: Option<u64>) -> Result<Trainer, TrainError> {
    let (meta, dir) = read_meta(path)?;
    let mut cfg = meta.config.clone();
    if let Some(s) = steps {
        cfg.steps = s;
    }
    cfg.validate()?;
    // Step 1: weights into a model on the autodiff device, with the saved parameter ids.
    let device = Device::flex().autodiff();
    let mut model = load_safetensors(CoFiNet::new(&cfg.model_config(), cfg.seed, &device), &dir.join(&meta.weights))?;
    let shared = restore_param_ids(&mut model, &meta.param_ids)?;
    if shared > 0 {
        eprintln!(
            "resume: {shared} parameters shared an id with another in the checkpoint; they continue with fresh Adam moments"
        );
    }
    // Step 2: optimizer state, read into memory (a record loaded from the file reads its tensors lazily, so a
    // checkpoint folder removed or pruned later would fail the first update).
    let opath = dir.join(&meta.optimizer);
    let bytes =
        std::fs::read(&opath).map_err(|e| TrainError::Optimizer { path: opath.clone(), message: e.to_string() })?;
    let optim = make_optimizer(&cfg)
        .from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .map_err(|e| TrainError::Optimizer { path: opath.clone(), message: format!("{e:?}") })?;
    Ok(Trainer::from_parts(cfg, model, optim, meta.step, source))
}

/// A trainer that starts from trained weights (a project `.safetensors` or an official `.pth`) with a fresh
/// optimizer (no Adam state ships with them), at step `step` so the learning-rate schedule and the per-step
/// seeds continue where those weights stopped.
pub fn warm_start(
    weights: &Path,
    cfg: TrainConfig,
    step: u64,
    source: Box<dyn PairSource>,
) -> Result<Trainer, TrainError> {
    cfg.validate()?;
    let device = Device::flex().autodiff();
    let model = cofinet_network::checkpoint::load(CoFiNet::new(&cfg.model_config(), cfg.seed, &device), weights)?;
    Ok(Trainer::from_parts(cfg.clone(), model, make_optimizer(&cfg), step, source))
}

/// What a weights file's JSON (`W.safetensors` -> `W.json`) says: a checkpoint's or a shipped card's. Only
/// these fields are read, so a card without optimizer state works as well as a checkpoint.
#[derive(Deserialize)]
struct WeightsMeta {
    step: Option<u64>,
    config: TrainConfig,
}

fn weights_meta(weights: &Path) -> Option<WeightsMeta> {
    let text = std::fs::read_to_string(weights.with_extension("json")).ok()?;
    serde_json::from_str(&text).ok()
}

/// The step recorded next to a weights file, if any.
pub fn step_for_weights(weights: &Path) -> Option<u64> {
    weights_meta(weights).and_then(|m| m.step)
}

/// The training config stored next to a weights file, if there is one.
pub fn config_for_weights(weights: &Path) -> Option<TrainConfig> {
    weights_meta(weights).map(|m| m.config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_card_json_gives_the_training_config_and_step() {
        let w = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/cofinet-indoor-light.safetensors");
        let cfg = config_for_weights(&w).expect("weights/cofinet-indoor-light.json holds a config");
        assert_eq!(cfg.voxel, 0.05);
        assert!(step_for_weights(&w).is_some_and(|s| s > 0));
        assert!(config_for_weights(Path::new("/nonexistent/w.safetensors")).is_none());
    }
}
