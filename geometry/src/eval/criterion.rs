//! When a pose counts as registered, by kind of data: the 3DMatch protocol's RMSE for indoor fragments, the
//! KITTI protocol's rotation and translation errors for LiDAR, and tight errors for small object scans.

use super::metrics::{rmse_on_points, rre_deg, rte};
use nalgebra::Isometry3;

/// A kind of pair, as `pairs.json` names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum PairKind {
    /// `indoor-rgbd` (and anything unnamed): RMSE of the source under the estimate against the truth < 0.2 m.
    Indoor,
    /// `object-scan`: RRE < 15 deg and RTE < 2 cm (a 15 cm object).
    Object,
    /// `outdoor-lidar`: RRE < 5 deg and RTE < 2 m.
    Lidar,
}

impl PairKind {
    /// The kind of a `pairs.json` `kind` field.
    pub fn from_name(kind: &str) -> Self {
        match kind {
            "object-scan" => Self::Object,
            "outdoor-lidar" => Self::Lidar,
            _ => Self::Indoor,
        }
    }

    /// The `pairs.json` spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Indoor => "indoor-rgbd",
            Self::Object => "object-scan",
            Self::Lidar => "outdoor-lidar",
        }
    }

    /// The criterion in words.
    pub fn criterion(self) -> &'static str {
        match self {
            Self::Indoor => "RMSE < 0.2 m",
            Self::Object => "RRE < 15 deg, RTE < 0.02 m",
            Self::Lidar => "RRE < 5 deg, RTE < 2 m",
        }
    }

    /// Whether `est` registers `src` (at most 10,000 of its points are used for the RMSE).
    pub fn registered(self, src: &[[f32; 3]], est: &Isometry3<f64>, gt: &Isometry3<f64>) -> bool {
        let (rre, rte) = (rre_deg(est, gt), rte(est, gt));
        match self {
            Self::Object => rre < 15.0 && rte < 0.02,
            Self::Lidar => rre < 5.0 && rte < 2.0,
            Self::Indoor => {
                let step = (src.len() / 10_000).max(1);
                let sub: Vec<[f32; 3]> = src.iter().step_by(step).copied().collect();
                rmse_on_points(est, gt, &sub) < 0.2
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::{from_axis_angle, from_rotation_translation};
    use nalgebra::Vector3;

    #[test]
    fn criteria_by_kind() {
        let src: Vec<[f32; 3]> = (0..100).map(|i| [i as f32 * 0.05, 1.0, 0.0]).collect();
        let gt = Isometry3::identity();
        let off = |deg: f64, t: f64| {
            from_rotation_translation(&from_axis_angle(&Vector3::z(), deg.to_radians()), &Vector3::new(t, 0.0, 0.0))
        };
        assert!(PairKind::Indoor.registered(&src, &off(0.0, 0.15), &gt));
        assert!(!PairKind::Indoor.registered(&src, &off(0.0, 0.25), &gt));
        assert!(PairKind::Object.registered(&src, &off(10.0, 0.01), &gt));
        assert!(!PairKind::Object.registered(&src, &off(10.0, 0.03), &gt));
        assert!(PairKind::Lidar.registered(&src, &off(4.0, 1.5), &gt));
        assert!(!PairKind::Lidar.registered(&src, &off(6.0, 0.0), &gt));
        assert_eq!(PairKind::from_name("object-scan").name(), "object-scan");
        assert_eq!(PairKind::from_name(""), PairKind::Indoor);
    }
}
