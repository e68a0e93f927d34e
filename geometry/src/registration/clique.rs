//! A robust rigid fit from correspondences through cliques of the pairwise-consistency graph: prune the
//! outliers by geometry before any pose is fitted, then fit, score and refine a few pose hypotheses.
//!
//! 1. **Graph** ([`ConsistencyGraph`]): correspondences `i`, `j` are consistent when
//!    `| |s_i - s_j| - |t_i - t_j| | <= pair_bound` (TEASER++'s rigid distance invariant).
//! 2. **Seeds**: the `max_seeds` correspondences with the most triangles; a node's triangle count
//!    `sum_{j ~ i} |N(i) & N(j)|` is its second-order consistency (SC2-PCR, Chen et al., CVPR 2022, eqs.
//!    6-7), which separates inliers, whose neighbours are consistent with each other, from outliers that are
//!    consistent with many but by chance. Estimated from samples of the neighbours and of the columns for
//!    every node, then over all columns for the `candidates` that lead (the rest follow in the first order).
//! 3. **Cliques**: from each seed a maximal clique, grown greedily within its neighbourhood, most common
//!    neighbours first (MAC, Zhang et al., CVPR 2023, finds maximal cliques exactly; a greedy one per seed
//!    keeps the cost at `O(seeds * degree * n / 64)`). A seed that is already an inlier of an earlier
//!    hypothesis is skipped, so the seeds spread over the motions the correspondences support.
//! 4. **Hypotheses**: a least-squares rigid fit (Kabsch) on each clique, scored over *all* correspondences
//!    by the truncated quadratic `sum_i max(0, 1 - r_i^2 / eps^2)`, `r_i = |T s_i - t_i|`, `eps` the noise bound
//!    (the TLS cost of TEASER++ and MAC's hypothesis score); the best is refitted on its inliers (`r_i <= eps`)
//!    while the score grows.
//!
//! Why this and not the others named in the literature: exact maximum cliques (TEASER++) and the
//! enumeration of all maximal cliques (MAC) grow exponentially on the dense inlier graphs of good learned
//! matches; RANSAC needs `log(1 - p) / log(1 - w^3)` samples, about 460,000 at 1 % inliers and p = 0.99,
//! where seeds from second-order consistency find the inlier clique in a few hundred fits. The score over
//! all correspondences, not the clique size, picks among hypotheses, so a large clique of consistent outliers
//! (a repeated structure) loses to a pose that more correspondences agree with.
//!
//! Deterministic: no random choice; ties go to the lower index. Memory: the graph's bit matrix (`n^2 / 8`
//! bytes for `n` nodes) and `O(n)` besides; past [`MAX_GRAPH_NODES`] correspondences the graph holds an even
//! subset of them (at most 18 MB), and every correspondence still scores the hypotheses.

use nalgebra::Isometry3;
use rayon::prelude::*;

use super::RegistrationError;
use super::consistency::ConsistencyGraph;
use super::kabsch::{fit_pairs, to_f64};
use super::scoring::Scorer;
use crate::cloud::se3::same_pose;

/// The most correspondences the consistency graph holds; more are thinned evenly (every `n / MAX`-th) for
/// the graph, the seeds and the cliques, while the scores and the refit see all of them.
pub const MAX_GRAPH_NODES: usize = 12_000;
/// Neighbours of a node sampled for that estimate (four times as many for the candidates' second one).
const SAMPLED_NEIGHBOURS: usize = 64;
/// Seeds grown into cliques in parallel between two updates of the covered correspondences.
const SEED_BATCH: usize = 8;

/// Settings of [`clique_pose`].
#[derive(Debug, Clone, PartialEq)]
pub struct CliqueSettings {
    /// `eps`: a correspondence is an inlier of a pose when `|T s - t| <= eps` (metres).
    pub noise_bound: f64,
    /// Two correspondences are consistent when their distances differ by at most this (metres).
    pub pair_bound: f64,
    /// Nodes of most (estimated) triangles whose triangles are counted exactly.
    pub candidates: usize,
    /// Seeds (of most triangles) each grown into a clique and fitted.
    pub max_seeds: usize,
    /// Distinct hypotheses returned besides the best, best first (for verification on the clouds).
    pub hypotheses: usize,
}

impl CliqueSettings {
    /// Settings for a noise bound `eps`: consistency within the same bound, 300 candidates, 100 seeds, no
    /// alternatives.
    pub fn with_noise_bound(eps: f64) -> Self {
        Self { noise_bound: eps, pair_bound: eps, candidates: 300, max_seeds: 100, hypotheses: 0 }
    }
}

impl Default for CliqueSettings {
    fn default() -> Self {
        Self::with_noise_bound(0.1)
    }
}

/// A fitted pose and what supports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// Source into target.
    pub transform: Isometry3<f64>,
    /// Correspondences within the noise bound.
    pub inliers: usize,
    /// The truncated quadratic score (see the module docs).
    pub score: f64,
    /// Size of the clique it was fitted on.
    pub clique: usize,
}

/// Outcome of [`clique_pose`].
#[derive(Debug, Clone, PartialEq)]
pub struct CliqueResult {
    /// The best pose (source into target).
    pub transform: Isometry3<f64>,
    /// Indices of the correspondences within the noise bound under it.
    pub inliers: Vec<usize>,
    /// RMS residual of those inliers (metres).
    pub inlier_rmse: f64,
    /// Its score.
    pub score: f64,
    /// Size of the clique it grew from.
    pub clique: usize,
    /// Other distinct hypotheses, best first (at most `hypotheses`).
    pub alternatives: Vec<Hypothesis>,
    /// Edges of the consistency graph (each counted once).
    pub edges: usize,
}

/// The pose of `src[i] <-> tgt[i]` through cliques of their consistency graph (see the module docs).
///
/// # Errors
/// [`RegistrationError::LengthMismatch`], [`RegistrationError::NonFinite`],
/// [`RegistrationError::InvalidSettings`], [`RegistrationError::TooFewCorrespondences`] (< 3),
/// [`RegistrationError::Degenerate`] when every clique of three or more is collinear,
/// [`RegistrationError::NoValidHypothesis`] when no clique of three exists.
pub fn clique_pose(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    settings: &CliqueSettings,
) -> Result<CliqueResult, RegistrationError> {
    let s = settings;
    check(src, tgt, s)?;
    // Step 1: the graph (on an even subset past `MAX_GRAPH_NODES`) and every node's degree.
    let pick =
        |v: &[[f32; 3]]| -> Vec<[f32; 3]> { (0..MAX_GRAPH_NODES).map(|k| v[k * v.len() / MAX_GRAPH_NODES]).collect() };
    let thinned = (src.len() > MAX_GRAPH_NODES).then(|| (pick(src), pick(tgt)));
    let (gsrc, gtgt) = thinned.as_ref().map_or((src, tgt), |(a, b)| (a.as_slice(), b.as_slice()));
    let graph = ConsistencyGraph::new(gsrc, gtgt, s.pair_bound as f32);
    let degree: Vec<usize> = (0..gsrc.len()).into_par_iter().map(|i| graph.degree(i)).collect();
    let edges = degree.iter().sum::<usize>() / 2;
    let seeds = ranked_seeds(&graph, &degree, s.candidates);
    // Steps 3 and 4 score over all correspondences; which graph nodes a hypothesis covers is scored on the
    // graph's own.
    let scorer = Scorer::new(src, tgt);
    let graph_scorer = thinned.as_ref().map(|(a, b)| Scorer::new(a, b));
    let cover = graph_scorer.as_ref().unwrap_or(&scorer);
    let eps2 = (s.noise_bound * s.noise_bound) as f32;
    let mut hypotheses = hypotheses_from(&graph, (gsrc, gtgt), &seeds, (&scorer, cover), eps2, s.max_seeds)?;
    // Best first (score, then the larger clique, then seed order: the sort is stable).
    hypotheses.sort_by(|a, b| b.score.total_cmp(&a.score).then(b.clique.cmp(&a.clique)));
    // The best refitted on its inliers while the score grows; then the distinct runners-up.
    let best = refine(src, tgt, &scorer, hypotheses[0].clone(), eps2);
    let mut alternatives: Vec<Hypothesis> = Vec::new();
    for h in &hypotheses[1..] {
        if alternatives.len() >= s.hypotheses {
            break;
        }
        let h = refine(src, tgt, &scorer, h.clone(), eps2);
        let distinct = |o: &Hypothesis| !same_pose(&o.transform, &h.transform, s.noise_bound);
        if distinct(&best) && alternatives.iter().all(distinct) {
            alternatives.push(h);
        }
    }
    let (inliers, inlier_rmse) = scorer.inliers(&best.transform, eps2);
    Ok(CliqueResult {
        transform: best.transform,
        inliers,
        inlier_rmse,
        score: best.score,
        clique: best.clique,
        alternatives,
        edges,
    })
}

/// Step 0: the correspondences pair up, the settings make sense, there are three and all are finite.
fn check(src: &[[f32; 3]], tgt: &[[f32; 3]], s: &CliqueSettings) -> Result<(), RegistrationError> {
    if src.len() != tgt.len() {
        return Err(RegistrationError::LengthMismatch { left: src.len(), right: tgt.len() });
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(s.noise_bound) || !positive(s.pair_bound) {
        return Err(RegistrationError::InvalidSettings("noise_bound and pair_bound must be finite and > 0"));
    }
    if s.max_seeds == 0 || s.candidates == 0 {
        return Err(RegistrationError::InvalidSettings("max_seeds and candidates must be >= 1"));
    }
    if src.len() < 3 {
        return Err(RegistrationError::TooFewCorrespondences { found: src.len(), required: 3 });
    }
    if !src.iter().chain(tgt).flatten().all(|v| v.is_finite()) {
        return Err(RegistrationError::NonFinite);
    }
    Ok(())
}

/// Step 2: seeds. Every node's triangles estimated from a sample of its neighbours over a sample of the
/// columns, the `candidates` with the most estimated again on all columns, and ranked; past the candidates,
/// the first estimate's order (seeds of other motions, once the leaders are covered). Degree alone does not
/// rank inliers first: an inlier whose target lies where few outliers do has few chance edges.
fn ranked_seeds(graph: &ConsistencyGraph, degree: &[usize], candidates: usize) -> Vec<(usize, f64)> {
    let approx = graph.sampled_triangles(SAMPLED_NEIGHBOURS, degree);
    let mut ranked: Vec<usize> = (0..degree.len()).filter(|&i| degree[i] >= 2).collect();
    ranked.sort_by(|&a, &b| approx[b].total_cmp(&approx[a]).then(a.cmp(&b)));
    let rest = ranked.split_off(candidates.min(ranked.len()));
    let mut seeds: Vec<(usize, f64)> =
        ranked.par_iter().map(|&i| (i, graph.triangles(i, 4 * SAMPLED_NEIGHBOURS, None))).collect();
    seeds.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    seeds.extend(rest.into_iter().map(|i| (i, approx[i])));
    seeds
}

/// Steps 3 and 4: a greedy maximal clique from each seed, its fit, scored over all correspondences, until
/// `max_seeds` are fitted. A seed that is an inlier of an earlier hypothesis would fit the same pose again:
/// skipped, so that the seeds reach other motions (batches of seeds run in parallel; the order is fixed, so
/// is the result). No hypothesis at all is an error: degenerate when a clique was.
fn hypotheses_from(
    graph: &ConsistencyGraph,
    (gsrc, gtgt): (&[[f32; 3]], &[[f32; 3]]),
    seeds: &[(usize, f64)],
    (scorer, cover): (&Scorer, &Scorer),
    eps2: f32,
    max_seeds: usize,
) -> Result<Vec<Hypothesis>, RegistrationError> {
    let mut covered = vec![false; gsrc.len()];
    let mut fitted: Vec<Result<Hypothesis, RegistrationError>> = Vec::with_capacity(max_seeds);
    let mut next = seeds.iter().map(|&(seed, _)| seed);
    while fitted.len() < max_seeds {
        let batch: Vec<usize> = next.by_ref().filter(|&i| !covered[i]).take(SEED_BATCH).collect();
        if batch.is_empty() {
            break;
        }
        let results: Vec<Result<Hypothesis, RegistrationError>> = batch
            .par_iter()
            .map(|&seed| {
                let clique = grow_clique(graph, seed);
                if clique.len() < 3 {
                    return Err(RegistrationError::NoValidHypothesis);
                }
                let transform = fit(gsrc, gtgt, &clique)?;
                let (inliers, score) = score(scorer, &transform, eps2);
                Ok(Hypothesis { transform, inliers, score, clique: clique.len() })
            })
            .collect();
        for h in results.iter().flatten() {
            for i in cover.inliers(&h.transform, eps2).0 {
                covered[i] = true;
            }
        }
        fitted.extend(results);
    }
    let degenerate = fitted.iter().any(|h| matches!(h, Err(RegistrationError::Degenerate)));
    let hypotheses: Vec<Hypothesis> = fitted.into_iter().flatten().collect();
    if hypotheses.is_empty() {
        return Err(if degenerate { RegistrationError::Degenerate } else { RegistrationError::NoValidHypothesis });
    }
    Ok(hypotheses)
}

/// A maximal clique containing `seed`: its neighbours by most common neighbours with it (then index), each
/// taken when consistent with every member so far.
fn grow_clique(graph: &ConsistencyGraph, seed: usize) -> Vec<usize> {
    let js: Vec<usize> = graph.neighbours(seed).collect();
    let mut order: Vec<(usize, usize)> = graph.common_with(seed, &js).into_iter().zip(js).collect();
    order.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    // `mask`: the nodes consistent with every member so far.
    let mut mask: Vec<u64> = graph.row(seed).to_vec();
    let mut clique = vec![seed];
    for (_, j) in order {
        if mask[j / 64] >> (j % 64) & 1 == 1 {
            clique.push(j);
            mask.iter_mut().zip(graph.row(j)).for_each(|(m, r)| *m &= r);
        }
    }
    clique
}

/// Least-squares rigid fit on the listed correspondences.
fn fit(src: &[[f32; 3]], tgt: &[[f32; 3]], idx: &[usize]) -> Result<Isometry3<f64>, RegistrationError> {
    fit_pairs(idx.iter().map(|&i| (to_f64(src[i]), to_f64(tgt[i]), 1.0)))
}

/// Inliers and the truncated quadratic score of `t`.
fn score(scorer: &Scorer, t: &Isometry3<f64>, eps2: f32) -> (usize, f64) {
    let (count, sse) = scorer.score(t, eps2);
    (count, count as f64 - sse / eps2 as f64)
}

/// Refits `h` on its inliers, up to five times, while the score grows.
fn refine(src: &[[f32; 3]], tgt: &[[f32; 3]], scorer: &Scorer, mut h: Hypothesis, eps2: f32) -> Hypothesis {
    for _ in 0..5 {
        let (inliers, _) = scorer.inliers(&h.transform, eps2);
        let Ok(t) = fit(src, tgt, &inliers) else { break };
        let (count, sc) = score(scorer, &t, eps2);
        if sc <= h.score {
            break;
        }
        h = Hypothesis { transform: t, inliers: count, score: sc, clique: h.clique };
    }
    h
}

#[cfg(test)]
mod tests;
