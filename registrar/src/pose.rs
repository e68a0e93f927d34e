//! Stage 3, on the CPU after the device: the correspondences that feed the estimator (N learned ones sampled
//! by c_global, the geometric ones of the prepared pair, or both), a pose from each set (RANSAC, consistency
//! cliques or Kabsch), every candidate refined by point-to-plane ICP, the one with the most joint evidence
//! (verified overlap times agreeing correspondences) kept, whether the geometric candidate reaches it, the
//! verdict of the confidence rule and the information matrix. A pair whose
//! correspondences admit no pose comes back not confident, with the identity and the reason.

use crate::error::RegistrarError;
use crate::prepare::PreparedPair;
use crate::result::{Refinement, Registration};
use crate::settings::{PoseEstimator, RegistrarSettings};
use crate::verdict::{Doubt, Support, Verdict};
use cofinet_geometry::cloud::se3::{point_map, same_pose};
use cofinet_geometry::registration::{
    IcpMetric, IcpResult, IcpSettings, IcpTarget, RansacSettings, RegistrationError, clique_pose, kabsch, ransac,
    weighted_sample_without_replacement,
};
use cofinet_network::fine::FineMatches;
use cofinet_network::pipeline::{MatchOutput, StageTimings};
use cofinet_vocab::{Correspondence, MatchSource, PoseSource};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Matrix6, Point3, Vector6};
use std::time::Instant;

/// One set of correspondences (prepared points, paired by index) and where it comes from.
struct MatchSet {
    source: PoseSource,
    src: Vec<[f32; 3]>,
    tgt: Vec<[f32; 3]>,
    /// Per correspondence: c_global for learned ones, 1 for geometric ones (Kabsch's weights).
    weight: Vec<f32>,
}

/// A pose fitted to one set (prepared units), before refinement.
struct Estimate {
    transform: Isometry3<f64>,
    inlier_rmse: f64,
    /// The consistency clique it was fitted on (clique estimator).
    clique: Option<usize>,
}

/// Two candidates end at the same pose when their transforms differ by less than this many verification
/// distances (rotation-matrix difference plus translation difference, as `same_pose` measures).
const AGREE: f64 = 4.0;

/// Source points ICP aligns at most (a regular subsample; the verification uses every point).
const ICP_POINTS: usize = 6000;

/// A pose that may be returned, refined, with the overlap that verifies it (prepared units).
struct Candidate {
    transform: Isometry3<f64>,
    refined: Option<IcpResult>,
    inlier_rmse: f64,
    clique: Option<usize>,
    source: PoseSource,
    /// Prepared source points within the ICP distance of the target under `transform`.
    overlap: usize,
    /// Correspondences (of all that fed the estimators) within the estimator's inlier distance.
    agree: usize,
}

impl Candidate {
    /// The joint evidence for the pose: its overlap with the target times the correspondences that agree.
    fn evidence(&self) -> f64 {
        self.overlap as f64 * self.agree as f64
    }
}

/// The distinct candidate poses, which candidate holds each source's pose, and why a set admitted none.
struct Candidates {
    distinct: Vec<(PoseSource, Estimate)>,
    held_by: Vec<(PoseSource, usize)>,
    doubt: Option<Doubt>,
}

/// The chosen candidate's pose, refinement, verdict and support (none when no set admitted a pose).
struct Outcome {
    transform: Isometry3<f64>,
    refinement: Option<Refinement>,
    verdict: Verdict,
    support: Option<Support>,
    inlier_rmse: f64,
    pose_source: PoseSource,
}

impl RegistrarSettings {
    /// The CPU part after the device: the correspondence sets, a pose from each, refinement, the verified
    /// choice and its verdict. Errors only for failures that are not about the pair (invalid settings,
    /// non-finite values).
    pub fn estimate_pose(
        &self,
        prepared: &PreparedPair,
        matches: &MatchOutput,
    ) -> Result<Registration, RegistrarError> {
        let t = Instant::now();
        let sets = self.match_sets(prepared, &matches.fine);
        // Every correspondence once (the union, or the one set), for the support of the chosen pose.
        let all = sets.last().filter(|s| s.source == PoseSource::Both).or(sets.first());
        let Candidates { distinct, held_by, doubt } = self.candidate_poses(&sets)?;
        // The preset's ICP, else the default one: its distance is where every candidate's overlap is verified.
        let icp = self.icp.clone().unwrap_or_else(|| self.default_icp());
        let candidates = self.verified_candidates(prepared, &distinct, all, &icp)?;
        let outcome = match self.choose(candidates, &held_by, sets.len() > 1, icp.max_correspondence_distance) {
            Some((c, geometric_agrees)) => self.judged(prepared, c, all, geometric_agrees),
            None => {
                let found = sets.iter().map(|s| s.src.len()).max().unwrap_or(0);
                let d = doubt.unwrap_or(Doubt::TooFewCorrespondences { found, required: 3 });
                Outcome {
                    transform: Isometry3::identity(),
                    refinement: None,
                    verdict: Verdict::NotConfident(d),
                    support: None,
                    inlier_rmse: 0.0,
                    pose_source: PoseSource::default(),
                }
            }
        };
        Ok(self.registration(prepared, matches, outcome, t.elapsed().as_micros() as u64))
    }

    /// Step 1: the correspondence sets: N learned ones by c_global, the geometric ones, and their union.
    fn match_sets(&self, prepared: &PreparedPair, fine: &FineMatches) -> Vec<MatchSet> {
        let (src_pts, tgt_pts) = (&prepared.src, &prepared.tgt);
        let mut sets: Vec<MatchSet> = Vec::with_capacity(3);
        if self.matches != MatchSource::Geometric {
            let pick = weighted_sample_without_replacement(&fine.conf, self.samples, self.seed);
            sets.push(MatchSet {
                source: PoseSource::Learned,
                src: pick.iter().map(|&i| src_pts[fine.src[i]]).collect(),
                tgt: pick.iter().map(|&i| tgt_pts[fine.tgt[i]]).collect(),
                weight: pick.iter().map(|&i| fine.conf[i]).collect(),
            });
        }
        if self.matches != MatchSource::Learned {
            let g = prepared.geometric();
            sets.push(MatchSet {
                source: PoseSource::Geometric,
                src: g.iter().map(|m| src_pts[m.src]).collect(),
                tgt: g.iter().map(|m| tgt_pts[m.tgt]).collect(),
                weight: vec![1.0; g.len()],
            });
        }
        if sets.len() == 2 && sets.iter().all(|s| !s.src.is_empty()) {
            let both = MatchSet {
                source: PoseSource::Both,
                src: sets.iter().flat_map(|s| s.src.iter().copied()).collect(),
                tgt: sets.iter().flat_map(|s| s.tgt.iter().copied()).collect(),
                weight: sets.iter().flat_map(|s| s.weight.iter().copied()).collect(),
            };
            sets.push(both);
        }
        sets
    }

    /// Step 2: a pose from each set; a set that admits none says why. When the learned and the geometric
    /// poses agree, the union would give that pose again: it is not estimated. A pose another candidate
    /// already holds goes (the union often gives the pose of one of its parts); `held_by` keeps which
    /// candidate holds each source's pose.
    fn candidate_poses(&self, sets: &[MatchSet]) -> Result<Candidates, RegistrarError> {
        let tolerance = self.estimator.inlier_distance().unwrap_or(self.voxel_size as f64);
        let mut estimates: Vec<(PoseSource, Estimate)> = Vec::new();
        let mut doubt: Option<Doubt> = None;
        for set in sets {
            let agreed = |e: &[(PoseSource, Estimate)]| {
                e.len() == 2 && same_pose(&e[0].1.transform, &e[1].1.transform, tolerance)
            };
            if set.source == PoseSource::Both && agreed(&estimates) {
                continue;
            }
            match self.estimate(set) {
                Ok(e) => estimates.push((set.source, e)),
                Err(e) => match Doubt::from_estimator(&e) {
                    Some(d) => doubt = doubt.or(Some(d)),
                    None => return Err(RegistrarError::Pose(e)),
                },
            }
        }
        let mut distinct: Vec<(PoseSource, Estimate)> = Vec::with_capacity(estimates.len());
        let mut held_by: Vec<(PoseSource, usize)> = Vec::with_capacity(estimates.len());
        for (source, e) in estimates {
            match distinct.iter().position(|(_, d)| same_pose(&d.transform, &e.transform, tolerance)) {
                Some(k) => held_by.push((source, k)),
                None => {
                    held_by.push((source, distinct.len()));
                    distinct.push((source, e));
                }
            }
        }
        Ok(Candidates { distinct, held_by, doubt })
    }

    /// Step 3: each candidate (and the guess) refined by ICP on a subsample of the source, then verified on
    /// all of it: its overlap with the target at the ICP distance (the default ICP's when the preset has
    /// none, so that the overlap means the same either way) and the correspondences it agrees with.
    fn verified_candidates(
        &self,
        prepared: &PreparedPair,
        distinct: &[(PoseSource, Estimate)],
        all: Option<&MatchSet>,
        icp_settings: &IcpSettings,
    ) -> Result<Vec<Candidate>, RegistrarError> {
        let (src_pts, tgt_pts) = (&prepared.src, &prepared.tgt);
        let verify_at = icp_settings.max_correspondence_distance;
        let metric =
            if self.icp.is_some() || prepared.guess.is_some() { icp_settings.metric } else { IcpMetric::PointToPoint };
        let target = IcpTarget::new(tgt_pts, metric).map_err(RegistrarError::Pose)?;
        let step = src_pts.len().div_ceil(ICP_POINTS).max(1);
        let icp_src: Vec<[f32; 3]> = src_pts.iter().step_by(step).copied().collect();
        let within = self.estimator.inlier_distance().unwrap_or(self.refinement_distance());
        let refine = |initial: &Isometry3<f64>, always: bool| -> Option<IcpResult> {
            (self.icp.is_some() || always).then(|| target.align(&icp_src, initial, icp_settings).ok()).flatten()
        };
        let verified = |initial: Isometry3<f64>, refined: Option<IcpResult>, e: (f64, Option<usize>), source| {
            let transform = refined.as_ref().map_or(initial, |r| r.transform);
            let overlap = target.overlap(src_pts, &transform, verify_at);
            let agree = all.map_or(0, |s| count_within(&s.src, &s.tgt, &transform, within));
            Candidate { transform, refined, inlier_rmse: e.0, clique: e.1, source, overlap, agree }
        };
        let mut candidates: Vec<Candidate> = distinct
            .iter()
            .map(|(source, e)| verified(e.transform, refine(&e.transform, false), (e.inlier_rmse, e.clique), *source))
            .collect();
        if let Some(guess) = prepared.guess {
            // The guess is refined whatever the preset says: it is a prediction, not a fit.
            candidates.push(verified(guess, refine(&guess, true), (0.0, None), PoseSource::Guess));
        }
        Ok(candidates)
    }

    /// Step 4: the most joint evidence wins: overlap times agreeing correspondences (ties: the earlier).
    /// With both sources, whether the geometric correspondences' own candidate ends at the chosen pose.
    fn choose(
        &self,
        mut candidates: Vec<Candidate>,
        held_by: &[(PoseSource, usize)],
        both_sources: bool,
        verify_at: f32,
    ) -> Option<(Candidate, Option<bool>)> {
        let best = (0..candidates.len())
            .reduce(|a, b| if candidates[b].evidence() > candidates[a].evidence() { b } else { a })?;
        let geometric_agrees = both_sources.then(|| {
            let geometric = held_by.iter().find(|(s, _)| *s == PoseSource::Geometric).map(|&(_, k)| k);
            geometric.is_some_and(|g| {
                g == best
                    || same_pose(&candidates[g].transform, &candidates[best].transform, AGREE * f64::from(verify_at))
            })
        });
        Some((candidates.swap_remove(best), geometric_agrees))
    }

    /// The chosen candidate's support and the confidence rule's verdict on it. The overlap is the verified
    /// one whether ICP ran or not: refinement turned off cannot make a pose confident.
    fn judged(
        &self,
        prepared: &PreparedPair,
        c: Candidate,
        all: Option<&MatchSet>,
        geometric_agrees: Option<bool>,
    ) -> Outcome {
        let overlap = c.overlap as f64 / prepared.src.len().max(1) as f64;
        let refinement = c.refined.as_ref().map(|r| Refinement {
            inliers: c.overlap,
            overlap,
            inlier_rmse: r.inlier_rmse / prepared.scale as f64,
            iterations: r.iterations,
        });
        let total = all.map_or(0, |s| s.src.len());
        let support = Support {
            inliers: c.agree,
            inlier_fraction: if total == 0 { 0.0 } else { c.agree as f64 / total as f64 },
            clique: c.clique,
            overlap,
            geometric_agrees,
        };
        Outcome {
            transform: c.transform,
            refinement,
            verdict: self.confidence.judge(&support),
            support: Some(support),
            inlier_rmse: c.inlier_rmse,
            pose_source: c.source,
        }
    }

    /// Steps 5 and 6: the information matrix of the pose within the refinement distance, then the answer
    /// in the input's units (object and LiDAR scans were scaled), indices into the clouds as given.
    fn registration(&self, prepared: &PreparedPair, matches: &MatchOutput, o: Outcome, pose_us: u64) -> Registration {
        let (src_pts, tgt_pts, fine) = (&prepared.src, &prepared.tgt, &matches.fine);
        let scale = prepared.scale as f64;
        let information = match o.support {
            Some(_) => information_matrix(src_pts, tgt_pts, &o.transform, self.refinement_distance(), scale),
            None => Matrix6::zeros(),
        };
        let correspondences = self.return_correspondences.then(|| {
            (0..fine.len())
                .map(|i| Correspondence {
                    src: index(prepared.src_idx[fine.src[i]]),
                    tgt: index(prepared.tgt_idx[fine.tgt[i]]),
                    confidence: fine.conf[i],
                })
                .collect()
        });
        // The geometric correspondences ran beside the network (or in step 1, when nothing started them).
        let pyramid = prepared.prepare_us + prepared.pyramid_us;
        let total = pyramid + matches.timings.network().max(prepared.features_us()) + pose_us;
        let timings = StageTimings { pyramid, ransac: pose_us, total, ..matches.timings };
        let support = o.support.unwrap_or(Support {
            inliers: 0,
            inlier_fraction: 0.0,
            clique: None,
            overlap: 0.0,
            geometric_agrees: None,
        });
        Registration {
            transform: prepared.to_input_units(&o.transform),
            inliers: support.inliers,
            inlier_fraction: support.inlier_fraction,
            inlier_rmse: o.inlier_rmse / scale,
            refinement: o.refinement,
            num_correspondences: fine.len(),
            geometric_matches: prepared.geometric().len(),
            correspondences,
            points_used: [src_pts.len(), tgt_pts.len()],
            support,
            verdict: o.verdict,
            information,
            dropped: prepared.dropped,
            pose_source: o.pose_source,
            timings,
        }
    }
}

impl RegistrarSettings {
    /// The distance within which a point pair counts as overlapping: ICP's, else the estimator's, else the
    /// voxel.
    fn refinement_distance(&self) -> f64 {
        self.icp
            .as_ref()
            .map(|s| s.max_correspondence_distance as f64)
            .or(self.estimator.inlier_distance())
            .unwrap_or(self.voxel_size as f64)
    }

    /// The estimator's pose on one set. (The clique estimator's alternatives are not candidates: on the pairs
    /// measured they added no registration the best poses missed, and wrong ones won more often.)
    fn estimate(&self, set: &MatchSet) -> Result<Estimate, RegistrationError> {
        match &self.estimator {
            PoseEstimator::Ransac(r) => ransac(&set.src, &set.tgt, &RansacSettings { seed: self.seed, ..r.clone() })
                .map(|res| Estimate { transform: res.transform, inlier_rmse: res.inlier_rmse, clique: None }),
            PoseEstimator::Clique(c) => clique_pose(&set.src, &set.tgt, c).map(|res| Estimate {
                transform: res.transform,
                inlier_rmse: res.inlier_rmse,
                clique: Some(res.clique),
            }),
            PoseEstimator::Kabsch => kabsch(&set.src, &set.tgt, Some(&set.weight)).map(|transform| Estimate {
                transform,
                inlier_rmse: 0.0,
                clique: None,
            }),
        }
    }
}

/// Correspondences within `distance` of each other under `t`.
fn count_within(src: &[[f32; 3]], tgt: &[[f32; 3]], t: &Isometry3<f64>, distance: f64) -> usize {
    let p = |v: &[f32; 3]| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
    src.iter().zip(tgt).filter(|(s, q)| (t * p(s) - p(q)).norm() <= distance).count()
}

/// Sum over the source points with a target point within `distance` under `transform` (prepared units) of
/// G^T G, G = [-[q]x | I] at that target point q, taken in the input's units (divided by `scale`).
pub fn information_matrix(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    transform: &Isometry3<f64>,
    distance: f64,
    scale: f64,
) -> Matrix6<f64> {
    let mut info = Matrix6::zeros();
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(tgt) else { return info };
    let (r2, moved) = ((distance * distance) as f32, point_map(transform));
    for p in src {
        let nn = tree.query(&moved(*p)).nearest_one::<SquaredEuclidean<f32>>().execute();
        if nn.distance > r2 {
            continue;
        }
        let q = tgt[nn.item as usize].map(|v| v as f64 / scale);
        // Rows of G for the x, y and z residuals.
        for g in [
            Vector6::new(0.0, q[2], -q[1], 1.0, 0.0, 0.0),
            Vector6::new(-q[2], 0.0, q[0], 0.0, 1.0, 0.0),
            Vector6::new(q[1], -q[0], 0.0, 0.0, 0.0, 1.0),
        ] {
            info += g * g.transpose();
        }
    }
    info
}

/// A point index in the response's width (clouds are far below 2^32 points: the service's limits).
fn index(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two points on a unit square's diagonal, each its own target: rows of G at q = (1, 0, 0) and (0, 1, 0).
    #[test]
    fn information_matrix_of_two_points_by_hand() {
        let pts = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let info = information_matrix(&pts, &pts, &Isometry3::identity(), 0.1, 1.0);
        // Rotation block: sum of |q|^2 I - q q^T = diag(1, 1, 2); translation block: 2 I; coupling: [q]x terms.
        let want = Matrix6::from_row_slice(&[
            1.0, 0.0, 0.0, 0.0, 0.0, 1.0, //
            0.0, 1.0, 0.0, 0.0, 0.0, -1.0, //
            0.0, 0.0, 2.0, -1.0, 1.0, 0.0, //
            0.0, 0.0, -1.0, 2.0, 0.0, 0.0, //
            0.0, 0.0, 1.0, 0.0, 2.0, 0.0, //
            1.0, -1.0, 0.0, 0.0, 0.0, 2.0,
        ]);
        assert_eq!(info, want);
        // A scale divides the target coordinates: the rotation block by scale^2, the coupling by scale.
        let half = information_matrix(&pts, &pts, &Isometry3::identity(), 0.1, 2.0);
        assert_eq!((half[(2, 2)], half[(2, 3)], half[(3, 3)]), (0.5, -0.5, 2.0));
        // Nothing within the distance: zero.
        let far = information_matrix(&pts, &[[5.0, 5.0, 5.0]], &Isometry3::identity(), 0.1, 1.0);
        assert_eq!(far, Matrix6::zeros());
    }
}
