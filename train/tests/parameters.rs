//! Every parameter is its own and every trainable one trains, over the whole model: no two parameters share
//! an id (a cloned module keeps its ids, and the optimiser, which keys gradients and Adam state by id, then
//! updates one tensor for all copies), and one optimiser step on a fixed batch changes every tensor but the
//! ones frozen on purpose. Checked for a fresh model, after a resume from a checkpoint, and after `--init`
//! from an official checkpoint whose attention projections all differ.

mod common;

use burn::store::{ModuleSnapshot, bridge};
use cofinet_network::CoFiNet;
use cofinet_train::checkpoint;
use cofinet_train::data::MemorySource;
use cofinet_train::trainer::Trainer;
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

/// Parameters that no step changes, by design, with the reason.
const FROZEN: [(&str, &str); 3] = [
    (
        "KPConv.kernel_points",
        "rigid KPConv: the kernel point dispositions are fixed (no gradient, as in the reference)",
    ),
    (
        "l_bin_score",
        "the fine slack is a constant 0 (paper section 3.3 uses no learned fine slack); the parameter only keeps the state-dict layout",
    ),
    ("encoder.epsilon", "an unused scalar of the official state dict, kept so official checkpoints load"),
];

fn frozen(name: &str) -> bool {
    FROZEN.iter().any(|(suffix, _)| name.ends_with(suffix))
}

/// Parameter name -> id, and name -> values.
fn snapshot(model: &CoFiNet) -> (BTreeMap<String, u64>, BTreeMap<String, Vec<f32>>) {
    let mut ids = BTreeMap::new();
    let mut values = BTreeMap::new();
    for t in model.collect(None, None, false) {
        let data = bridge::to_data(&t).expect("tensor data");
        values.insert(t.name.clone(), data.try_into_vec_as::<f32>().expect("f32 values"));
        ids.insert(t.name, t.param_id.expect("every tensor of the model is a parameter"));
    }
    (ids, values)
}

/// (a) No two parameters share an id: lists every group that does.
fn assert_distinct_ids(model: &CoFiNet, what: &str) {
    let (ids, _) = snapshot(model);
    let mut by_id: HashMap<u64, Vec<&str>> = HashMap::new();
    for (name, id) in &ids {
        by_id.entry(*id).or_default().push(name);
    }
    let mut shared: Vec<_> = by_id.into_values().filter(|names| names.len() > 1).collect();
    shared.sort();
    assert!(shared.is_empty(), "{what}: {} groups of parameters share one id: {shared:?}", shared.len());
}

/// (b) One optimiser step on the trainer's step-0 batch changes every parameter except [`FROZEN`], which
/// must stay bit-identical.
fn assert_one_step_changes_every_trainable_tensor(t: &mut Trainer, what: &str) {
    let (inputs, _, _) = t.inputs_for(t.step()).expect("inputs");
    let (_, before) = snapshot(t.model());
    t.update_on(&inputs, 1e-3).expect("update");
    let (_, after) = snapshot(t.model());
    let unchanged: Vec<&String> = before.keys().filter(|k| !frozen(k) && before[*k] == after[*k]).collect();
    assert!(
        unchanged.is_empty(),
        "{what}: {} of {} trainable tensors did not change in one step: {unchanged:?}",
        unchanged.len(),
        before.len()
    );
    let moved: Vec<&String> = before.keys().filter(|k| frozen(k) && before[*k] != after[*k]).collect();
    assert!(moved.is_empty(), "{what}: tensors frozen on purpose changed: {moved:?}");
}

fn source() -> Box<MemorySource> {
    Box::new(MemorySource { pairs: vec![common::tiny_pair(21)] })
}

#[test]
fn a_fresh_model_has_one_id_per_parameter_and_every_trainable_tensor_trains() {
    let mut t = Trainer::new(common::tiny_config(), source()).expect("trainer");
    assert_distinct_ids(t.model(), "fresh model");
    assert_one_step_changes_every_trainable_tensor(&mut t, "fresh model");
    // A second step from the first's Adam state: the update keeps the ids apart as well.
    assert_distinct_ids(t.model(), "after one step");
    assert_one_step_changes_every_trainable_tensor(&mut t, "second step");
}

#[test]
fn a_resumed_model_keeps_one_id_per_parameter_and_trains_every_tensor() {
    let mut t = Trainer::new(common::tiny_config(), source()).expect("trainer");
    t.train_step().expect("step");
    let dir = std::env::temp_dir().join(format!("cofinet-params-resume-{}", std::process::id()));
    let json = checkpoint::save(&t, &dir).expect("save");
    let mut r = checkpoint::resume(&json, source(), None).expect("resume");
    assert_distinct_ids(r.model(), "resumed model");
    // The checkpoint's files may go (pruned, moved) once the run has resumed.
    let _ = std::fs::remove_dir_all(&dir);
    assert_one_step_changes_every_trainable_tensor(&mut r, "resumed model");
}

/// Checkpoints written while q, k, v and merge shared one parameter id record that one id four times; a
/// resume from such a checkpoint gives the copies their own ids again.
#[test]
fn a_checkpoint_with_shared_attention_ids_resumes_with_distinct_ones() {
    let mut t = Trainer::new(common::tiny_config(), source()).expect("trainer");
    t.train_step().expect("step");
    let dir = std::env::temp_dir().join(format!("cofinet-params-shared-{}", std::process::id()));
    let json = checkpoint::save(&t, &dir).expect("save");
    // Rewrite the ids as such a checkpoint has them: proj.1, proj.2 and merge take proj.0's id.
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
    let ids = meta["param_ids"].as_object_mut().expect("param_ids");
    let names: Vec<String> = ids.keys().filter(|k| k.contains(".attn.proj.0.")).cloned().collect();
    for q in names {
        for other in ["proj.1", "proj.2", "merge"] {
            let id = ids[&q].clone();
            ids.insert(q.replace("proj.0", other), id);
        }
    }
    std::fs::write(&json, serde_json::to_string(&meta).expect("json")).expect("write");
    let mut r = checkpoint::resume(&json, source(), None).expect("resume");
    let _ = std::fs::remove_dir_all(&dir);
    assert_distinct_ids(r.model(), "resumed from shared ids");
    assert_one_step_changes_every_trainable_tensor(&mut r, "resumed from shared ids");
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn init_from_an_official_checkpoint_keeps_its_values_and_trains_every_tensor() {
    let pth = PathBuf::from(env!("COFINET_SHARED_DIR"))
        .join("reference/cofinet/distinct_attention/weights_distinct_attention.pth");
    // The official 3DMatch architecture at the reference voxel, on the tiny pair.
    let cfg = cofinet_train::TrainConfig {
        model: Default::default(),
        voxel: 0.025,
        max_points: 1500,
        corr_sel: 8,
        rotate: false,
        noise: 0.0,
        ..Default::default()
    };
    let mut t = checkpoint::warm_start(&pth, cfg.clone(), 0, source()).expect("--init from the official checkpoint");
    assert_distinct_ids(t.model(), "--init from .pth");
    // The file's q, k, v and merge differ, and each landed in its own place.
    let (_, values) = snapshot(t.model());
    for module in ["sattn1", "cattn", "sattn2", "l_sattn1", "l_cattn", "l_sattn2"] {
        let names = ["proj.0", "proj.1", "proj.2", "merge"].map(|p| format!("{module}.attn.{p}.weight"));
        for i in 0..4 {
            for j in i + 1..4 {
                assert_ne!(
                    values[&names[i]], values[&names[j]],
                    "{} and {} are equal after loading",
                    names[i], names[j]
                );
            }
        }
    }
    assert_one_step_changes_every_trainable_tensor(&mut t, "--init from .pth");
}
