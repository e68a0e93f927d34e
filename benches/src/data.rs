//! Bench inputs: the parity pair from ../shared when present, else a synthetic pair.

use std::path::PathBuf;

/// A src/tgt pair and where it came from.
pub struct Pair {
    /// Source points.
    pub src: Vec<[f32; 3]>,
    /// Target points.
    pub tgt: Vec<[f32; 3]>,
    /// Description for the report.
    pub origin: String,
}

/// The reference folder, if present.
pub fn reference_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/cofinet");
    dir.join("parity_3dmatch.npz").exists().then_some(dir)
}

/// The parity pair (or a synthetic stand-in, said so in `origin`).
pub fn parity_pair() -> Result<Pair, String> {
    if let Some(dir) = reference_dir() {
        let npz = dir.join("parity_3dmatch.npz");
        let get = |name: &str| -> Result<Vec<[f32; 3]>, String> {
            let a = cofinet::io::read_npz_array(&npz, name).map_err(|e| e.to_string())?;
            a.to_points().ok_or_else(|| format!("{name} is not (N, 3)"))
        };
        return Ok(Pair { src: get("input_src_points")?, tgt: get("input_tgt_points")?, origin: "parity pair (3DMatch, ../shared)".into() });
    }
    let p = cofinet::synth::make_pair(1, &cofinet::synth::PairSettings::default()).map_err(|e| e.to_string())?;
    let src = cofinet::geometry::grid_subsample(&p.src, 0.025);
    let tgt = cofinet::geometry::grid_subsample(&p.tgt, 0.025);
    Ok(Pair { src, tgt, origin: "synthetic room pair (../shared absent)".into() })
}
