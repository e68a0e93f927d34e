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
use nalgebra::Matrix4;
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
        let pose_us = t.elapsed().as_micros() as u64;
        // Step 3: back to the input's units (object and LiDAR scans were scaled), indices into the clouds as given.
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
            timings: Timings { prepare_us: prepared.prepare_us, network, pose_us, total_us },
        })
    }
}

/// Sum of the device-side stages.
fn network_us(t: &StageTimings) -> u64 {
    t.upload_us + t.encoder_us + t.coarse_us + t.selection_us + t.decoder_us + t.patches_us + t.fine_us + t.extraction_us
}
