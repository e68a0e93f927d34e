//! `cofinet-weights eval --ablation`: the pose stage's variants side by side on the same network output. Each pair
//! is prepared (with its geometric correspondences) and passed through the network once; then every
//! estimator (RANSAC, cliques) runs on every correspondence source (learned, geometric, both), with the
//! preset's ICP, candidate competition and confidence rule, and is scored by the criterion of its kind.

use crate::data::TrainPair;
use cofinet_geometry::eval::{PairKind, rre_deg, rte};
use cofinet_network::CoFiNet;
use cofinet_registrar::{MatchSource, Registrar, RegistrarSettings};
use serde::Serialize;
use std::time::Instant;

/// One variant of the pose stage.
#[derive(Debug, Clone)]
pub struct Variant {
    /// `<estimator> on <matches>`.
    pub name: String,
    /// The settings it registers with.
    pub settings: RegistrarSettings,
}

/// RANSAC and cliques (each at the preset's inlier distance) on learned, geometric and both.
pub fn variants(base: &RegistrarSettings) -> Vec<Variant> {
    let mut out = Vec::new();
    for estimator in [base.ransac_estimator(), base.clique_estimator()] {
        for matches in [MatchSource::Learned, MatchSource::Geometric, MatchSource::Both] {
            out.push(Variant {
                name: format!("{} on {}", estimator.name(), matches.name()),
                settings: RegistrarSettings { estimator: estimator.clone(), matches, ..base.clone() },
            });
        }
    }
    out
}

/// One variant on one pair.
#[derive(Debug, Clone, Serialize)]
pub struct AblationResult {
    /// Pair name.
    pub pair: String,
    /// Its kind (`pairs.json` spelling).
    pub kind: String,
    /// The variant.
    pub variant: String,
    /// By the criterion of the kind.
    pub registered: bool,
    /// The registrar's verdict.
    pub confident: bool,
    /// Rotation error, degrees.
    pub rre_deg: f64,
    /// Translation error, metres.
    pub rte_m: f64,
    /// Which candidate won.
    pub pose_source: String,
    /// Support of the returned pose: inliers, inlier fraction, clique, overlap.
    pub inliers: usize,
    /// Inliers over the correspondences that fed the estimator.
    pub inlier_fraction: f64,
    /// Clique size (clique estimator).
    pub clique: Option<usize>,
    /// Verified overlap.
    pub overlap: f64,
    /// Time of the pose stage, milliseconds.
    pub pose_ms: f64,
    /// Why the pair failed before the pose stage, if it did.
    pub error: Option<String>,
}

/// Runs every variant on every pair (`kinds[i]` the kind of `pairs[i]`), calling `on_pair` after each pair.
pub fn run(
    model: CoFiNet,
    base: &RegistrarSettings,
    pairs: &[TrainPair],
    kinds: &[PairKind],
    mut on_pair: impl FnMut(&str),
) -> Vec<AblationResult> {
    let device = burn::prelude::Device::flex();
    let variants = variants(base);
    // The geometric correspondences are computed once, by a preparation that uses them.
    let prepare_with = RegistrarSettings { matches: MatchSource::Both, ..base.clone() };
    let registrar = Registrar::from_model(model, prepare_with.clone(), &device);
    let mut out = Vec::new();
    for (pair, kind) in pairs.iter().zip(kinds) {
        let failed = |v: &Variant, e: String| AblationResult {
            pair: pair.name.clone(),
            kind: kind.name().into(),
            variant: v.name.clone(),
            registered: false,
            confident: false,
            rre_deg: f64::NAN,
            rte_m: f64::NAN,
            pose_source: String::new(),
            inliers: 0,
            inlier_fraction: 0.0,
            clique: None,
            overlap: 0.0,
            pose_ms: 0.0,
            error: Some(e),
        };
        let network = prepare_with.prepare(&pair.src, &pair.tgt).and_then(|p| {
            let m = registrar.run_network(&p)?;
            Ok((p, m))
        });
        match network {
            Err(e) => out.extend(variants.iter().map(|v| failed(v, e.to_string()))),
            Ok((prepared, matches)) => {
                for v in &variants {
                    let t = Instant::now();
                    match v.settings.estimate_pose(&prepared, &matches) {
                        Err(e) => out.push(failed(v, e.to_string())),
                        Ok(reg) => out.push(AblationResult {
                            pair: pair.name.clone(),
                            kind: kind.name().into(),
                            variant: v.name.clone(),
                            registered: kind.registered(&pair.src, &reg.transform, &pair.gt),
                            confident: reg.confident(),
                            rre_deg: rre_deg(&reg.transform, &pair.gt),
                            rte_m: rte(&reg.transform, &pair.gt),
                            pose_source: reg.pose_source.name().into(),
                            inliers: reg.support.inliers,
                            inlier_fraction: reg.support.inlier_fraction,
                            clique: reg.support.clique,
                            overlap: reg.support.overlap,
                            pose_ms: t.elapsed().as_secs_f64() * 1e3,
                            error: None,
                        }),
                    }
                }
            }
        }
        on_pair(&pair.name);
    }
    out
}

/// Markdown tables: per variant and kind, registered / confident (wrong ones flagged) / median pose ms; then
/// per pair, registered or not per variant.
pub fn format_tables(results: &[AblationResult]) -> String {
    let mut variants: Vec<&str> = Vec::new();
    let mut kinds: Vec<&str> = Vec::new();
    let mut pairs: Vec<&str> = Vec::new();
    for r in results {
        for (list, v) in [(&mut variants, &r.variant), (&mut kinds, &r.kind), (&mut pairs, &r.pair)] {
            if !list.contains(&v.as_str()) {
                list.push(v);
            }
        }
    }
    let mut out = String::from("| variant |");
    for k in &kinds {
        out += &format!(" {k} |");
    }
    out += " all | confident right / wrong | median pose ms |\n|---|";
    out += &"---:|".repeat(kinds.len() + 3);
    out += "\n";
    for v in &variants {
        let of: Vec<&AblationResult> = results.iter().filter(|r| r.variant == *v).collect();
        out += &format!("| {v} |");
        for k in &kinds {
            let n = of.iter().filter(|r| r.kind == *k).count();
            let ok = of.iter().filter(|r| r.kind == *k && r.registered).count();
            out += &format!(" {ok} of {n} |");
        }
        let ok = of.iter().filter(|r| r.registered).count();
        let right = of.iter().filter(|r| r.confident && r.registered).count();
        let wrong = of.iter().filter(|r| r.confident && !r.registered).count();
        let mut ms: Vec<f64> = of.iter().map(|r| r.pose_ms).collect();
        ms.sort_by(f64::total_cmp);
        let median = ms.get(ms.len() / 2).copied().unwrap_or(0.0);
        out += &format!(" {ok} of {} | {right} / {wrong} | {median:.0} |\n", of.len());
    }
    out += "\n| pair |";
    for v in &variants {
        out += &format!(" {v} |");
    }
    out += "\n|---|";
    out += &"---|".repeat(variants.len());
    out += "\n";
    for p in &pairs {
        out += &format!("| {p} |");
        for v in &variants {
            let cell = results.iter().find(|r| r.pair == *p && r.variant == *v).map_or("-".to_string(), |r| {
                let mark = if r.registered { "yes" } else { "no" };
                let conf = if r.confident { ", conf" } else { "" };
                format!("{mark} {:.1} deg{conf}", r.rre_deg)
            });
            out += &format!(" {cell} |");
        }
        out += "\n";
    }
    out
}
