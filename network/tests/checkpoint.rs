//! Weights: safetensors round trip, and clear errors for a wrong key, a wrong shape, a missing tensor and a
//! truncated file.

use burn::prelude::*;
use burn::store::{ModuleSnapshot, bridge};
use cofinet_network::checkpoint::{
    CheckpointError, load_pth, load_safetensors, save_safetensors, save_safetensors_f16,
};
use cofinet_network::{CoFiNet, ModelConfig};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("cofinet-ckpt-{}-{name}", std::process::id()))
}

fn small() -> ModelConfig {
    ModelConfig { first_feats_dim: 32, gnn_feats_dim: 64, final_feats_dim: 16, ..ModelConfig::default() }
}

/// All parameters of a model as (official key, shape, values), sorted by key.
fn tensors(model: &CoFiNet, path_for_keys: &std::path::Path) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    // Save through the real writer, then read the file back with a minimal safetensors parser.
    save_safetensors(model, path_for_keys).expect("save");
    read_safetensors(&std::fs::read(path_for_keys).expect("read"))
}

/// A minimal safetensors reader/writer for crafting broken files (float32 only).
fn read_safetensors(bytes: &[u8]) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("len")) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).expect("json");
    let data = &bytes[8 + n..];
    let mut out = Vec::new();
    for (k, v) in header.as_object().expect("object") {
        if k == "__metadata__" {
            continue;
        }
        let shape: Vec<usize> =
            v["shape"].as_array().expect("shape").iter().map(|x| x.as_u64().expect("dim") as usize).collect();
        let off: Vec<usize> =
            v["data_offsets"].as_array().expect("offsets").iter().map(|x| x.as_u64().expect("off") as usize).collect();
        let vals = data[off[0]..off[1]].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        out.push((k.clone(), shape, vals));
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn write_safetensors(path: &std::path::Path, tensors: &[(String, Vec<usize>, Vec<f32>)]) {
    let mut header = serde_json::Map::new();
    let mut data = Vec::new();
    for (k, shape, vals) in tensors {
        let start = data.len();
        for v in vals {
            data.extend_from_slice(&v.to_le_bytes());
        }
        header.insert(
            k.clone(),
            serde_json::json!({"dtype": "F32", "shape": shape, "data_offsets": [start, data.len()]}),
        );
    }
    let h = serde_json::to_vec(&header).expect("json");
    let mut bytes = (h.len() as u64).to_le_bytes().to_vec();
    bytes.extend(h);
    bytes.extend(data);
    std::fs::write(path, bytes).expect("write");
}

#[test]
fn safetensors_round_trip_is_exact_and_uses_official_keys() {
    let device = Device::flex();
    let a = CoFiNet::new(&small(), 1, &device);
    let p = tmp("roundtrip.safetensors");
    let original = tensors(&a, &p);
    assert!(original.iter().any(|t| t.0 == "decoder.decoder_blocks.5.mlp.weight"), "official decoder key");
    assert!(original.iter().any(|t| t.0 == "sattn1.mlp.3.bias"), "official mlp key");
    let b = load_safetensors(CoFiNet::new(&small(), 2, &device), &p).expect("load");
    let again = tensors(&b, &tmp("roundtrip2.safetensors"));
    assert_eq!(original, again);
    assert!(b.collect(None, None, false).iter().all(|t| bridge::to_data(t).is_ok()));
}

#[test]
fn broken_files_give_errors_naming_the_key() {
    let device = Device::flex();
    let model = CoFiNet::new(&small(), 1, &device);
    let good = tensors(&model, &tmp("good.safetensors"));
    let fresh = || CoFiNet::new(&small(), 3, &device);

    // An unexpected (renamed) key.
    let mut renamed = good.clone();
    renamed[0].0 = "encoder.not_a_layer.weight".into();
    let p = tmp("renamed.safetensors");
    write_safetensors(&p, &renamed);
    let e = load_safetensors(fresh(), &p).expect_err("renamed key must fail");
    assert!(matches!(&e, CheckpointError::Unexpected { key, .. } if key == "encoder.not_a_layer.weight"), "{e}");
    assert!(e.to_string().contains("encoder.not_a_layer.weight"));

    // A missing key.
    let p = tmp("missing.safetensors");
    write_safetensors(&p, &good[1..]);
    let e = load_safetensors(fresh(), &p).expect_err("missing key must fail");
    assert!(matches!(&e, CheckpointError::Missing { .. }), "{e}");
    assert!(e.to_string().contains(&good[0].0), "{e}");

    // A wrong shape.
    let mut reshaped = good.clone();
    let i = reshaped.iter().position(|t| t.0 == "final_proj.bias").expect("key");
    reshaped[i].1 = vec![reshaped[i].2.len() - 1];
    reshaped[i].2.pop();
    let p = tmp("shape.safetensors");
    write_safetensors(&p, &reshaped);
    let e = load_safetensors(fresh(), &p).expect_err("wrong shape must fail");
    assert!(matches!(&e, CheckpointError::Shape { key, .. } if key == "final_proj.bias"), "{e}");

    // A truncated file.
    let bytes = std::fs::read(tmp("good.safetensors")).expect("read");
    let p = tmp("truncated.safetensors");
    std::fs::write(&p, &bytes[..bytes.len() / 2]).expect("write");
    let e = load_safetensors(fresh(), &p).expect_err("truncated file must fail");
    assert!(matches!(&e, CheckpointError::Read { .. }), "{e}");
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn official_checkpoint_loads_and_truncated_checkpoint_fails() {
    let dir = PathBuf::from(env!("COFINET_SHARED_DIR")).join("reference/cofinet");
    let pth = dir.join("weights_random_seed0.pth");
    let device = Device::flex();
    let model = load_pth(CoFiNet::new(&ModelConfig::default(), 7, &device), &pth).expect("official layout loads");
    // 5,481,195 parameters, as the reference counts them (kernel points and unused scalars included).
    assert_eq!(model.num_params(), 5_481_195);
    let bytes = std::fs::read(&pth).expect("read");
    let p = tmp("truncated.pth");
    std::fs::write(&p, &bytes[..bytes.len() / 3]).expect("write");
    let e = load_pth(CoFiNet::new(&ModelConfig::default(), 7, &device), &p).expect_err("truncated .pth must fail");
    assert!(matches!(&e, CheckpointError::Read { .. }), "{e}");
    // A checkpoint of another architecture: the 3DMatch file into a smaller network.
    let e = load_pth(CoFiNet::new(&small(), 7, &device), &pth).expect_err("wrong architecture must fail");
    assert!(matches!(&e, CheckpointError::Shape { .. }), "{e}");
}

/// No two parameters share an id (the optimiser keys gradients and state by id), for a fresh model and
/// for a model loaded from the project's format.
#[test]
fn every_parameter_has_its_own_id_fresh_and_loaded() {
    let distinct = assert_distinct_ids;
    let device = Device::flex();
    let fresh = CoFiNet::new(&small(), 3, &device);
    distinct(&fresh, "fresh model");
    let p = tmp("ids.safetensors");
    save_safetensors(&fresh, &p).expect("save");
    distinct(&load_safetensors(CoFiNet::new(&small(), 4, &device), &p).expect("load"), "loaded safetensors");
    let _ = std::fs::remove_file(&p);
}

fn assert_distinct_ids(m: &CoFiNet, what: &str) {
    let snaps = m.collect(None, None, false);
    let mut seen = std::collections::HashMap::new();
    for t in &snaps {
        let id = t.param_id.expect("parameter id");
        if let Some(other) = seen.insert(id, t.name.clone()) {
            panic!("{what}: {} and {other} share parameter id {id}", t.name);
        }
    }
    assert!(snaps.len() > 100, "{what}: only {} parameters", snaps.len());
}

/// The same for the official checkpoints (the random-weight one and the one whose projections all differ).
#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn every_parameter_of_an_official_checkpoint_has_its_own_id() {
    let dir = PathBuf::from(env!("COFINET_SHARED_DIR")).join("reference/cofinet");
    let device = Device::flex();
    for pth in [dir.join("weights_random_seed0.pth"), dir.join("distinct_attention/weights_distinct_attention.pth")] {
        assert_distinct_ids(
            &load_pth(CoFiNet::new(&ModelConfig::default(), 7, &device), &pth).expect("official layout loads"),
            &pth.display().to_string(),
        );
    }
}

/// Float16 files are half the size and load back within float16 precision (relative 2^-11, plus the
/// subnormal floor for tiny values).
#[test]
fn float16_files_are_half_the_size_and_load_back_within_precision() {
    let device = Device::flex();
    let a = CoFiNet::new(&small(), 3, &device);
    let (p32, p16) = (tmp("f32.safetensors"), tmp("f16.safetensors"));
    let original = tensors(&a, &p32);
    save_safetensors_f16(&a, &p16).expect("save f16");
    let (n32, n16) = (std::fs::metadata(&p32).expect("f32").len(), std::fs::metadata(&p16).expect("f16").len());
    let ratio = n16 as f64 / n32 as f64;
    assert!((0.45..0.55).contains(&ratio), "{n16} vs {n32} bytes");
    let b = load_safetensors(CoFiNet::new(&small(), 4, &device), &p16).expect("load f16");
    let back = tensors(&b, &tmp("f16-back.safetensors"));
    assert_eq!(original.len(), back.len());
    for ((ka, sa, va), (kb, sb, vb)) in original.iter().zip(&back) {
        assert_eq!((ka, sa), (kb, sb));
        for (x, y) in va.iter().zip(vb) {
            assert!((x - y).abs() <= x.abs() / 2048.0 + 1e-7, "{ka}: {x} vs {y}");
        }
    }
    // And it is not the seed-4 model it was loaded into.
    assert_ne!(back, tensors(&CoFiNet::new(&small(), 4, &device), &tmp("seed4.safetensors")));
}
