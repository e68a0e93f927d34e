//! The benchmark's rule on one scene: for each scored pair (j - i > 1), e = (t, q_xyz) of inv(T_gt) T_est,
//! registered when e^T Info e / Info[0,0] <= 0.2^2; a pair without an estimate is not registered. Beside
//! it the paper's other metrics where the estimates are ours: inlier ratio (IR) and feature-matching recall
//! (FMR) of the learned correspondences, and how the confidence flag splits the poses.

use super::layout::Scene;
use super::record::Records;
use cofinet_geometry::eval::{registration_success, rre_deg, rte};
use cofinet_registrar::Support;
use cofinet_registrar::calibration::Judged;
use nalgebra::Isometry3;
use std::collections::BTreeMap;

/// The RMSE threshold of the rule, metres.
pub const RMSE: f64 = 0.2;
/// The inlier-ratio threshold of FMR.
pub const FMR_RATIO: f64 = 0.05;

/// One method's counts on a scene (or on several, added up).
#[derive(Debug, Clone, Default)]
pub struct Score {
    /// Scored pairs.
    pub scored: usize,
    /// Scored pairs with an estimate.
    pub estimated: usize,
    /// Scored pairs registered by the rule.
    pub registered: usize,
    /// RRE (degrees) and RTE (metres) of each registered pair.
    pub errors: Vec<(f64, f64)>,
    /// Request times of the scored pairs, milliseconds (ours only).
    pub ms: Vec<f64>,
    /// Inlier ratios of every pair with learned correspondences (ours only).
    pub inlier_ratios: Vec<f64>,
    /// Confident poses that are registered / not registered (ours only).
    pub confident: (usize, usize),
}

impl Score {
    /// Registration recall.
    pub fn recall(&self) -> f64 {
        self.registered as f64 / self.scored.max(1) as f64
    }

    /// Adds another scene's counts.
    pub fn add(&mut self, other: &Score) {
        self.scored += other.scored;
        self.estimated += other.estimated;
        self.registered += other.registered;
        self.errors.extend_from_slice(&other.errors);
        self.ms.extend_from_slice(&other.ms);
        self.inlier_ratios.extend_from_slice(&other.inlier_ratios);
        self.confident.0 += other.confident.0;
        self.confident.1 += other.confident.1;
    }

    /// Mean inlier ratio, when there are any.
    pub fn inlier_ratio(&self) -> Option<f64> {
        (!self.inlier_ratios.is_empty())
            .then(|| self.inlier_ratios.iter().sum::<f64>() / self.inlier_ratios.len() as f64)
    }

    /// Feature-matching recall: pairs whose inlier ratio exceeds [`FMR_RATIO`].
    pub fn fmr(&self) -> Option<f64> {
        (!self.inlier_ratios.is_empty()).then(|| {
            self.inlier_ratios.iter().filter(|&&r| r > FMR_RATIO).count() as f64 / self.inlier_ratios.len() as f64
        })
    }
}

/// Whether `est` registers the scene's pair at `index` by the benchmark's rule.
fn registered(scene: &Scene, index: usize, est: &Isometry3<f64>) -> bool {
    let p = &scene.pairs[index];
    p.info.is_some_and(|info| registration_success(est, &p.gt, &info, RMSE))
}

/// Scores the poses `est` (keyed by `(src, tgt)`) on `scene`.
pub fn score_poses(scene: &Scene, est: &BTreeMap<(usize, usize), Isometry3<f64>>) -> Score {
    let mut s = Score::default();
    for (k, p) in scene.pairs.iter().enumerate().filter(|(_, p)| p.scored()) {
        s.scored += 1;
        let Some(t) = est.get(&(p.src, p.tgt)) else { continue };
        s.estimated += 1;
        if registered(scene, k, t) {
            s.registered += 1;
            s.errors.push((rre_deg(t, &p.gt), rte(t, &p.gt)));
        }
    }
    s
}

/// Scores this project's records on `scene`: the rule, and IR / FMR / times / the confidence flag.
pub fn score_records(scene: &Scene, records: &Records) -> Score {
    let poses = records.iter().filter_map(|(k, r)| r.transform.map(|t| (*k, t))).collect();
    let mut s = score_poses(scene, &poses);
    for (k, p) in scene.pairs.iter().enumerate() {
        let Some(r) = records.get(&(p.src, p.tgt)) else { continue };
        if let Some(ir) = r.inlier_ratio {
            s.inlier_ratios.push(ir);
        }
        if !p.scored() {
            continue;
        }
        if r.ms.is_finite() {
            s.ms.push(r.ms);
        }
        if r.confident {
            let right = r.transform.is_some_and(|t| registered(scene, k, &t));
            if right {
                s.confident.0 += 1;
            } else {
                s.confident.1 += 1;
            }
        }
    }
    s
}

/// The scored pairs of `scene` that have a record: the service's flag, and the pose as a confidence rule sees
/// it (the support the service reported, none without a pose; right when registered by the benchmark's rule).
/// `both_sources`: learned and geometric correspondences fed the estimator (the geometric agreement applies).
pub fn judged(scene: &Scene, records: &Records, both_sources: bool) -> Vec<(bool, Judged)> {
    let mut out = Vec::new();
    for (k, p) in scene.pairs.iter().enumerate().filter(|(_, p)| p.scored()) {
        let Some(r) = records.get(&(p.src, p.tgt)) else { continue };
        let support = r.transform.and(r.support).map(|s| Support {
            inliers: s.inliers as usize,
            inlier_fraction: s.inlier_fraction,
            clique: (s.clique > 0).then_some(s.clique as usize),
            overlap: s.overlap,
            geometric_agrees: both_sources.then_some(s.geometric_agrees),
        });
        out.push((r.confident, Judged { support, right: r.transform.is_some_and(|t| registered(scene, k, &t)) }));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::layout::{Pair, Scene};
    use super::*;
    use nalgebra::{Matrix6, Vector3};

    fn scene() -> Scene {
        // An information matrix of a fragment: points spread about a metre.
        let info = Matrix6::from_diagonal(&nalgebra::Vector6::new(1000.0, 1000.0, 1000.0, 400.0, 400.0, 400.0));
        let gt = Isometry3::new(Vector3::new(0.5, 0.0, 0.0), Vector3::new(0.0, 0.3, 0.0));
        let pair = |src, tgt| Pair { src, tgt, n_fragments: 10, gt, info: Some(info) };
        Scene {
            benchmark: "3DMatch",
            name: "s".into(),
            dir: "d".into(),
            fragments: "f".into(),
            pairs: vec![pair(1, 0), pair(2, 0), pair(5, 1), pair(9, 3)],
        }
    }

    /// Neighbours are not scored; a pose within the rule counts, one 30 cm off and a missing one do not.
    #[test]
    fn the_rule_scores_the_non_neighbours_and_a_missing_pose_is_not_registered() {
        let s = scene();
        let gt = s.pairs[0].gt;
        let off = Isometry3::translation(0.3, 0.0, 0.0) * gt;
        let near = Isometry3::translation(0.01, 0.0, 0.0) * gt;
        let est: BTreeMap<_, _> = [((1, 0), off), ((2, 0), near), ((5, 1), off)].into_iter().collect();
        let score = score_poses(&s, &est);
        assert_eq!((score.scored, score.estimated, score.registered), (3, 2, 1));
        assert!((score.recall() - 1.0 / 3.0).abs() < 1e-12);
        assert!(score.errors[0].1 < 0.011 + 1e-9, "{:?}", score.errors);
    }
}
