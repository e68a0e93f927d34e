//! `cofinet-weights synth-sequence`.

use cofinet_train::error::TrainError;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub(crate) struct SynthSequenceArgs {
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

pub(crate) fn synth_sequence(a: SynthSequenceArgs) -> Result<(), TrainError> {
    use cofinet_geometry::synth::{SequenceSettings, make_sequence};
    let settings =
        SequenceSettings { frames: a.frames, step: a.step, turn_deg: a.turn_deg, ..SequenceSettings::default() };
    let seq = make_sequence(a.seed, &settings).map_err(|e| TrainError::Config(format!("synth-sequence: {e}")))?;
    std::fs::create_dir_all(&a.out).map_err(|e| TrainError::io(&a.out, e))?;
    for (i, frame) in seq.frames.iter().enumerate() {
        let path = a.out.join(format!("frame_{i:06}.ply"));
        cofinet_io::write_ply(&path, frame, cofinet_io::PlyFormat::BinaryLittleEndian)
            .map_err(|e| TrainError::io(&path, e))?;
    }
    let gt = a.out.join("poses_gt.txt");
    let poses: Vec<_> = seq.poses.iter().map(|p| p.to_homogeneous()).collect();
    cofinet_io::write_kitti_poses(&gt, &poses).map_err(|e| TrainError::io(&gt, e))?;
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
