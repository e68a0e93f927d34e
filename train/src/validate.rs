//! Registration metrics of a model on a list of pairs: per pair IR (0.1 m), registered (RMSE over the src
//! points <= 0.2 m), RRE, RTE; summary IR / FMR (IR > 5 %) / RR. Used for validation during training and by
//! `cofinet-weights eval`.

use crate::config::TrainConfig;
use crate::data::TrainPair;
use burn::prelude::*;
use cofinet_geometry::eval::{
    EvalThresholds, PairMetrics, RegistrationRecall, Summary, inlier_ratio, rmse_on_points, rre_deg, rte,
};
use cofinet_geometry::registration::RansacSettings;
use cofinet_network::CoFiNet;
use cofinet_network::pipeline::MatchSettings;
use cofinet_registrar::{PoseEstimator, Registrar, RegistrarSettings};
use serde::Serialize;
use std::time::Instant;

/// Metrics of one pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairResult {
    /// Pair name.
    pub name: String,
    /// Inlier ratio of all correspondences at 0.1 m.
    pub inlier_ratio: f64,
    /// RMSE of the estimate over the src points, metres.
    pub rmse: f64,
    /// Rotation error, degrees.
    pub rre_deg: f64,
    /// Translation error, metres.
    pub rte_m: f64,
    /// RMSE <= 0.2 m.
    pub registered: bool,
    /// Correspondences found.
    pub correspondences: usize,
    /// The registrar's verdict: whether it trusts its pose.
    pub confident: bool,
    /// Correspondences that fed the estimator within its inlier distance of the pose.
    pub inliers: usize,
    /// `inliers` / those correspondences.
    pub inlier_fraction: f64,
    /// Size of the consistency clique the pose was fitted on (clique estimator).
    pub clique: Option<usize>,
    /// Verified overlap of the pose (ICP's overlap when ICP ran).
    pub overlap: f64,
    /// With both correspondence sources: whether the geometric candidate ends at the pose.
    pub geometric_agrees: Option<bool>,
    /// Which candidate won (`learned`, `geometric`, `both`, `guess`).
    pub pose_source: String,
    /// Wall time, seconds.
    pub secs: f64,
    /// Why registration failed, if it did.
    pub error: Option<String>,
}

/// Summary over the pairs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalSummary {
    /// Pairs evaluated.
    pub pairs: usize,
    /// Mean inlier ratio.
    pub inlier_ratio: f64,
    /// Feature-matching recall.
    pub fmr: f64,
    /// Registration recall.
    pub rr: f64,
    /// Mean RRE over registered pairs.
    pub rre_deg: Option<f64>,
    /// Mean RTE over registered pairs.
    pub rte_m: Option<f64>,
}

impl From<Summary> for EvalSummary {
    fn from(s: Summary) -> Self {
        Self {
            pairs: s.pairs,
            inlier_ratio: s.mean_inlier_ratio,
            fmr: s.feature_matching_recall,
            rr: s.registration_recall,
            rre_deg: s.mean_rre_deg,
            rte_m: s.mean_rte_m,
        }
    }
}

/// Registrar settings matching a training configuration (voxel, architecture, patch size).
pub fn registrar_settings(cfg: &TrainConfig) -> RegistrarSettings {
    let matcher = MatchSettings {
        pyramid: cfg.pyramid(),
        patch_size: cfg.model.patch_size,
        sinkhorn_iters: cfg.model.sinkhorn_iters,
        ..MatchSettings::default()
    };
    let ransac = RansacSettings {
        max_correspondence_distance: (2.0 * cfg.voxel as f64).max(0.05),
        distance_check: Some((2.0 * cfg.voxel as f64).max(0.05)),
        max_iterations: cfg.validate_ransac_iters,
        ..RansacSettings::default()
    };
    RegistrarSettings {
        preset: None,
        model: cfg.model_config(),
        matcher,
        voxel_size: cfg.voxel,
        max_points: cfg.max_points,
        estimator: PoseEstimator::Ransac(ransac),
        return_correspondences: true,
        ..RegistrarSettings::default()
    }
}

/// Registers one pair and measures it.
pub fn evaluate_pair(registrar: &Registrar, pair: &TrainPair, th: &EvalThresholds) -> PairResult {
    let t = Instant::now();
    let fail = |e: String| PairResult {
        name: pair.name.clone(),
        inlier_ratio: 0.0,
        rmse: f64::INFINITY,
        rre_deg: f64::NAN,
        rte_m: f64::NAN,
        registered: false,
        correspondences: 0,
        confident: false,
        inliers: 0,
        inlier_fraction: 0.0,
        clique: None,
        overlap: 0.0,
        geometric_agrees: None,
        pose_source: String::new(),
        secs: t.elapsed().as_secs_f64(),
        error: Some(e),
    };
    let reg = match registrar.register(&pair.src, &pair.tgt) {
        Ok(r) => r,
        Err(e) => return fail(e.to_string()),
    };
    let corr = reg.correspondences.clone().unwrap_or_default();
    let cs: Vec<[f32; 3]> = corr.iter().map(|c| pair.src[c.src as usize]).collect();
    let ct: Vec<[f32; 3]> = corr.iter().map(|c| pair.tgt[c.tgt as usize]).collect();
    let rmse = rmse_on_points(&reg.transform, &pair.gt, &pair.src);
    PairResult {
        name: pair.name.clone(),
        inlier_ratio: inlier_ratio(&cs, &ct, &pair.gt, th.inlier_distance),
        rmse,
        rre_deg: rre_deg(&reg.transform, &pair.gt),
        rte_m: rte(&reg.transform, &pair.gt),
        registered: rmse <= th.rmse,
        correspondences: corr.len(),
        confident: reg.confident(),
        inliers: reg.support.inliers,
        inlier_fraction: reg.support.inlier_fraction,
        clique: reg.support.clique,
        overlap: reg.support.overlap,
        geometric_agrees: reg.support.geometric_agrees,
        pose_source: reg.pose_source.name().into(),
        secs: t.elapsed().as_secs_f64(),
        error: reg.verdict.doubt().filter(|d| !d.has_pose()).map(ToString::to_string),
    }
}

/// Evaluates `model` (an inference copy, `model.valid()`) on `pairs`; `on_pair` is called after each.
pub fn evaluate(
    model: CoFiNet,
    settings: RegistrarSettings,
    pairs: &[TrainPair],
    mut on_pair: impl FnMut(&PairResult),
) -> (Vec<PairResult>, EvalSummary) {
    let registrar = Registrar::from_model(model, settings, &Device::flex());
    let th = EvalThresholds::default();
    let mut recall = RegistrationRecall::new(th);
    let mut results = Vec::with_capacity(pairs.len());
    for pair in pairs {
        let r = evaluate_pair(&registrar, pair, &th);
        recall.push(PairMetrics { inlier_ratio: r.inlier_ratio, rmse: r.rmse, rre_deg: r.rre_deg, rte_m: r.rte_m });
        on_pair(&r);
        results.push(r);
    }
    (results, recall.summary().into())
}
