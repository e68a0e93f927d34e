//! RANSAC over putative correspondences, parallel and deterministic.
//!
//! Hypothesis `i` draws its sample from a ChaCha8 stream selected by `i` under a
//! key derived from the seed, so results do not depend on the thread count.
//! Hypotheses run in batches; the best is chosen by (inlier count desc,
//! inlier RMSE asc, hypothesis index asc), and the early-exit test runs after each batch.

use nalgebra::{Isometry3, Point3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::RegistrationError;
use super::kabsch::{fit_pairs, to_f64};
use super::scoring::Scorer;

/// RANSAC parameters. `Default` is tuned for speed (early exit, refit);
/// [`RansacSettings::open3d_benchmark`] mirrors the CoFiNet benchmark script.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacSettings {
    /// Inlier threshold in metres: inlier iff `|T src - tgt| < threshold`.
    pub max_correspondence_distance: f64,
    /// Correspondences per hypothesis (>= 3; KITTI uses 4).
    pub sample_size: usize,
    /// Maximum number of hypotheses.
    pub max_iterations: usize,
    /// Early-exit confidence in [0, 1]; 1 disables the early exit.
    pub confidence: f64,
    /// Edge-length checker ratio: every sampled pair needs `min/max >= ratio` of its src/tgt edge lengths.
    pub edge_length_ratio: Option<f64>,
    /// Distance checker: every sampled correspondence lies within this distance after the fit.
    pub distance_check: Option<f64>,
    /// Final least-squares refit on the inliers (up to two rounds, kept while the inlier count does not drop).
    pub refit: bool,
    /// Seed of the hypothesis streams.
    pub seed: u64,
    /// Hypotheses evaluated in parallel between early-exit tests.
    pub batch: usize,
}

impl Default for RansacSettings {
    fn default() -> Self {
        RansacSettings {
            max_correspondence_distance: 0.05,
            sample_size: 3,
            max_iterations: 50_000,
            confidence: 0.999,
            edge_length_ratio: Some(0.9),
            distance_check: Some(0.05),
            refit: true,
            seed: 0,
            batch: 256,
        }
    }
}

impl RansacSettings {
    /// What the CoFiNet 3DMatch benchmark does with Open3D 0.20's
    /// `registration_ransac_based_on_correspondence`: 0.05 m, `ransac_n = 3`,
    /// EdgeLength(0.9) + Distance(0.05) checkers, 50,000 iterations with no early
    /// exit (the script's `RANSACConvergenceCriteria(50000, 1000)` passes 1000 as
    /// confidence, clamped to 1.0), best = most inliers then lower RMSE, no refit.
    pub fn open3d_benchmark() -> Self {
        RansacSettings { confidence: 1.0, refit: false, ..Self::default() }
    }

    /// KITTI thresholds (0.3 m, `ransac_n = 4`, distance checker 0.3 m) on the fast defaults.
    /// For the benchmark-faithful variant use these fields over [`Self::open3d_benchmark`].
    pub fn kitti() -> Self {
        RansacSettings {
            max_correspondence_distance: 0.3,
            sample_size: 4,
            distance_check: Some(0.3),
            ..Self::default()
        }
    }

    /// Checks ranges; returns the first problem found.
    fn validate(&self) -> Result<(), RegistrationError> {
        let bad = RegistrationError::InvalidSettings;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.max_correspondence_distance) {
            return Err(bad("max_correspondence_distance must be finite and > 0"));
        }
        if self.sample_size < 3 {
            return Err(bad("sample_size must be >= 3"));
        }
        if self.max_iterations == 0 || self.batch == 0 {
            return Err(bad("max_iterations and batch must be >= 1"));
        }
        if !(0.0..=1.0).contains(&self.confidence) {
            return Err(bad("confidence must lie in [0, 1]"));
        }
        if self.edge_length_ratio.is_some_and(|r| !(0.0..=1.0).contains(&r)) {
            return Err(bad("edge_length_ratio must lie in [0, 1]"));
        }
        if self.distance_check.is_some_and(|d| !positive(d)) {
            return Err(bad("distance_check must be finite and > 0"));
        }
        Ok(())
    }
}

/// Outcome of [`ransac`].
#[derive(Debug, Clone, PartialEq)]
pub struct RansacResult {
    /// Best transform (source into target).
    pub transform: Isometry3<f64>,
    /// Indices of the inlier correspondences under `transform`.
    pub inliers: Vec<usize>,
    /// `inliers.len()`.
    pub inlier_count: usize,
    /// `inlier_count / correspondences`.
    pub inlier_fraction: f64,
    /// RMSE of the inlier residuals in metres (0 without inliers).
    pub inlier_rmse: f64,
    /// Hypotheses drawn and evaluated (including those rejected by checkers).
    pub iterations: usize,
}

/// A scored hypothesis.
#[derive(Clone)]
struct Candidate {
    index: usize,
    count: usize,
    sse: f64,
    transform: Isometry3<f64>,
}

impl Candidate {
    /// Total order: more inliers, then lower SSE (= lower RMSE at equal count), then lower index.
    fn better_than(&self, o: &Candidate) -> bool {
        use std::cmp::Ordering::{Equal, Greater, Less};
        match (self.count.cmp(&o.count), self.sse.total_cmp(&o.sse)) {
            (Greater, _) | (Equal, Less) => true,
            (Equal, Equal) => self.index < o.index,
            _ => false,
        }
    }
}

/// Picks the better of two candidates.
fn best_of(a: Candidate, b: Candidate) -> Candidate {
    if a.better_than(&b) { a } else { b }
}

/// Robust rigid fit from correspondences `src[i] <-> tgt[i]`.
///
/// # Errors
/// [`RegistrationError::LengthMismatch`], [`RegistrationError::NonFinite`],
/// [`RegistrationError::InvalidSettings`], [`RegistrationError::TooFewCorrespondences`]
/// (fewer than `sample_size`), [`RegistrationError::NoValidHypothesis`] when no
/// hypothesis passed the checkers with at least one inlier.
pub fn ransac(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    settings: &RansacSettings,
) -> Result<RansacResult, RegistrationError> {
    // Validate input.
    settings.validate()?;
    if src.len() != tgt.len() {
        return Err(RegistrationError::LengthMismatch { left: src.len(), right: tgt.len() });
    }
    if src.len() < settings.sample_size {
        return Err(RegistrationError::TooFewCorrespondences { found: src.len(), required: settings.sample_size });
    }
    if !src.iter().chain(tgt).flatten().all(|v| v.is_finite()) {
        return Err(RegistrationError::NonFinite);
    }
    let run = Run::new(src, tgt, settings);
    // Batches of parallel hypotheses, early-exit test in between.
    let mut best: Option<Candidate> = None;
    let mut evaluated = 0;
    while evaluated < settings.max_iterations {
        let end = (evaluated + settings.batch).min(settings.max_iterations);
        let batch_best = (evaluated..end)
            .into_par_iter()
            .map_init(|| Vec::with_capacity(settings.sample_size), |buf, i| run.hypothesis(i, buf))
            .flatten()
            .reduce_with(best_of);
        best = match (best, batch_best) {
            (Some(a), Some(b)) => Some(best_of(a, b)),
            (a, b) => a.or(b),
        };
        evaluated = end;
        if best.as_ref().is_some_and(|b| run.converged(b.count, evaluated)) {
            break;
        }
    }
    let best = best.filter(|b| b.count > 0).ok_or(RegistrationError::NoValidHypothesis)?;
    Ok(run.finish(best, evaluated))
}

/// Shared state of one RANSAC run.
struct Run<'a> {
    src: &'a [[f32; 3]],
    tgt: &'a [[f32; 3]],
    settings: &'a RansacSettings,
    scorer: Scorer,
    thr2: f32,
    key: [u8; 32],
}

impl<'a> Run<'a> {
    fn new(src: &'a [[f32; 3]], tgt: &'a [[f32; 3]], settings: &'a RansacSettings) -> Self {
        let thr = settings.max_correspondence_distance as f32;
        let key = ChaCha8Rng::seed_from_u64(settings.seed).get_seed();
        Run { src, tgt, settings, scorer: Scorer::new(src, tgt), thr2: thr * thr, key }
    }

    /// Draws, checks, fits and scores hypothesis `i`; `None` when rejected.
    fn hypothesis(&self, i: usize, sample: &mut Vec<usize>) -> Option<Candidate> {
        self.draw(i, sample);
        if !self.edges_ok(sample) {
            return None;
        }
        let pairs = sample.iter().map(|&j| (to_f64(self.src[j]), to_f64(self.tgt[j]), 1.0));
        let transform = fit_pairs(pairs).ok()?;
        if !self.distances_ok(&transform, sample) {
            return None;
        }
        let (count, sse) = self.scorer.score(&transform, self.thr2);
        Some(Candidate { index: i, count, sse, transform })
    }

    /// `sample_size` distinct indices from stream `i`.
    fn draw(&self, i: usize, sample: &mut Vec<usize>) {
        let mut rng = ChaCha8Rng::from_seed(self.key);
        rng.set_stream(i as u64);
        sample.clear();
        while sample.len() < self.settings.sample_size {
            let j = rng.random_range(0..self.scorer.len());
            if !sample.contains(&j) {
                sample.push(j);
            }
        }
    }

    /// Edge-length checker (Open3D semantics: fails if either edge < ratio * the other).
    fn edges_ok(&self, sample: &[usize]) -> bool {
        let Some(ratio) = self.settings.edge_length_ratio else {
            return true;
        };
        let dist = |a: [f32; 3], b: [f32; 3]| (to_f64(a) - to_f64(b)).norm();
        sample.iter().enumerate().all(|(k, &a)| {
            sample[k + 1..].iter().all(|&b| {
                let ds = dist(self.src[a], self.src[b]);
                let dt = dist(self.tgt[a], self.tgt[b]);
                !(ds < dt * ratio || dt < ds * ratio)
            })
        })
    }

    /// Distance checker: each sampled correspondence within the threshold after `t`.
    fn distances_ok(&self, t: &Isometry3<f64>, sample: &[usize]) -> bool {
        let Some(d) = self.settings.distance_check else {
            return true;
        };
        sample.iter().all(|&j| (t * Point3::from(to_f64(self.src[j])) - Point3::from(to_f64(self.tgt[j]))).norm() <= d)
    }

    /// Early exit once `evaluated >= log(1 - confidence) / log(1 - w^n)`.
    fn converged(&self, count: usize, evaluated: usize) -> bool {
        let conf = self.settings.confidence;
        if conf >= 1.0 || count == 0 {
            return false;
        }
        let w = count as f64 / self.scorer.len() as f64;
        let p_good = w.powi(self.settings.sample_size as i32);
        if p_good >= 1.0 {
            return true;
        }
        let needed = (1.0 - conf).ln() / (1.0 - p_good).ln();
        evaluated as f64 >= needed
    }

    /// Optional refit on the inliers, then the final inlier set.
    fn finish(&self, best: Candidate, iterations: usize) -> RansacResult {
        let (mut transform, mut count) = (best.transform, best.count);
        if self.settings.refit {
            for _ in 0..2 {
                let (inl, _) = self.scorer.inliers(&transform, self.thr2);
                let pairs = inl.iter().map(|&j| (to_f64(self.src[j]), to_f64(self.tgt[j]), 1.0));
                let Ok(refit) = fit_pairs(pairs) else { break };
                // Keep the refit only if it does not lose inliers.
                let (c, _) = self.scorer.score(&refit, self.thr2);
                if c < count {
                    break;
                }
                (transform, count) = (refit, c);
            }
        }
        let (inliers, inlier_rmse) = self.scorer.inliers(&transform, self.thr2);
        RansacResult {
            transform,
            inlier_count: inliers.len(),
            inlier_fraction: inliers.len() as f64 / self.scorer.len() as f64,
            inlier_rmse,
            inliers,
            iterations,
        }
    }
}

#[cfg(test)]
mod tests;
