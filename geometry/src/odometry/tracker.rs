//! The tracker: one scan at a time, prepare, predict, align, check, integrate (KISS-ICP, Sec. III). The
//! prediction is the constant-velocity model `T_pred = T_(t-1) (T_(t-2)^-1 T_(t-1))` (Sec. III-A); a step
//! whose alignment fails the [`LostRule`] is not integrated: the caller registers the scan from no prior
//! and hands the pose back ([`Tracker::recover`]), or keeps the prediction ([`Tracker::coast`]).

use super::icp::{Alignment, IcpStop, align};
use super::local_map::LocalMap;
use super::preprocess::{PreparedScan, preprocess};
use super::threshold::AdaptiveThreshold;
use nalgebra::Isometry3;
use std::collections::VecDeque;
use std::time::Instant;

/// Tracked steps the [`LostRule`]'s relative bounds look back on.
pub const RECENT: usize = 10;
/// Tracked steps needed before the relative bounds apply.
const RECENT_MIN: usize = 3;

/// When a step's alignment is not trusted. Beside absolute bounds, a step is judged against the sequence's
/// own recent steps (the median of the last [`RECENT`] tracked ones): a scan that jumped ahead of the
/// motion model often still finds a fit along a street or a corridor, but one that leaves more of the scan
/// unpaired and its pairs farther apart than the steps before it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LostRule {
    /// Least fraction of the registration points with a map point within the threshold at the aligned pose.
    pub min_overlap: f64,
    /// Least overlap as a fraction of the recent steps' median.
    pub min_overlap_of_recent: f64,
    /// Largest RMS distance of those pairs, as a fraction of the threshold.
    pub max_rms_of_threshold: f64,
    /// Largest RMS distance as a multiple of the recent steps' median.
    pub max_rms_of_recent: f64,
    /// Longest time between two scans (seconds) over which the motion model is trusted.
    pub max_gap_s: f64,
}

/// The tracker's settings. [`TrackerConfig::for_range`] gives KISS-ICP's defaults for a sensor's range.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerConfig {
    /// Points farther from the sensor are dropped (metres); also the map's radius.
    pub max_range: f32,
    /// Points nearer the sensor are dropped (metres).
    pub min_range: f32,
    /// The map's voxel edge `v` (metres).
    pub voxel: f32,
    /// Points a map voxel holds.
    pub max_points_per_voxel: usize,
    /// The threshold before any correction is learned, and after a restart (metres).
    pub initial_threshold: f64,
    /// Corrections smaller than this teach the threshold nothing (metres).
    pub min_motion: f64,
    /// When ICP stops.
    pub stop: IcpStop,
    /// When a step is lost.
    pub lost: LostRule,
}

impl TrackerConfig {
    /// KISS-ICP's defaults scaled to a sensor of range `max_range`: a voxel of `max_range / 100`, an initial
    /// threshold of two voxels, a minimum motion of a tenth of one, 20 points a voxel.
    pub fn for_range(max_range: f32) -> Self {
        let voxel = max_range / 100.0;
        Self {
            max_range,
            min_range: 0.0,
            voxel,
            max_points_per_voxel: 20,
            initial_threshold: 2.0 * voxel as f64,
            min_motion: 0.1 * voxel as f64,
            stop: IcpStop { max_iterations: 500, convergence: 1e-4 },
            lost: LostRule {
                min_overlap: 0.5,
                min_overlap_of_recent: 0.9,
                max_rms_of_threshold: 0.5,
                max_rms_of_recent: 1.6,
                max_gap_s: 0.5,
            },
        }
    }
}

/// Why a step was not trusted.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Lost {
    /// ICP ran out of iterations.
    #[error("ICP did not converge in {0} iterations")]
    NotConverged(usize),
    /// Too few points found the map.
    #[error("overlap {overlap:.2} with the map, below {min:.2}")]
    LowOverlap { overlap: f64, min: f64 },
    /// Fewer points found the map than in the recent steps.
    #[error("overlap {overlap:.2} with the map, below {min:.2} ({of_recent:.2} of the recent steps' {recent:.2})")]
    OverlapDrop { overlap: f64, min: f64, of_recent: f64, recent: f64 },
    /// The pairs are farther apart than in the recent steps.
    #[error("residual {rms:.3} m, above {max:.3} m ({of_recent:.1} times the recent steps' {recent:.3} m)")]
    ResidualJump { rms: f64, max: f64, of_recent: f64, recent: f64 },
    /// The pairs are too far apart.
    #[error("residual {rms:.3} m, above {max:.3} m")]
    HighResidual { rms: f64, max: f64 },
    /// Too long since the last scan for the motion model.
    #[error("{gap_s:.2} s since the last scan, above {max_s:.2} s")]
    TimeGap { gap_s: f64, max_s: f64 },
    /// The scan has no point left to align.
    #[error("no point within the range bounds")]
    Empty,
}

/// Time each stage took, microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub voxelise_us: u64,
    pub predict_us: u64,
    pub icp_us: u64,
    pub map_us: u64,
}

/// One scan's step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The scan's index in the sequence.
    pub index: usize,
    /// The aligned pose (sensor into world), or the prediction when lost.
    pub pose: Isometry3<f64>,
    /// `Err` when the alignment is not trusted.
    pub verdict: Result<(), Lost>,
    /// ICP's result (none for the first scan, a time gap or an empty scan).
    pub alignment: Option<Alignment>,
    /// Fraction of the registration points paired with the map.
    pub overlap: f64,
    /// The correspondence threshold used (metres).
    pub threshold: f64,
    /// Points aligned.
    pub source_points: usize,
    pub times: StageTimes,
}

/// A lost scan, its prediction, and ICP's pose and `(overlap, rms)` where ICP ran.
#[derive(Debug, Clone)]
struct Pending {
    scan: PreparedScan,
    prediction: Isometry3<f64>,
    aligned: Option<(Isometry3<f64>, (f64, f64))>,
}

/// Scan-to-map tracking of one sequence.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    map: LocalMap,
    threshold: AdaptiveThreshold,
    poses: Vec<Isometry3<f64>>,
    last_time: Option<f64>,
    /// The motion model is unknown: after the first scan and a restart, predict no motion.
    fresh: bool,
    /// A lost scan waiting for [`Tracker::recover`] or [`Tracker::coast`].
    pending: Option<Pending>,
    /// `(overlap, rms)` of the last tracked steps, newest last.
    recent: VecDeque<(f64, f64)>,
}

impl Tracker {
    /// A tracker with an empty map.
    pub fn new(config: TrackerConfig) -> Self {
        let threshold = AdaptiveThreshold::new(config.initial_threshold, config.min_motion, config.max_range as f64);
        let map = LocalMap::new(config.voxel, config.max_points_per_voxel);
        Self {
            config,
            map,
            threshold,
            poses: Vec::new(),
            last_time: None,
            fresh: true,
            pending: None,
            recent: VecDeque::with_capacity(RECENT),
        }
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// The pose of every scan integrated so far (sensor into world; the first scan is the world).
    pub fn poses(&self) -> &[Isometry3<f64>] {
        &self.poses
    }

    /// The local map.
    pub fn map(&self) -> &LocalMap {
        &self.map
    }

    /// Tracks the next scan (sensor frame), taken at `time_s` when known. A lost scan left pending by the
    /// previous step is first given its prediction ([`Tracker::coast`]).
    pub fn track(&mut self, points: &[[f32; 3]], time_s: Option<f64>) -> Step {
        self.coast();
        let index = self.poses.len();
        let start = Instant::now();
        let scan = preprocess(points, self.config.min_range, self.config.max_range, self.config.voxel);
        let voxelise_us = micros(start);
        let start = Instant::now();
        let prediction = self.predict();
        let gap = match (time_s, self.last_time) {
            (Some(t), Some(last)) => Some(t - last),
            _ => None,
        };
        if time_s.is_some() {
            self.last_time = time_s;
        }
        let predict_us = micros(start);
        let mut step = Step {
            index,
            pose: prediction,
            verdict: Ok(()),
            alignment: None,
            overlap: 0.0,
            threshold: self.tau(),
            source_points: scan.source.len(),
            times: StageTimes { voxelise_us, predict_us, ..StageTimes::default() },
        };
        if self.map.is_empty() {
            step.overlap = 1.0;
            self.integrate(&scan, prediction, &mut step.times);
            return step;
        }
        if scan.source.is_empty() {
            step.verdict = Err(Lost::Empty);
        } else if let Some(gap_s) = gap.filter(|g| *g > self.config.lost.max_gap_s) {
            step.verdict = Err(Lost::TimeGap { gap_s, max_s: self.config.lost.max_gap_s });
        } else {
            let start = Instant::now();
            let tau = step.threshold;
            let a = align(&scan.source, &self.map, &prediction, tau, tau / 3.0, self.config.stop);
            step.times.icp_us = micros(start);
            step.overlap = a.pairs as f64 / scan.source.len() as f64;
            step.verdict = self.judge(&a, step.overlap, tau);
            step.pose = a.pose;
            step.alignment = Some(a);
        }
        match step.verdict {
            Ok(()) => {
                self.threshold.update(&(prediction.inverse() * step.pose));
                if let Some(a) = &step.alignment {
                    self.remember((step.overlap, a.rms));
                }
                self.integrate(&scan, step.pose, &mut step.times);
            }
            Err(_) => {
                step.pose = prediction;
                let aligned = step.alignment.as_ref().map(|a| (a.pose, (step.overlap, a.rms)));
                self.pending = Some(Pending { scan, prediction, aligned });
            }
        }
        step
    }

    /// The pose of the lost scan found by other means (a full registration): the scan is integrated at
    /// `pose`, and the motion model starts afresh from it. Where ICP had found the same pose (within a
    /// quarter voxel and a degree) the alarm was false: the scene, not the motion, changed the fit, and its
    /// overlap and residual join the recent steps that later ones are judged against.
    pub fn recover(&mut self, pose: Isometry3<f64>) {
        if let Some(Pending { scan, aligned, .. }) = self.pending.take() {
            if let Some((icp, fit)) = aligned {
                let d = icp.inverse() * pose;
                if d.translation.vector.norm() < self.config.voxel as f64 / 4.0 && d.rotation.angle().to_degrees() < 1.0
                {
                    self.remember(fit);
                }
            }
            self.integrate(&scan, pose, &mut StageTimes::default());
            self.fresh = true;
        }
    }

    fn remember(&mut self, fit: (f64, f64)) {
        if self.recent.len() == RECENT {
            self.recent.pop_front();
        }
        self.recent.push_back(fit);
    }

    /// Keeps the prediction as the lost scan's pose, without adding the scan to the map.
    pub fn coast(&mut self) {
        if let Some(Pending { prediction, .. }) = self.pending.take() {
            self.poses.push(prediction);
        }
    }

    /// The threshold `tau = 3 sigma`.
    fn tau(&self) -> f64 {
        3.0 * self.threshold.sigma()
    }

    fn predict(&self) -> Isometry3<f64> {
        match (self.poses.len(), self.fresh) {
            (0, _) => Isometry3::identity(),
            (n, true) => self.poses[n - 1],
            (n, false) => {
                let (a, b) = (self.poses[n - 2], self.poses[n - 1]);
                // The extrapolation doubles the rounding of the rotation's norm every step: renormalised,
                // or the poses would scale the scans within a few dozen steps.
                let mut p = b * (a.inverse() * b);
                p.rotation.renormalize();
                p
            }
        }
    }

    fn judge(&self, a: &Alignment, overlap: f64, tau: f64) -> Result<(), Lost> {
        let rule = &self.config.lost;
        if !a.converged {
            return Err(Lost::NotConverged(a.iterations));
        }
        if overlap < rule.min_overlap {
            return Err(Lost::LowOverlap { overlap, min: rule.min_overlap });
        }
        let max = rule.max_rms_of_threshold * tau;
        if a.rms > max {
            return Err(Lost::HighResidual { rms: a.rms, max });
        }
        if self.recent.len() < RECENT_MIN {
            return Ok(());
        }
        let median = |f: fn(&(f64, f64)) -> f64| {
            let mut v: Vec<f64> = self.recent.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (recent_overlap, recent_rms) = (median(|r| r.0), median(|r| r.1));
        let min = rule.min_overlap_of_recent * recent_overlap;
        if overlap < min {
            let of_recent = rule.min_overlap_of_recent;
            return Err(Lost::OverlapDrop { overlap, min, of_recent, recent: recent_overlap });
        }
        let max = rule.max_rms_of_recent * recent_rms;
        if a.rms > max {
            return Err(Lost::ResidualJump { rms: a.rms, max, of_recent: rule.max_rms_of_recent, recent: recent_rms });
        }
        Ok(())
    }

    fn integrate(&mut self, scan: &PreparedScan, pose: Isometry3<f64>, times: &mut StageTimes) {
        let start = Instant::now();
        let moved = crate::cloud::se3::apply_all(&pose, &scan.frame);
        self.map.add(&moved);
        let t = pose.translation.vector;
        self.map.remove_far([t.x as f32, t.y as f32, t.z as f32], self.config.max_range);
        // The motion model is known once a second pose follows the first (a restart sets it fresh again).
        self.fresh = self.poses.is_empty();
        self.poses.push(pose);
        times.map_us = micros(start);
    }
}

fn micros(start: Instant) -> u64 {
    start.elapsed().as_micros() as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::apply_all;
    use nalgebra::Vector3;
    use rand::{RngExt, SeedableRng};

    /// A 10 x 8 x 3 m room with two boxes in it, sampled at random, the sensor at its centre.
    fn room() -> Vec<[f32; 3]> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut u = |a: f32, b: f32| rng.random_range(a..b);
        (0..20_000)
            .map(|i| match i % 7 {
                0 => [u(-5.0, 5.0), u(-4.0, 4.0), -1.5],
                1 => [u(-5.0, 5.0), u(-4.0, 4.0), 1.5],
                2 => [-5.0, u(-4.0, 4.0), u(-1.5, 1.5)],
                3 => [5.0, u(-4.0, 4.0), u(-1.5, 1.5)],
                4 => [u(-5.0, 5.0), -4.0, u(-1.5, 1.5)],
                5 => [2.0, u(1.0, 2.0), u(-1.5, 0.0)],
                _ => [u(-3.0, -2.0), -2.0, u(-1.5, -0.5)],
            })
            .collect()
    }

    /// The room seen from a sensor at `pose`.
    fn seen_from(pose: &Isometry3<f64>) -> Vec<[f32; 3]> {
        apply_all(&pose.inverse(), &room())
    }

    fn moved(k: f64) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(0.05 * k, 0.02 * k, 0.0), Vector3::z() * (0.01 * k))
    }

    #[test]
    fn the_first_scan_is_the_world_and_the_next_ones_are_tracked() {
        let mut tracker = Tracker::new(TrackerConfig::for_range(10.0));
        let first = tracker.track(&seen_from(&Isometry3::identity()), None);
        assert_eq!((first.verdict, first.pose), (Ok(()), Isometry3::identity()));
        for k in 1..4 {
            let step = tracker.track(&seen_from(&moved(k as f64)), None);
            assert_eq!(step.verdict, Ok(()), "step {k}: {step:?}");
            let error = step.pose.inverse() * moved(k as f64);
            assert!(error.translation.vector.norm() < 0.01 && error.rotation.angle() < 0.002, "step {k}: {error}");
        }
        assert_eq!(tracker.poses().len(), 4);
    }

    #[test]
    fn a_time_gap_loses_the_step_and_the_pose_found_otherwise_is_integrated() {
        let mut tracker = Tracker::new(TrackerConfig::for_range(10.0));
        tracker.track(&seen_from(&Isometry3::identity()), Some(0.0));
        let map_before = tracker.map().len();
        let step = tracker.track(&seen_from(&moved(1.0)), Some(2.0));
        assert!(matches!(step.verdict, Err(Lost::TimeGap { .. })), "{:?}", step.verdict);
        assert_eq!((tracker.poses().len(), tracker.map().len()), (1, map_before), "nothing integrated yet");
        tracker.recover(moved(1.0));
        assert_eq!(tracker.poses(), &[Isometry3::identity(), moved(1.0)]);
        assert!(tracker.map().len() > map_before);
        // Tracking resumes from the recovered pose (the motion model fresh).
        let step = tracker.track(&seen_from(&moved(2.0)), Some(2.1));
        assert_eq!(step.verdict, Ok(()));
    }

    #[test]
    fn a_scan_of_elsewhere_is_lost_and_coasting_keeps_the_prediction() {
        let mut tracker = Tracker::new(TrackerConfig::for_range(10.0));
        for k in 0..5 {
            assert_eq!(tracker.track(&seen_from(&moved(k as f64)), None).verdict, Ok(()));
        }
        let map_before = tracker.map().len();
        // The sensor turned half round: whatever ICP fits near the prediction is far worse than the steps
        // before.
        let turned = Isometry3::new(Vector3::new(0.25, 0.1, 0.0), Vector3::z() * 3.0);
        let step = tracker.track(&seen_from(&turned), None);
        assert!(step.verdict.is_err(), "{step:?}");
        assert_eq!(tracker.map().len(), map_before, "a lost scan stays out of the map");
        // The next scan coasts the lost one on its prediction first.
        tracker.track(&seen_from(&moved(6.0)), None);
        assert_eq!(tracker.poses().len(), 7);
        assert!((tracker.poses()[5].translation.vector - moved(5.0).translation.vector).norm() < 0.02);
    }
}
