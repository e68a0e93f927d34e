//! Stage 3, on the CPU after the device: N correspondences sampled by c_global, RANSAC (or Kabsch/SVD on
//! all of them), optional point-to-plane ICP, and the verdict of the confidence rule. A pair whose
//! correspondences admit no pose comes back not confident, with the identity and the reason.

use super::error::RegistrarError;
use super::prepare::PreparedPair;
use super::result::{Correspondence, PoseSource, Refinement, Registration, Timings};
use super::settings::RegistrarSettings;
use super::verdict::{Doubt, Support, Verdict};
use crate::pipeline::{MatchOutput, StageTimings};
use cofinet::registration::{IcpResult, RansacSettings, icp, kabsch, ransac, weighted_sample_without_replacement};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix4, Matrix6, Point3, Vector6};
use std::time::Instant;

/// RANSAC's (or Kabsch's) pose on the sampled correspondences, prepared units.
struct Estimate {
    transform: Matrix4<f64>,
    inliers: usize,
    inlier_rmse: f64,
}

/// A pose that may be returned, with what supports it (prepared units).
struct Candidate {
    transform: Matrix4<f64>,
    refined: Option<IcpResult>,
    support: Support,
    /// RMS residual of the supporting correspondences.
    inlier_rmse: f64,
    source: PoseSource,
}

impl RegistrarSettings {
    /// The CPU part after the device: confidence-weighted sampling of N correspondences, the pose and its
    /// verdict. Errors only for failures that are not about the pair (invalid settings, non-finite values).
    pub fn estimate_pose(
        &self,
        prepared: &PreparedPair,
        matches: &MatchOutput,
    ) -> Result<Registration, RegistrarError> {
        let (src_pts, tgt_pts) = (&prepared.src, &prepared.tgt);
        let t = Instant::now();
        let fine = &matches.fine;
        // Step 1: N correspondences by c_global, then the robust pose.
        let pick = weighted_sample_without_replacement(&fine.conf, self.samples, self.seed);
        let cs: Vec<[f32; 3]> = pick.iter().map(|&i| src_pts[fine.src[i]]).collect();
        let ct: Vec<[f32; 3]> = pick.iter().map(|&i| tgt_pts[fine.tgt[i]]).collect();
        let estimate = match &self.ransac {
            Some(r) => ransac(&cs, &ct, &RansacSettings { seed: self.seed, ..r.clone() }).map(|res| Estimate {
                transform: res.transform,
                inliers: res.inlier_count,
                inlier_rmse: res.inlier_rmse,
            }),
            None => {
                let w: Vec<f32> = pick.iter().map(|&i| fine.conf[i]).collect();
                kabsch(&cs, &ct, Some(&w)).map(|transform| Estimate { transform, inliers: cs.len(), inlier_rmse: 0.0 })
            }
        };
        let estimate = match estimate {
            Ok(e) => Ok(e),
            Err(e) => Err(Doubt::from_estimator(&e).ok_or(e)),
        };
        // Step 2: ICP on the prepared clouds from the pose; one that cannot run leaves the pose unrefined.
        let fraction = |inliers: usize| if cs.is_empty() { 0.0 } else { inliers as f64 / cs.len() as f64 };
        let matcher = match estimate {
            Ok(e) => {
                let refined = self.icp.as_ref().and_then(|s| icp(src_pts, tgt_pts, &e.transform, s).ok());
                let support = Support {
                    inliers: e.inliers,
                    inlier_fraction: fraction(e.inliers),
                    icp_fitness: refined.as_ref().map(|r| r.fitness),
                };
                let transform = refined.as_ref().map_or(e.transform, |r| r.transform);
                Ok(Candidate { transform, refined, support, inlier_rmse: e.inlier_rmse, source: PoseSource::Matcher })
            }
            Err(Ok(doubt)) => Err(doubt),
            Err(Err(e)) => return Err(RegistrarError::Pose(e)),
        };
        // Step 3: with a guess, the guess refined by ICP competes with the matcher's pose on overlap.
        let distance = self.refinement_distance();
        let chosen = match (matcher, prepared.guess) {
            (m, None) => m,
            (m, Some(guess)) => {
                let g = self.refine_guess(src_pts, tgt_pts, &guess, &cs, &ct, fraction);
                // Both candidates scored against one tree of the target.
                let tree = ImmutableKdTree::<f32, 3>::new_from_slice(tgt_pts).ok();
                let score = |t: &Matrix4<f64>| tree.as_ref().map_or(0, |tree| overlap(src_pts, tree, t, distance));
                match m {
                    Ok(m) if score(&m.transform) >= score(&g.transform) => Ok(m),
                    _ => Ok(g),
                }
            }
        };
        let (transform, refinement, verdict, inliers, inlier_rmse, pose_source) = match chosen {
            Ok(c) => {
                let scale = prepared.scale as f64;
                let refinement = c.refined.as_ref().map(|r| Refinement {
                    inliers: r.inliers,
                    fitness: r.fitness,
                    inlier_rmse: r.inlier_rmse / scale,
                    iterations: r.iterations,
                });
                let verdict = self.confidence.judge(&c.support);
                (c.transform, refinement, verdict, c.support.inliers, c.inlier_rmse, c.source)
            }
            Err(doubt) => (Matrix4::identity(), None, Verdict::NotConfident(doubt), 0, 0.0, PoseSource::Matcher),
        };
        // Step 4: the information matrix of the pose, within the refinement distance.
        let information = if verdict.doubt().is_some_and(|d| !d.has_pose()) {
            Matrix6::zeros()
        } else {
            information_matrix(src_pts, tgt_pts, &transform, distance, prepared.scale as f64)
        };
        let pose_us = t.elapsed().as_micros() as u64;
        // Step 5: back to the input's units (object and LiDAR scans were scaled), indices into the clouds as given.
        let (transform, inlier_rmse) = (prepared.to_input_units(&transform), inlier_rmse / prepared.scale as f64);
        let correspondences = self.return_correspondences.then(|| {
            (0..fine.len())
                .map(|i| Correspondence {
                    src: prepared.src_idx[fine.src[i]],
                    tgt: prepared.tgt_idx[fine.tgt[i]],
                    confidence: fine.conf[i],
                })
                .collect()
        });
        let network = StageTimings { pyramid_us: prepared.pyramid_us, ..matches.timings };
        let total_us = prepared.prepare_us + prepared.pyramid_us + pose_us + network_us(&matches.timings);
        Ok(Registration {
            transform,
            inliers,
            fitness: if cs.is_empty() { 0.0 } else { inliers as f64 / cs.len() as f64 },
            inlier_rmse,
            refinement,
            num_correspondences: fine.len(),
            correspondences,
            points_used: [src_pts.len(), tgt_pts.len()],
            verdict,
            information,
            dropped: prepared.dropped,
            pose_source,
            timings: Timings { prepare_us: prepared.prepare_us, network, pose_us, total_us },
        })
    }
}

impl RegistrarSettings {
    /// The distance within which a point pair counts as overlapping: ICP's, else RANSAC's, else the voxel.
    fn refinement_distance(&self) -> f64 {
        self.icp
            .as_ref()
            .map(|s| s.max_correspondence_distance as f64)
            .or(self.ransac.as_ref().map(|r| r.max_correspondence_distance))
            .unwrap_or(self.voxel_size as f64)
    }

    /// The guess refined by ICP (the preset's, else the default at the voxel size), supported by the
    /// sampled correspondences it agrees with.
    fn refine_guess(
        &self,
        src: &[[f32; 3]],
        tgt: &[[f32; 3]],
        guess: &Matrix4<f64>,
        cs: &[[f32; 3]],
        ct: &[[f32; 3]],
        fraction: impl Fn(usize) -> f64,
    ) -> Candidate {
        let settings = self.icp.clone().unwrap_or_else(|| self.default_icp());
        let refined = icp(src, tgt, guess, &settings).ok();
        let transform = refined.as_ref().map_or(*guess, |r| r.transform);
        let within = self.ransac.as_ref().map_or(self.voxel_size as f64, |r| r.max_correspondence_distance);
        let residuals: Vec<f64> = cs
            .iter()
            .zip(ct)
            .map(|(s, t)| {
                let moved = transform.transform_point(&Point3::new(s[0] as f64, s[1] as f64, s[2] as f64));
                (moved - Point3::new(t[0] as f64, t[1] as f64, t[2] as f64)).norm()
            })
            .filter(|d| *d <= within)
            .collect();
        let inliers = residuals.len();
        let inlier_rmse = match inliers {
            0 => 0.0,
            n => (residuals.iter().map(|d| d * d).sum::<f64>() / n as f64).sqrt(),
        };
        let support =
            Support { inliers, inlier_fraction: fraction(inliers), icp_fitness: refined.as_ref().map(|r| r.fitness) };
        Candidate { transform, refined, support, inlier_rmse, source: PoseSource::Guess }
    }
}

/// Source points (prepared) with a target point within `distance` under `transform`.
fn overlap(src: &[[f32; 3]], tree: &ImmutableKdTree<f32, 3>, transform: &Matrix4<f64>, distance: f64) -> usize {
    let r2 = (distance * distance) as f32;
    src.iter()
        .filter(|p| {
            let m = transform.transform_point(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            let nn = tree.query(&[m.x as f32, m.y as f32, m.z as f32]).nearest_one::<SquaredEuclidean<f32>>().execute();
            nn.distance <= r2
        })
        .count()
}

/// Sum over the source points with a target point within `distance` under `transform` (prepared units) of
/// G^T G, G = [-[q]x | I] at that target point q, taken in the input's units (divided by `scale`).
pub fn information_matrix(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    transform: &Matrix4<f64>,
    distance: f64,
    scale: f64,
) -> Matrix6<f64> {
    let mut info = Matrix6::zeros();
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(tgt) else { return info };
    let r2 = (distance * distance) as f32;
    for p in src {
        let moved = transform.transform_point(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        let nn = tree
            .query(&[moved.x as f32, moved.y as f32, moved.z as f32])
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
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

/// Sum of the device-side stages.
fn network_us(t: &StageTimings) -> u64 {
    t.upload_us
        + t.encoder_us
        + t.coarse_us
        + t.selection_us
        + t.decoder_us
        + t.patches_us
        + t.fine_us
        + t.extraction_us
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two points on a unit square's diagonal, each its own target: rows of G at q = (1, 0, 0) and (0, 1, 0).
    #[test]
    fn information_matrix_of_two_points_by_hand() {
        let pts = [[1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let info = information_matrix(&pts, &pts, &Matrix4::identity(), 0.1, 1.0);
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
        let half = information_matrix(&pts, &pts, &Matrix4::identity(), 0.1, 2.0);
        assert_eq!((half[(2, 2)], half[(2, 3)], half[(3, 3)]), (0.5, -0.5, 2.0));
        // Nothing within the distance: zero.
        let far = information_matrix(&pts, &[[5.0, 5.0, 5.0]], &Matrix4::identity(), 0.1, 1.0);
        assert_eq!(far, Matrix6::zeros());
    }
}
