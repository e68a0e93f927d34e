//! Calibrating the registrar's confidence rule on evaluated pairs (the grid and the choice are the model
//! crate's `registrar::calibration`), and writing held-in pairs drawn from a training source as a pairs
//! folder, so `cofinet-weights eval` can register them.

use crate::data::{PairSource, TrainPair};
use crate::error::TrainError;
use crate::validate::PairResult;
use cofinet_io::{PlyFormat, write_ply};
use cofinet_registrar::Support;
pub use cofinet_registrar::calibration::{Judged, Scored, choose, score, sweep};
use std::path::Path;

/// The evaluated pairs as the calibration judges them: the support of each pose, right when registered.
pub fn judged(pairs: &[PairResult]) -> Vec<Judged> {
    pairs
        .iter()
        .map(|p| Judged {
            support: p.error.is_none().then_some(Support {
                inliers: p.inliers,
                inlier_fraction: p.inlier_fraction,
                clique: p.clique,
                overlap: p.overlap,
                geometric_agrees: p.geometric_agrees,
            }),
            right: p.registered,
        })
        .collect()
}

/// Writes `count` pairs of `source` (from index `first`) into `dir` as a pairs folder: `<name>_src.ply`,
/// `<name>_tgt.ply` and a `pairs.json` of kind `kind` with the ground truth and the overlap at `radius`.
pub fn write_pairs(
    source: &dyn PairSource,
    first: u64,
    count: usize,
    kind: &str,
    radius: f64,
    dir: &Path,
    mut prepare: impl FnMut(TrainPair) -> TrainPair,
) -> Result<Vec<String>, TrainError> {
    std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
    let mut entries = Vec::with_capacity(count);
    let mut names = Vec::with_capacity(count);
    for i in 0..count as u64 {
        let pair = prepare(source.pair(first + i)?);
        let name = format!("{:04}_{}", i, pair.name.replace(['/', ' '], "_"));
        for (side, pts) in [("src", &pair.src), ("tgt", &pair.tgt)] {
            let path = dir.join(format!("{name}_{side}.ply"));
            write_ply(&path, pts, PlyFormat::BinaryLittleEndian).map_err(|e| TrainError::io(&path, e))?;
        }
        let overlap = cofinet_geometry::synth::overlap_ratio(&pair.src, &pair.tgt, &pair.gt, radius).unwrap_or(0.0);
        let gt = pair.gt.to_homogeneous();
        let rows: Vec<[f64; 4]> = (0..4).map(|r| std::array::from_fn(|c| gt[(r, c)])).collect();
        entries.push(serde_json::json!({
            "name": name, "src": format!("{name}_src.ply"), "tgt": format!("{name}_tgt.ply"),
            "T_src_to_tgt": rows, "kind": kind, "overlap": (overlap * 1e4).round() / 1e4, "overlap_threshold_m": radius,
        }));
        names.push(name);
    }
    let path = dir.join("pairs.json");
    let text = serde_json::to_string_pretty(&entries).map_err(|e| TrainError::io(&path, e))?;
    std::fs::write(&path, text).map_err(|e| TrainError::io(&path, e))?;
    Ok(names)
}
