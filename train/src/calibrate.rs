//! Calibrating the registrar's confidence rule on evaluated pairs: every rule of a grid is scored by its
//! precision (flagged pairs that are registered) and recall (registered pairs that are flagged), and the
//! rule with the highest recall at a required precision is chosen. Also: writing held-in pairs drawn from a
//! training source as a pairs folder, so `cofinet eval` can register them.

use crate::data::{PairSource, TrainPair};
use crate::error::TrainError;
use crate::validate::PairResult;
use cofinet_io::{PlyFormat, write_ply};
use cofinet_model::registrar::{ConfidenceRule, Support};
use serde::Serialize;
use std::path::Path;

/// A rule and how it does on the pairs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scored {
    /// Minimum RANSAC inliers.
    pub min_inliers: usize,
    /// Minimum inlier fraction.
    pub min_inlier_fraction: f64,
    /// Minimum clique size.
    pub min_clique: usize,
    /// Minimum verified overlap (fitness).
    pub min_fitness: f64,
    /// Pairs the rule flags confident.
    pub flagged: usize,
    /// Flagged pairs that are registered.
    pub right: usize,
    /// Registered pairs.
    pub registered: usize,
}

impl Scored {
    /// Flagged pairs that are registered / flagged pairs (1 when nothing is flagged).
    pub fn precision(&self) -> f64 {
        if self.flagged == 0 { 1.0 } else { self.right as f64 / self.flagged as f64 }
    }

    /// Flagged registered pairs / registered pairs.
    pub fn recall(&self) -> f64 {
        if self.registered == 0 { 0.0 } else { self.right as f64 / self.registered as f64 }
    }

    /// The rule itself.
    pub fn rule(&self) -> ConfidenceRule {
        ConfidenceRule {
            min_inliers: self.min_inliers,
            min_inlier_fraction: self.min_inlier_fraction,
            min_clique: self.min_clique,
            min_fitness: self.min_fitness,
        }
    }
}

/// The support of an evaluated pair, `None` when no pose was estimated.
fn support(p: &PairResult) -> Option<Support> {
    p.error.is_none().then_some(Support {
        inliers: p.inliers,
        inlier_fraction: p.inlier_fraction,
        clique: p.clique,
        fitness: p.fitness,
    })
}

/// Scores `rule` on `pairs` (pairs without a pose are never flagged).
pub fn score(rule: &ConfidenceRule, pairs: &[PairResult]) -> Scored {
    let flags: Vec<(bool, bool)> =
        pairs.iter().map(|p| (support(p).is_some_and(|s| rule.judge(&s).is_confident()), p.registered)).collect();
    Scored {
        min_inliers: rule.min_inliers,
        min_inlier_fraction: rule.min_inlier_fraction,
        min_clique: rule.min_clique,
        min_fitness: rule.min_fitness,
        flagged: flags.iter().filter(|f| f.0).count(),
        right: flags.iter().filter(|f| f.0 && f.1).count(),
        registered: flags.iter().filter(|f| f.1).count(),
    }
}

/// Every rule of the grid, scored.
pub fn sweep(pairs: &[PairResult]) -> Vec<Scored> {
    const INLIERS: [usize; 12] = [0, 10, 20, 30, 40, 50, 60, 80, 100, 150, 200, 300];
    const FRACTIONS: [f64; 10] = [0.0, 0.01, 0.02, 0.03, 0.05, 0.08, 0.1, 0.15, 0.2, 0.3];
    const CLIQUES: [usize; 7] = [0, 5, 10, 15, 20, 25, 30];
    const FITNESS: [f64; 13] = [0.0, 0.05, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5];
    let mut out = Vec::with_capacity(INLIERS.len() * FRACTIONS.len() * CLIQUES.len() * FITNESS.len());
    for min_inliers in INLIERS {
        for min_inlier_fraction in FRACTIONS {
            for min_clique in CLIQUES {
                for min_fitness in FITNESS {
                    let rule = ConfidenceRule { min_inliers, min_inlier_fraction, min_clique, min_fitness };
                    out.push(score(&rule, pairs));
                }
            }
        }
    }
    out
}

/// The rule with the highest recall among those with precision >= `precision` (ties: the higher
/// precision, then the strictest thresholds: a threshold these pairs cannot tell apart costs nothing
/// measured and still guards pairs unlike them).
pub fn choose(scored: &[Scored], precision: f64) -> Option<Scored> {
    let key =
        |s: &Scored| (s.min_inliers, (s.min_inlier_fraction * 1e6) as u64, s.min_clique, (s.min_fitness * 1e6) as u64);
    scored.iter().filter(|s| s.precision() >= precision && s.flagged > 0).copied().max_by(|a, b| {
        a.recall().total_cmp(&b.recall()).then(a.precision().total_cmp(&b.precision())).then(key(a).cmp(&key(b)))
    })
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
        let overlap = cofinet::synth::overlap_ratio(&pair.src, &pair.tgt, &pair.gt, radius).unwrap_or(0.0);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(registered: bool, inliers: usize, fraction: f64, icp: f64) -> PairResult {
        PairResult {
            name: String::new(),
            inlier_ratio: 0.0,
            rmse: 0.0,
            rre_deg: 0.0,
            rte_m: 0.0,
            registered,
            correspondences: 0,
            confident: false,
            inliers,
            inlier_fraction: fraction,
            clique: None,
            fitness: icp,
            pose_source: String::new(),
            secs: 0.0,
            error: None,
        }
    }

    #[test]
    fn the_chosen_rule_has_the_best_recall_at_the_precision_asked() {
        // Right poses have ICP fitness >= 0.3; two wrong ones have many inliers but low fitness.
        let pairs = vec![
            pair(true, 300, 0.3, 0.6),
            pair(true, 40, 0.05, 0.35),
            pair(true, 25, 0.04, 0.3),
            pair(false, 200, 0.2, 0.12),
            pair(false, 30, 0.05, 0.2),
        ];
        let best = choose(&sweep(&pairs), 1.0).expect("a rule");
        assert_eq!((best.right, best.flagged, best.registered), (3, 3, 3));
        assert!(best.min_fitness > 0.2 && best.min_fitness <= 0.3, "{best:?}");
        // The strictest of the rules that do as well: the inlier threshold as high as the right pairs allow.
        assert_eq!(best.min_inliers, 20, "{best:?}");
        let s = score(&best.rule(), &pairs);
        assert_eq!((s.precision(), s.recall()), (1.0, 1.0));
        // A pair without a pose is never flagged.
        let none = PairResult { error: Some("not registered".into()), ..pair(false, 0, 0.0, 0.0) };
        assert_eq!(
            score(
                &ConfidenceRule { min_inliers: 0, min_inlier_fraction: 0.0, min_clique: 0, min_fitness: 0.0 },
                &[none]
            )
            .flagged,
            0
        );
    }
}
