//! Where a training step's time goes: data (pair, augmentation, pyramid, ground truth), the forward stages,
//! backward and the optimiser update, as medians over a few steps of the shipped weights' configuration on
//! synthetic rooms (or `--data DIR` for crops of a pairs folder interleaved with them).
//! `cargo run -p cofinet-train --example step_profile -- [STEPS] [PAIRS_DIR]`

use burn::optim::{AdamConfig, GradientsParams};
use cofinet_network::CoFiNet;
use cofinet_network::inputs::PyramidTensors;
use cofinet_train::data::{CropSettings, CropSource, FolderSource, MixedSource, PairSource, SyntheticSource};
use cofinet_train::loss::{coarse_loss, fine_loss};
use cofinet_train::{TrainConfig, Trainer};
use std::path::PathBuf;
use std::time::Instant;

fn median(v: Vec<f64>) -> f64 {
    cofinet_geometry::eval::Percentiles::median(&v).unwrap_or(0.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let steps: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(8);
    let cfg = TrainConfig { voxel: 0.05, seed: 3, ..TrainConfig::default() };
    let synthetic: Box<dyn PairSource> = Box::new(SyntheticSource::new(1_003));
    let source: Box<dyn PairSource> = match args.get(2) {
        Some(dir) => {
            let folder = FolderSource::open(&PathBuf::from(dir), &["indoor-rgbd".to_string()], cfg.voxel)?;
            let clouds = folder.pairs().iter().map(|p| (p.name.clone(), p.tgt.clone())).collect();
            Box::new(MixedSource {
                sources: vec![synthetic, Box::new(CropSource::new(clouds, CropSettings::default(), 3)?)],
            })
        }
        None => synthetic,
    };
    let trainer = Trainer::new(cfg.clone(), source)?;
    let device = trainer.device().clone();
    let mut model: CoFiNet = trainer.model().clone();
    let mut optim = AdamConfig::new().init();
    let names = ["data", "upload", "encoder", "coarse+Lc", "decoder", "local+Lf", "backward", "update", "total"];
    let mut t: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for step in 0..steps {
        let t0 = Instant::now();
        let mut lap = Instant::now();
        let mut mark = |i: usize, t: &mut Vec<Vec<f64>>| {
            t[i].push(lap.elapsed().as_secs_f64());
            lap = Instant::now();
        };
        // Data: the pair, augmentation, pyramid, ground truth, sampled patches, B~.
        let (inputs, pair, _) = trainer.inputs_for(step)?;
        mark(0, &mut t);
        let p = PyramidTensors::upload(&inputs.pyramid, &device);
        mark(1, &mut t);
        let enc = model.encode(&p);
        let _ = enc.nodes.clone().sum().into_scalar::<f32>();
        mark(2, &mut t);
        let coarse = model.coarse(enc.nodes.clone(), inputs.weights.n, cfg.model.sinkhorn_iters);
        let lc = coarse_loss(coarse.log_ot.clone(), &inputs.weights).ok_or("W' is zero")?;
        let _ = lc.clone().into_scalar::<f32>();
        mark(3, &mut t);
        let dec = model.decode(&coarse, &enc.skips, &p);
        let dense = dec.levels.last().cloned().ok_or("no decoder level")?;
        let _ = dense.clone().sum().into_scalar::<f32>();
        mark(4, &mut t);
        let local = model.local(dense, p.lengths[0][0], &inputs.patches, cfg.model.sinkhorn_iters);
        let lf = fine_loss(local.log_ot, &inputs.fine).ok_or("B~ is empty")?;
        let total = lc + lf;
        let _ = total.clone().into_scalar::<f32>();
        mark(5, &mut t);
        let grads = GradientsParams::from_grads(total.backward(), &model);
        mark(6, &mut t);
        model = optim.step(1e-5, model, grads);
        mark(7, &mut t);
        t[8].push(t0.elapsed().as_secs_f64());
        let [a, b] = inputs.pyramid.levels[0].lengths;
        eprintln!(
            "step {step}: {pair} ({a} + {b} points, {} patch pairs) {:.2} s",
            inputs.patches.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    println!("median over {steps} steps (s):");
    for (n, v) in names.iter().zip(t) {
        println!("  {n:<10} {:.3}", median(v));
    }
    Ok(())
}
