//! Stage 3, on the CPU after the device: N correspondences sampled by c_global, RANSAC (or Kabsch/SVD on
//! all of them), optional point-to-plane ICP, and the verdict of the confidence rule. A pair whose
//! correspondences admit no pose comes back not confident, with the identity and the reason.

use super::error::RegistrarError;
use super::prepare::PreparedPair;
use super::result::{Correspondence, Refinement, Registration, Timings};
use super::settings::RegistrarSettings;
use super::verdict::{Doubt, Support, Verdict};
use crate::pipeline::{MatchOutput, StageTimings};
use cofinet::registration::{RansacSettings, icp, kabsch, ransac, weighted_sample_without_replacement};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix4, Matrix6, Point3, Vector6};
use std::time::Instant;

/// RANSAC's (or Kabsch's) pose on the sampled correspondences, prepared units.
struct Estimate {
    transform: Matrix4<f64>,
    inliers: usize,
    inlier_rmse: f64,
}

impl RegistrarSettings {
    /// The CPU part after the device: confidence-weighted sampling of N correspondences, the pose and its
    /// verdict. Errors only for failures that are not about the pair (invalid settings, non-finite values).
    pub fn estimate_pose(&self, prepared: &PreparedPair, matches: &MatchOutput) -> Result<Registration, RegistrarError> {
        let (src_pts, tgt_pts) = (&prepared.src, &prepared.tgt);
        let t = Instant::now();
        let fine = &matches.fine;
        // Step 1: N correspondences by c_global, then the robust pose.
        let pick = weighted_sample_without_replacement(&fine.conf, self.samples, self.seed);
        let cs: Vec<[f32; 3]> = pick.iter().map(|&i| src_pts[fine.src[i]]).collect();
        let ct: Vec<[f32; 3]> = pick.iter().map(|&i| tgt_pts[fine.tgt[i]]).collect();
        let estimate = match &self.ransac {
            Some(r) => ransac(&cs, &ct, &RansacSettings { seed: self.seed, ..r.clone() }).map(|res| Estimate { transform: res.transform, inliers: res.inlier_count, inlier_rmse: res.inlier_rmse }),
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
        let (transform, refinement, verdict, inliers, inlier_rmse) = match estimate {
            Ok(e) => {
                let refined = self.icp.as_ref().and_then(|s| icp(src_pts, tgt_pts, &e.transform, s).ok());
                let scale = prepared.scale as f64;
                let refinement = refined.as_ref().map(|r| Refinement { inliers: r.inliers, fitness: r.fitness, inlier_rmse: r.inlier_rmse / scale, iterations: r.iterations });
                let transform = refined.map_or(e.transform, |r| r.transform);
                let fraction = if cs.is_empty() { 0.0 } else { e.inliers as f64 / cs.len() as f64 };
                let support = Support { inliers: e.inliers, inlier_fraction: fraction, icp_fitness: refinement.map(|r| r.fitness) };
                (transform, refinement, self.confidence.judge(&support), e.inliers, e.inlier_rmse)
            }
            Err(Ok(doubt)) => (Matrix4::identity(), None, Verdict::NotConfident(doubt), 0, 0.0),
            Err(Err(e)) => return Err(RegistrarError::Pose(e)),
        };
        // Step 3: the information matrix of the pose, within the refinement distance (ICP's, else RANSAC's).
        let distance = self.icp.as_ref().map(|s| s.max_correspondence_distance as f64).or(self.ransac.as_ref().map(|r| r.max_correspondence_distance)).unwrap_or(self.voxel_size as f64);
        let information = if verdict.doubt().is_some_and(|d| !d.has_pose()) { Matrix6::zeros() } else { information_matrix(src_pts, tgt_pts, &transform, distance, prepared.scale as f64) };
        let pose_us = t.elapsed().as_micros() as u64;
        // Step 4: back to the input's units (object and LiDAR scans were scaled), indices into the clouds as given.
        let (transform, inlier_rmse) = (prepared.to_input_units(&transform), inlier_rmse / prepared.scale as f64);
        let correspondences = self.return_correspondences.then(|| {
            (0..fine.len()).map(|i| Correspondence { src: prepared.src_idx[fine.src[i]], tgt: prepared.tgt_idx[fine.tgt[i]], confidence: fine.conf[i] }).collect()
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
            timings: Timings { prepare_us: prepared.prepare_us, network, pose_us, total_us },
        })
    }
}

/// Sum over the source points with a target point within `distance` under `transform` (prepared units) of
/// G^T G, G = [-[q]x | I] at that target point q, taken in the input's units (divided by `scale`).
pub fn information_matrix(src: &[[f32; 3]], tgt: &[[f32; 3]], transform: &Matrix4<f64>, distance: f64, scale: f64) -> Matrix6<f64> {
    let mut info = Matrix6::zeros();
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(tgt) else { return info };
    let r2 = (distance * distance) as f32;
    for p in src {
        let moved = transform.transform_point(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
        let nn = tree.query(&[moved.x as f32, moved.y as f32, moved.z as f32]).nearest_one::<SquaredEuclidean<f32>>().execute();
        if nn.distance > r2 {
            continue;
        }
        let q = tgt[nn.item as usize].map(|v| v as f64 / scale);
        // Rows of G for the x, y and z residuals.
        for g in [Vector6::new(0.0, q[2], -q[1], 1.0, 0.0, 0.0), Vector6::new(-q[2], 0.0, q[0], 0.0, 1.0, 0.0), Vector6::new(q[1], -q[0], 0.0, 0.0, 0.0, 1.0)] {
            info += g * g.transpose();
        }
    }
    info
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

/// Sum of the device-side stages.
fn network_us(t: &StageTimings) -> u64 {
    t.upload_us + t.encoder_us + t.coarse_us + t.selection_us + t.decoder_us + t.patches_us + t.fine_us + t.extraction_us
}
