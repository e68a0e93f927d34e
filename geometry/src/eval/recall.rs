//! Per-pair metric records and the dataset-level summary (IR, FMR, RR, RRE, RTE).
//!
//! The papers average per scene first and then over scenes; use one
//! [`RegistrationRecall`] per scene and average the summaries for that figure.

use nalgebra::{Isometry3, Matrix6};

use super::metrics::{
    INLIER_DISTANCE, INLIER_RATIO_THRESHOLD, RMSE_THRESHOLD, feature_matching_recall, inlier_ratio, rmse_3dmatch,
    rmse_on_points, rre_deg, rte,
};

/// Thresholds of the protocol (defaults: 0.1 m, 0.05, 0.2 m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalThresholds {
    /// Correspondence inlier distance for IR, metres.
    pub inlier_distance: f64,
    /// IR threshold `tau2` for FMR.
    pub inlier_ratio: f64,
    /// RMSE threshold for RR, metres (success iff `rmse <= threshold`).
    pub rmse: f64,
}

impl Default for EvalThresholds {
    fn default() -> Self {
        EvalThresholds { inlier_distance: INLIER_DISTANCE, inlier_ratio: INLIER_RATIO_THRESHOLD, rmse: RMSE_THRESHOLD }
    }
}

/// Metrics of one registered pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMetrics {
    /// Inlier ratio of the putative correspondences under the ground truth.
    pub inlier_ratio: f64,
    /// Registration RMSE in metres (3DMatch approximation or point fallback).
    pub rmse: f64,
    /// Relative rotation error, degrees.
    pub rre_deg: f64,
    /// Relative translation error, metres.
    pub rte_m: f64,
}

impl PairMetrics {
    /// Metrics with the 3DMatch RMSE from the pair's information matrix.
    pub fn with_info(
        est: &Isometry3<f64>,
        gt: &Isometry3<f64>,
        info: &Matrix6<f64>,
        corr: (&[[f32; 3]], &[[f32; 3]]),
        inlier_distance: f64,
    ) -> Self {
        Self::assemble(est, gt, rmse_3dmatch(est, gt, info), corr, inlier_distance)
    }

    /// Metrics with the fallback RMSE over `points` (no information matrix available).
    pub fn with_points(
        est: &Isometry3<f64>,
        gt: &Isometry3<f64>,
        points: &[[f32; 3]],
        corr: (&[[f32; 3]], &[[f32; 3]]),
        inlier_distance: f64,
    ) -> Self {
        Self::assemble(est, gt, rmse_on_points(est, gt, points), corr, inlier_distance)
    }

    /// Fills the remaining fields.
    fn assemble(
        est: &Isometry3<f64>,
        gt: &Isometry3<f64>,
        rmse: f64,
        corr: (&[[f32; 3]], &[[f32; 3]]),
        d: f64,
    ) -> Self {
        PairMetrics {
            inlier_ratio: inlier_ratio(corr.0, corr.1, gt, d),
            rmse,
            rre_deg: rre_deg(est, gt),
            rte_m: rte(est, gt),
        }
    }

    /// Success iff `rmse <= threshold` (NaN fails).
    pub fn is_registered(&self, rmse_threshold: f64) -> bool {
        self.rmse <= rmse_threshold
    }
}

/// Dataset-level figures as the papers report them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Number of evaluated pairs.
    pub pairs: usize,
    /// Number of successfully registered pairs.
    pub registered: usize,
    /// Mean inlier ratio over all pairs (0 without pairs).
    pub mean_inlier_ratio: f64,
    /// Feature-matching recall (0 without pairs).
    pub feature_matching_recall: f64,
    /// Registration recall (0 without pairs).
    pub registration_recall: f64,
    /// Mean RRE over successful pairs, degrees (`None` without any).
    pub mean_rre_deg: Option<f64>,
    /// Mean RTE over successful pairs, metres (`None` without any).
    pub mean_rte_m: Option<f64>,
}

/// Accumulates [`PairMetrics`] and summarises them under fixed thresholds.
#[derive(Debug, Clone, Default)]
pub struct RegistrationRecall {
    thresholds: EvalThresholds,
    pairs: Vec<PairMetrics>,
}

impl RegistrationRecall {
    /// Empty aggregator with the given thresholds.
    pub fn new(thresholds: EvalThresholds) -> Self {
        RegistrationRecall { thresholds, pairs: Vec::new() }
    }

    /// Thresholds in use.
    pub fn thresholds(&self) -> &EvalThresholds {
        &self.thresholds
    }

    /// Adds one pair.
    pub fn push(&mut self, m: PairMetrics) {
        self.pairs.push(m);
    }

    /// Pairs added so far.
    pub fn pairs(&self) -> &[PairMetrics] {
        &self.pairs
    }

    /// Mean IR, FMR, RR, and mean RRE / RTE over the successful pairs.
    pub fn summary(&self) -> Summary {
        let n = self.pairs.len();
        let frac = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let irs: Vec<f64> = self.pairs.iter().map(|p| p.inlier_ratio).collect();
        let ok: Vec<&PairMetrics> = self.pairs.iter().filter(|p| p.is_registered(self.thresholds.rmse)).collect();
        let rre: Vec<f64> = ok.iter().map(|p| p.rre_deg).collect();
        let rte: Vec<f64> = ok.iter().map(|p| p.rte_m).collect();
        Summary {
            pairs: n,
            registered: ok.len(),
            mean_inlier_ratio: mean(&irs).unwrap_or(0.0),
            feature_matching_recall: feature_matching_recall(&irs, self.thresholds.inlier_ratio),
            registration_recall: frac(ok.len()),
            mean_rre_deg: mean(&rre),
            mean_rte_m: mean(&rte),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_over_three_pairs() {
        let gt = Isometry3::identity();
        let info = Matrix6::identity();
        let src = [[0.0f32; 3], [1.0, 0.0, 0.0]];
        let tgt = [[0.0f32; 3], [1.0, 1.0, 0.0]];
        let mut rr = RegistrationRecall::default();
        for dx in [0.0, 0.1, 0.5] {
            let est = Isometry3::translation(dx, 0.0, 0.0);
            rr.push(PairMetrics::with_info(&est, &gt, &info, (&src, &tgt), rr.thresholds().inlier_distance));
        }
        let s = rr.summary();
        assert_eq!((s.pairs, s.registered), (3, 2));
        assert!((s.mean_inlier_ratio - 0.5).abs() < 1e-12);
        assert!((s.feature_matching_recall - 1.0).abs() < 1e-12);
        assert!((s.registration_recall - 2.0 / 3.0).abs() < 1e-12);
        assert!((s.mean_rte_m.unwrap_or(f64::NAN) - 0.05).abs() < 1e-12);
        assert_eq!(s.mean_rre_deg, Some(0.0));
        let empty = RegistrationRecall::default().summary();
        assert_eq!((empty.registration_recall, empty.mean_rre_deg), (0.0, None));
        let fallback = PairMetrics::with_points(&gt, &gt, &src, (&src, &tgt), 0.1);
        assert!(fallback.is_registered(0.2));
    }
}
