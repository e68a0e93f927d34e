//! `cofinet-weights pairs`.

use cofinet_train::augment::prepare_pair;
use cofinet_train::config::TrainConfig;
use cofinet_train::error::TrainError;
use std::path::PathBuf;

use crate::sources::{SourceArgs, source_for};

#[derive(clap::Args, Debug)]
pub(crate) struct PairsArgs {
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

pub(crate) fn pairs(a: PairsArgs) -> Result<(), TrainError> {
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
