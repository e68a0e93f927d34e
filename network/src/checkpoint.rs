//! Weights in and out: the official trainer checkpoint (`.pth`, a dict with `state_dict`) read directly,
//! and the project's safetensors files (official key names and layouts) both ways. Every tensor is checked:
//! a missing, unexpected or mis-shaped key is an error naming it.

use crate::network::CoFiNet;
use burn::module::Module;
use burn::store::{ModuleSnapshot, ModuleStore, PytorchStore, SafetensorsStore, bridge};
use burn::tensor::TensorData;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why weights could not be loaded or saved.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read or parsed (missing, truncated, not a checkpoint).
    #[error("{path}: cannot read weights: {message}")]
    Read { path: PathBuf, message: String },
    /// A tensor the network needs is not in the file.
    #[error("{path}: missing tensor '{key}' (expected shape {expected:?})")]
    Missing { path: PathBuf, key: String, expected: Vec<usize> },
    /// The file holds a tensor the network does not have.
    #[error(
        "{path}: unexpected tensor '{key}' (shape {found:?}); is this a CoFiNet checkpoint of the same architecture?"
    )]
    Unexpected { path: PathBuf, key: String, found: Vec<usize> },
    /// A tensor has the wrong shape.
    #[error("{path}: tensor '{key}' has shape {found:?}, the network expects {expected:?}")]
    Shape { path: PathBuf, key: String, expected: Vec<usize>, found: Vec<usize> },
    /// Writing failed.
    #[error("{path}: cannot write weights: {message}")]
    Write { path: PathBuf, message: String },
}

/// Official key -> our module path, applied in order (the inverse is used when saving).
const REMAPS: [(&str, &str); 5] = [
    (r"^decoder\.decoder_blocks\.1\.", "decoder.decoder_blocks.0."),
    (r"^decoder\.decoder_blocks\.3\.", "decoder.decoder_blocks.1."),
    (r"^decoder\.decoder_blocks\.5\.", "decoder.decoder_blocks.2."),
    (r"\.mlp\.0\.", ".mlp.conv1."),
    (r"\.mlp\.3\.", ".mlp.conv2."),
];

/// Our module path -> official key.
const REMAPS_BACK: [(&str, &str); 5] = [
    (r"^decoder\.decoder_blocks\.2\.", "decoder.decoder_blocks.5."),
    (r"^decoder\.decoder_blocks\.1\.", "decoder.decoder_blocks.3."),
    (r"^decoder\.decoder_blocks\.0\.", "decoder.decoder_blocks.1."),
    (r"\.mlp\.conv1\.", ".mlp.0."),
    (r"\.mlp\.conv2\.", ".mlp.3."),
];

fn read_err(path: &Path, e: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Read { path: path.to_path_buf(), message: e.to_string() }
}

/// Checks `tensors` (already in our key space) against the model's own parameters and applies them.
/// Scalars stored with shape () load into our shape-(1) parameters; float64/float16 data is cast to float32.
fn check_and_apply(
    model: &mut CoFiNet,
    path: &Path,
    tensors: &BTreeMap<String, burn::store::burn_pack::Tensor>,
) -> Result<(), CheckpointError> {
    // Step 1: what the network expects.
    let expected: BTreeMap<String, Vec<usize>> =
        model.collect(None, None, false).into_iter().map(|t| (t.name.clone(), t.shape.to_vec())).collect();
    // Step 2: every file tensor must be expected, with the right shape.
    let mut ready = Vec::with_capacity(tensors.len());
    for (key, t) in tensors {
        let found = t.shape.to_vec();
        let Some(want) = expected.get(key) else {
            return Err(CheckpointError::Unexpected { path: path.to_path_buf(), key: key.clone(), found });
        };
        let scalar_ok = found.is_empty() && want == &vec![1];
        if &found != want && !scalar_ok {
            return Err(CheckpointError::Shape {
                path: path.to_path_buf(),
                key: key.clone(),
                expected: want.clone(),
                found,
            });
        }
        let data = bridge::to_data(t).map_err(|e| read_err(path, format!("tensor '{key}': {e}")))?;
        let values: Vec<f32> =
            data.try_into_vec_as::<f32>().map_err(|e| read_err(path, format!("tensor '{key}': {e:?}")))?;
        ready.push(bridge::from_data(TensorData::new(values, want.clone()), key.clone(), None));
    }
    // Step 3: every expected tensor must be present.
    if let Some((key, shape)) = expected.iter().find(|(k, _)| !tensors.contains_key(*k)) {
        return Err(CheckpointError::Missing { path: path.to_path_buf(), key: key.clone(), expected: shape.clone() });
    }
    // Step 4: apply.
    let result = model.apply(ready, None, None, false);
    if let Some(e) = result.errors.first() {
        return Err(read_err(path, e));
    }
    Ok(())
}

/// Loads an official trainer checkpoint (`best_3dmatch.pth`, or `weights_random_seed0.pth`) into `model`.
pub fn load_pth(model: CoFiNet, path: &Path) -> Result<CoFiNet, CheckpointError> {
    let mut model = model;
    let mut store = PytorchStore::from_file(path).with_top_level_key("state_dict").map_indices_contiguous(false);
    for (from, to) in REMAPS {
        store = store.with_key_remapping(from, to);
    }
    let tensors = store.get_all_tensors().map_err(|e| read_err(path, e))?.clone();
    check_and_apply(&mut model, path, &tensors)?;
    Ok(model)
}

/// Loads a project safetensors file (official key names) into `model`.
pub fn load_safetensors(model: CoFiNet, path: &Path) -> Result<CoFiNet, CheckpointError> {
    let mut model = model;
    let mut store = SafetensorsStore::from_file(path);
    for (from, to) in REMAPS {
        store = store.with_key_remapping(from, to);
    }
    let tensors = store.get_all_tensors().map_err(|e| read_err(path, e))?.clone();
    check_and_apply(&mut model, path, &tensors)?;
    Ok(model)
}

/// Loads project safetensors held in memory (e.g. weights embedded in a binary); `name` stands for the
/// path in errors.
pub fn load_safetensors_bytes(model: CoFiNet, bytes: &[u8], name: &Path) -> Result<CoFiNet, CheckpointError> {
    let mut model = model;
    let mut store = SafetensorsStore::from_bytes(Some(bytes.to_vec()));
    for (from, to) in REMAPS {
        store = store.with_key_remapping(from, to);
    }
    let tensors = store.get_all_tensors().map_err(|e| read_err(name, e))?.clone();
    check_and_apply(&mut model, name, &tensors)?;
    Ok(model)
}

/// Saves `model` as safetensors with the official key names and tensor layouts (float32).
pub fn save_safetensors(model: &CoFiNet, path: &Path) -> Result<(), CheckpointError> {
    let mut store = SafetensorsStore::from_file(path).overwrite(true).metadata("format", "cofinet-rs/1");
    for (from, to) in REMAPS_BACK {
        store = store.with_key_remapping(from, to);
    }
    model
        .valid()
        .save_into(&mut store)
        .map_err(|e| CheckpointError::Write { path: path.to_path_buf(), message: e.to_string() })
}

/// Saves `model` like [`save_safetensors`], with every float32 tensor stored as float16 (half the size; the
/// loader casts back to float32).
pub fn save_safetensors_f16(model: &CoFiNet, path: &Path) -> Result<(), CheckpointError> {
    save_safetensors(model, path)?;
    let write_err = |m: String| CheckpointError::Write { path: path.to_path_buf(), message: m };
    let bytes = std::fs::read(path).map_err(|e| write_err(e.to_string()))?;
    std::fs::write(path, safetensors_to_f16(&bytes).map_err(write_err)?).map_err(|e| write_err(e.to_string()))
}

/// A safetensors file with its F32 tensors converted to F16 (others copied).
fn safetensors_to_f16(bytes: &[u8]) -> Result<Vec<u8>, String> {
    // Step 1: the header, an 8-byte little-endian length and a JSON map name -> {dtype, shape, data_offsets}.
    let n = bytes.get(..8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as usize).ok_or("truncated")?;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(bytes.get(8..8 + n).ok_or("truncated header")?).map_err(|e| e.to_string())?;
    let data = &bytes[8 + n..];
    // Step 2: tensors in data order, converted, with new offsets.
    let mut entries: Vec<(String, serde_json::Value)> = header.into_iter().collect();
    let offsets = |v: &serde_json::Value| -> Option<(usize, usize)> {
        let o = v.get("data_offsets")?.as_array()?;
        Some((o.first()?.as_u64()? as usize, o.get(1)?.as_u64()? as usize))
    };
    entries.sort_by_key(|(_, v)| offsets(v).map_or(0, |o| o.0));
    let (mut out_header, mut out_data) = (serde_json::Map::new(), Vec::with_capacity(data.len() / 2));
    for (name, mut v) in entries {
        let Some((start, end)) = offsets(&v) else {
            out_header.insert(name, v); // __metadata__
            continue;
        };
        let raw = data.get(start..end).ok_or_else(|| format!("tensor {name}: offsets past the end"))?;
        let begin = out_data.len();
        if v.get("dtype").and_then(|d| d.as_str()) == Some("F32") {
            for c in raw.chunks_exact(4) {
                let x = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
                out_data.extend_from_slice(&half::f16::from_f32(x).to_le_bytes());
            }
            v["dtype"] = "F16".into();
        } else {
            out_data.extend_from_slice(raw);
        }
        v["data_offsets"] = serde_json::json!([begin, out_data.len()]);
        out_header.insert(name, v);
    }
    // Step 3: reassemble (header padded with spaces to 8 bytes, as writers do).
    let mut h = serde_json::to_vec(&out_header).map_err(|e| e.to_string())?;
    h.resize(h.len().div_ceil(8) * 8, b' ');
    let mut out = Vec::with_capacity(8 + h.len() + out_data.len());
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&out_data);
    Ok(out)
}

/// Loads weights by extension: `.pth`/`.pt` (official) or `.safetensors` (project).
pub fn load(model: CoFiNet, path: &Path) -> Result<CoFiNet, CheckpointError> {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("pth") | Some("pt") | Some("tar") => load_pth(model, path),
        Some("safetensors") => load_safetensors(model, path),
        _ => Err(read_err(path, "unknown weights format: use .pth (official checkpoint) or .safetensors")),
    }
}
