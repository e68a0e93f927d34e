//! Optimisation behaviour on a tiny synthetic pair: one step lowers the loss on a fixed batch, ~50 steps
//! overfit the pair, and resuming from a checkpoint (weights + Adam state) repeats the uninterrupted run.

mod common;

use cofinet_train::checkpoint;
use cofinet_train::config::OptimizerKind;
use cofinet_train::data::MemorySource;
use cofinet_train::trainer::Trainer;

fn trainer(cfg: cofinet_train::TrainConfig, seed: u64) -> Trainer {
    Trainer::new(cfg, Box::new(MemorySource { pairs: vec![common::tiny_pair(seed)] })).expect("trainer")
}

#[test]
fn one_step_lowers_the_loss_on_a_fixed_batch() {
    let mut t = trainer(common::tiny_config(), 11);
    let (inputs, _, _) = t.inputs_for(0).expect("inputs");
    let before = t.evaluate_on(&inputs).expect("loss").0;
    let during = t.update_on(&inputs, 1e-4).expect("update").0;
    let after = t.evaluate_on(&inputs).expect("loss").0;
    assert!((before - during).abs() < 1e-4 * before.abs().max(1.0), "{before} vs {during}");
    assert!(after < before, "loss did not drop: {before} -> {after}");
}

#[test]
fn fifty_steps_overfit_one_pair() {
    let cfg = cofinet_train::TrainConfig { steps: 50, ..common::tiny_config() };
    let mut t = trainer(cfg, 11);
    // A fixed batch of the pair (step 0's patches) measured before and after 50 steps on the same pair.
    let (fixed, _, _) = t.inputs_for(0).expect("inputs");
    let (before, c0, f0) = t.evaluate_on(&fixed).expect("loss");
    let losses: Vec<f32> = (0..50).map(|_| t.train_step().expect("step").loss).collect();
    let (after, c1, f1) = t.evaluate_on(&fixed).expect("loss");
    eprintln!(
        "overfit: fixed batch {before:.4} (c {c0:.4} f {f0:?}) -> {after:.4} (c {c1:.4} f {f1:?}); step losses {losses:?}"
    );
    assert!(after < 0.65 * before, "no clear drop: {before} -> {after}");
    assert!(f1 < f0, "fine loss did not drop: {f0:?} -> {f1:?}");
    assert!(c1 < c0, "coarse loss did not drop: {c0} -> {c1}");
}

#[test]
fn resume_repeats_the_uninterrupted_run() {
    // Augmentation on, so the per-step seeding is exercised too.
    let cfg = cofinet_train::TrainConfig {
        rotate: true,
        noise: 0.005,
        optimizer: OptimizerKind::Adam,
        ..common::tiny_config()
    };
    let mut a = trainer(cfg.clone(), 12);
    let full: Vec<f32> = (0..3).map(|_| a.train_step().expect("step").loss).collect();
    let mut b = trainer(cfg, 12);
    let first = b.train_step().expect("step").loss;
    let dir = std::env::temp_dir().join(format!("cofinet-train-resume-{}", std::process::id()));
    let json = checkpoint::save(&b, &dir).expect("save");
    drop(b);
    let mut c =
        checkpoint::resume(&json, Box::new(MemorySource { pairs: vec![common::tiny_pair(12)] }), None).expect("resume");
    assert_eq!(c.step(), 1);
    let rest: Vec<f32> = (0..2).map(|_| c.train_step().expect("step").loss).collect();
    let _ = std::fs::remove_dir_all(&dir);
    let resumed = [first, rest[0], rest[1]];
    eprintln!("uninterrupted {full:?} resumed {resumed:?}");
    for (x, y) in full.iter().zip(&resumed) {
        assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0), "uninterrupted {full:?} vs resumed {resumed:?}");
    }
}
