//! The adaptive correspondence threshold (KISS-ICP, Sec. III-C). After each step the correction ICP made to
//! the constant-velocity prediction, `dT = T_pred^-1 T_icp` with rotation angle `theta` and translation `t`,
//! bounds how far a point at the sensor's range `r_max` moved against the prediction:
//!
//! `delta = 2 r_max sin(theta / 2) + |t|`
//!
//! Corrections larger than the minimum motion are kept, and the threshold of the next step is
//! `tau = 3 sigma` with `sigma = sqrt(sum delta_j^2 / M)` over the M kept ones. The initial threshold counts
//! as the first of them (as in the authors' implementation), so that `sigma` shrinks from it as the motion
//! model proves itself rather than collapsing to the first correction.

use nalgebra::Isometry3;

/// Running estimate of the motion model's deviation.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaptiveThreshold {
    min_motion: f64,
    max_range: f64,
    sum_of_squares: f64,
    samples: usize,
}

impl AdaptiveThreshold {
    /// A threshold that starts at `initial` (metres) and learns from corrections above `min_motion`.
    pub fn new(initial: f64, min_motion: f64, max_range: f64) -> Self {
        Self { min_motion, max_range, sum_of_squares: initial * initial, samples: 1 }
    }

    /// `sigma`: the deviation estimate (metres).
    pub fn sigma(&self) -> f64 {
        (self.sum_of_squares / self.samples as f64).sqrt()
    }

    /// The bound `delta` a correction puts on the motion of a point at the sensor's range.
    pub fn deviation(&self, correction: &Isometry3<f64>) -> f64 {
        let theta = correction.rotation.angle();
        2.0 * self.max_range * (theta / 2.0).sin() + correction.translation.vector.norm()
    }

    /// Learns from one step's correction.
    pub fn update(&mut self, correction: &Isometry3<f64>) {
        let delta = self.deviation(correction);
        if delta > self.min_motion {
            self.sum_of_squares += delta * delta;
            self.samples += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn sigma_is_the_rms_of_the_kept_deviations() {
        let mut t = AdaptiveThreshold::new(2.0, 0.1, 100.0);
        assert_eq!(t.sigma(), 2.0);
        t.update(&Isometry3::translation(0.05, 0.0, 0.0));
        assert_eq!(t.sigma(), 2.0, "below the minimum motion: not kept");
        t.update(&Isometry3::translation(0.3, 0.0, 0.0));
        t.update(&Isometry3::translation(0.0, 0.4, 0.0));
        assert!((t.sigma() - ((4.0 + 0.09 + 0.16) / 3.0f64).sqrt()).abs() < 1e-12, "the initial threshold and the two");
    }

    #[test]
    fn a_rotation_moves_far_points_by_its_chord() {
        let t = AdaptiveThreshold::new(2.0, 0.1, 50.0);
        let turn =
            Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_scaled_axis(Vector3::z() * 0.01));
        let chord = 2.0 * 50.0 * (0.005f64).sin();
        assert!((t.deviation(&turn) - chord).abs() < 1e-12);
    }
}
