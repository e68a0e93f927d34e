//! Choosing a confidence rule from registrations whose truth is known: every rule of a grid is scored by
//! its precision (flagged poses that are right) and recall (right poses that are flagged), and the rule
//! with the highest recall at a required precision is chosen. `cofinet-weights calibrate` runs it on pairs it
//! registers in process, `cofinet-bench benchmark --calibrate` on the service's answers.

use crate::verdict::{ConfidenceRule, Support};
use serde::Serialize;

/// One registration as the rule sees it, and whether its pose is right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Judged {
    /// What the pose rests on; `None` when no pose was estimated (never flagged).
    pub support: Option<Support>,
    /// Whether the pose is right by the caller's criterion.
    pub right: bool,
}

/// A rule and how it does on the pairs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Scored {
    /// Minimum RANSAC inliers.
    pub min_inliers: usize,
    /// Minimum inlier fraction.
    pub min_inlier_fraction: f64,
    /// Minimum clique size.
    pub min_clique: usize,
    /// Minimum verified overlap.
    pub min_overlap: f64,
    /// Whether the geometric candidate must reach the pose.
    pub require_geometric_agreement: bool,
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
            min_overlap: self.min_overlap,
            require_geometric_agreement: self.require_geometric_agreement,
        }
    }
}

/// Scores `rule` on `pairs` (pairs without a pose are never flagged).
pub fn score(rule: &ConfidenceRule, pairs: &[Judged]) -> Scored {
    let flags: Vec<(bool, bool)> =
        pairs.iter().map(|p| (p.support.is_some_and(|s| rule.judge(&s).is_confident()), p.right)).collect();
    Scored {
        min_inliers: rule.min_inliers,
        min_inlier_fraction: rule.min_inlier_fraction,
        min_clique: rule.min_clique,
        min_overlap: rule.min_overlap,
        require_geometric_agreement: rule.require_geometric_agreement,
        flagged: flags.iter().filter(|f| f.0).count(),
        right: flags.iter().filter(|f| f.0 && f.1).count(),
        registered: flags.iter().filter(|f| f.1).count(),
    }
}

/// Every rule of the grid, scored.
pub fn sweep(pairs: &[Judged]) -> Vec<Scored> {
    const INLIERS: [usize; 12] = [0, 10, 20, 30, 40, 50, 60, 80, 100, 150, 200, 300];
    const FRACTIONS: [f64; 10] = [0.0, 0.01, 0.02, 0.03, 0.05, 0.08, 0.1, 0.15, 0.2, 0.3];
    const CLIQUES: [usize; 7] = [0, 5, 10, 15, 20, 25, 30];
    const FITNESS: [f64; 13] = [0.0, 0.05, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5];
    let mut out = Vec::with_capacity(2 * INLIERS.len() * FRACTIONS.len() * CLIQUES.len() * FITNESS.len());
    for require_geometric_agreement in [false, true] {
        for min_inliers in INLIERS {
            for min_inlier_fraction in FRACTIONS {
                for min_clique in CLIQUES {
                    for min_overlap in FITNESS {
                        let rule = ConfidenceRule {
                            min_inliers,
                            min_inlier_fraction,
                            min_clique,
                            min_overlap,
                            require_geometric_agreement,
                        };
                        out.push(score(&rule, pairs));
                    }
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
    let key = |s: &Scored| {
        let fraction = (s.min_inlier_fraction * 1e6) as u64;
        (s.require_geometric_agreement, s.min_inliers, fraction, s.min_clique, (s.min_overlap * 1e6) as u64)
    };
    scored.iter().filter(|s| s.precision() >= precision && s.flagged > 0).copied().max_by(|a, b| {
        a.recall().total_cmp(&b.recall()).then(a.precision().total_cmp(&b.precision())).then(key(a).cmp(&key(b)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(right: bool, inliers: usize, inlier_fraction: f64, overlap: f64) -> Judged {
        Judged {
            support: Some(Support { inliers, inlier_fraction, clique: None, overlap, geometric_agrees: None }),
            right,
        }
    }

    #[test]
    fn the_chosen_rule_has_the_best_recall_at_the_precision_asked() {
        // Right poses have a verified overlap >= 0.3; two wrong ones have many inliers but little overlap.
        let pairs = vec![
            pair(true, 300, 0.3, 0.6),
            pair(true, 40, 0.05, 0.35),
            pair(true, 25, 0.04, 0.3),
            pair(false, 200, 0.2, 0.12),
            pair(false, 30, 0.05, 0.2),
        ];
        let best = choose(&sweep(&pairs), 1.0).expect("a rule");
        assert_eq!((best.right, best.flagged, best.registered), (3, 3, 3));
        assert!(best.min_overlap > 0.2 && best.min_overlap <= 0.3, "{best:?}");
        // The strictest of the rules that do as well: the inlier threshold as high as the right pairs allow.
        assert_eq!(best.min_inliers, 20, "{best:?}");
        let s = score(&best.rule(), &pairs);
        assert_eq!((s.precision(), s.recall()), (1.0, 1.0));
        // A pair without a pose is never flagged.
        let none = Judged { support: None, right: false };
        let any = ConfidenceRule {
            min_inliers: 0,
            min_inlier_fraction: 0.0,
            min_clique: 0,
            min_overlap: 0.0,
            require_geometric_agreement: false,
        };
        assert_eq!(score(&any, &[none]).flagged, 0);
    }

    #[test]
    fn agreement_is_required_where_support_alone_cannot_tell_wrong_poses() {
        // Wrong poses with more support than the right ones, but the geometric candidate elsewhere.
        let with = |right: bool, inliers: usize, agrees: bool| Judged {
            support: Some(Support {
                inliers,
                inlier_fraction: 0.05,
                clique: Some(40),
                overlap: 0.3,
                geometric_agrees: Some(agrees),
            }),
            right,
        };
        let pairs = vec![with(true, 60, true), with(true, 80, true), with(false, 150, false), with(false, 200, false)];
        let best = choose(&sweep(&pairs), 1.0).expect("a rule");
        assert!(best.require_geometric_agreement, "{best:?}");
        assert_eq!((best.right, best.flagged), (2, 2));
    }
}
