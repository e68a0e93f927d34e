//! Whether a registration can be trusted. A pair the matcher cannot register is an answer, not an error:
//! it comes back with a [`Verdict`] that says why, so a caller (a SLAM back-end gating loop closures) can
//! treat it as "not registered" and move on.

use cofinet::registration::RegistrationError;

/// When a pose counts as confident. Every check must hold; the numbers are calibrated on held-in pairs
/// (`cofinet calibrate`, see `weights/README.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfidenceRule {
    /// At least this many of the sampled correspondences agree with the pose (RANSAC inliers).
    pub min_inliers: usize,
    /// At least this fraction of the sampled correspondences agree with the pose.
    pub min_inlier_fraction: f64,
    /// When ICP refined the pose: at least this fraction of the prepared source points has a target
    /// point within the ICP distance (the overlap the pose implies).
    pub min_icp_fitness: f64,
}

impl ConfidenceRule {
    /// The rule of the `indoor_light` preset (the shipped weights, RANSAC then ICP within one voxel),
    /// chosen by `cofinet calibrate` at precision 0.95 on held-in pairs of the training sources: a pose
    /// refined by ICP must overlap (fitness 0.15) and have RANSAC support.
    pub const INDOOR_LIGHT: Self = Self { min_inliers: 20, min_inlier_fraction: 0.0, min_icp_fitness: 0.15 };
}

impl Default for ConfidenceRule {
    /// The rule of the reference presets (no ICP, so support by correspondences only); not calibrated.
    fn default() -> Self {
        Self { min_inliers: 20, min_inlier_fraction: 0.05, min_icp_fitness: 0.0 }
    }
}

/// The support a pose has, as the rule sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// RANSAC inliers among the sampled correspondences.
    pub inliers: usize,
    /// `inliers` / sampled correspondences.
    pub inlier_fraction: f64,
    /// ICP fitness, when ICP ran.
    pub icp_fitness: Option<f64>,
}

impl ConfidenceRule {
    /// The verdict on a pose with this support.
    pub fn judge(&self, s: &Support) -> Verdict {
        let icp_low = s.icp_fitness.is_some_and(|f| f < self.min_icp_fitness);
        if s.inliers < self.min_inliers || s.inlier_fraction < self.min_inlier_fraction || icp_low {
            Verdict::NotConfident(Doubt::WeakSupport { support: *s, rule: *self })
        } else {
            Verdict::Confident
        }
    }
}

/// Why a registration is not confident.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Doubt {
    /// Fewer correspondences than a pose needs; no pose (the transform is the identity).
    TooFewCorrespondences {
        /// Correspondences the matcher found.
        found: usize,
        /// Correspondences the estimator needs.
        required: usize,
    },
    /// RANSAC found no hypothesis that passed its checks; no pose (the transform is the identity).
    NoHypothesis,
    /// The correspondences are degenerate (collinear or coincident); no pose (the transform is the identity).
    Degenerate,
    /// A pose was estimated, but it fails the confidence rule.
    WeakSupport {
        /// What the pose has.
        support: Support,
        /// What the rule asks.
        rule: ConfidenceRule,
    },
}

impl Doubt {
    /// Whether a pose was estimated at all.
    pub fn has_pose(&self) -> bool {
        matches!(self, Doubt::WeakSupport { .. })
    }

    /// The doubt for an estimator failure that means "not registered", `None` for failures that are bugs
    /// or bad settings (reported as errors).
    pub fn from_estimator(e: &RegistrationError) -> Option<Self> {
        match *e {
            RegistrationError::TooFewCorrespondences { found, required } => {
                Some(Doubt::TooFewCorrespondences { found, required })
            }
            RegistrationError::NoValidHypothesis => Some(Doubt::NoHypothesis),
            RegistrationError::Degenerate => Some(Doubt::Degenerate),
            _ => None,
        }
    }
}

impl std::fmt::Display for Doubt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Doubt::TooFewCorrespondences { found, required } => {
                write!(f, "not registered: {found} correspondences, a pose needs {required}")
            }
            Doubt::NoHypothesis => write!(f, "not registered: no RANSAC hypothesis passed its checks"),
            Doubt::Degenerate => write!(f, "not registered: the correspondences are degenerate"),
            Doubt::WeakSupport { support: s, rule: r } => {
                write!(
                    f,
                    "not confident: {} inliers (rule >= {}), inlier fraction {:.3} (>= {:.3})",
                    s.inliers, r.min_inliers, s.inlier_fraction, r.min_inlier_fraction
                )?;
                match s.icp_fitness {
                    Some(fit) => write!(f, ", ICP fitness {fit:.3} (>= {:.3})", r.min_icp_fitness),
                    None => Ok(()),
                }
            }
        }
    }
}

/// The verdict on a registration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// The pose passed the confidence rule.
    Confident,
    /// Treat the pair as not registered; the doubt says why.
    NotConfident(Doubt),
}

impl Verdict {
    /// Whether the pose passed the rule.
    pub fn is_confident(&self) -> bool {
        matches!(self, Verdict::Confident)
    }

    /// Why not, when not confident.
    pub fn doubt(&self) -> Option<&Doubt> {
        match self {
            Verdict::Confident => None,
            Verdict::NotConfident(d) => Some(d),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn support(inliers: usize, inlier_fraction: f64, icp_fitness: Option<f64>) -> Support {
        Support { inliers, inlier_fraction, icp_fitness }
    }

    #[test]
    fn every_check_of_the_rule_must_hold() {
        let rule = ConfidenceRule { min_inliers: 30, min_inlier_fraction: 0.1, min_icp_fitness: 0.2 };
        assert!(rule.judge(&support(40, 0.2, Some(0.3))).is_confident());
        assert!(rule.judge(&support(40, 0.2, None)).is_confident(), "no ICP: the ICP check does not apply");
        for weak in [support(29, 0.2, Some(0.3)), support(40, 0.09, Some(0.3)), support(40, 0.2, Some(0.19))] {
            let v = rule.judge(&weak);
            assert!(!v.is_confident(), "{weak:?}");
            assert!(v.doubt().is_some_and(Doubt::has_pose));
            assert!(v.doubt().map(ToString::to_string).unwrap_or_default().starts_with("not confident"));
        }
    }

    #[test]
    fn estimator_failures_that_mean_not_registered_become_doubts() {
        let d = Doubt::from_estimator(&RegistrationError::NoValidHypothesis).expect("doubt");
        assert!(!d.has_pose());
        assert!(d.to_string().contains("no RANSAC hypothesis"));
        assert!(Doubt::from_estimator(&RegistrationError::TooFewCorrespondences { found: 2, required: 3 }).is_some());
        assert!(Doubt::from_estimator(&RegistrationError::NonFinite).is_none(), "a bug, not an answer");
    }
}
