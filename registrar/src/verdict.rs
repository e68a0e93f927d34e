//! Whether a registration can be trusted. A pair the matcher cannot register is an answer, not an error:
//! it comes back with a [`Verdict`] that says why, so a caller (a SLAM back-end gating loop closures) can
//! treat it as "not registered" and move on.

use cofinet_geometry::registration::RegistrationError;

/// When a pose counts as confident. Every check must hold, whether ICP ran or not; the numbers are
/// calibrated on registrations whose truth is known (`registrar::calibration`, see `weights/README.md`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConfidenceRule {
    /// At least this many of the correspondences that fed the estimator agree with the pose.
    pub min_inliers: usize,
    /// At least this fraction of them agree with the pose.
    pub min_inlier_fraction: f64,
    /// With the clique estimator: the pose was fitted on a consistency clique of at least this many
    /// correspondences (other estimators report none, and the check does not apply to them).
    pub min_clique: usize,
    /// At least this fraction of the prepared source points has a target point within the refinement
    /// distance under the pose (the overlap the pose implies; ICP's overlap when ICP refined it).
    pub min_overlap: f64,
    /// When geometric correspondences fed the estimator beside the learned ones: their own candidate must
    /// reach the pose (see [`Support::geometric_agrees`]).
    pub require_geometric_agreement: bool,
}

impl ConfidenceRule {
    /// The rule of the `indoor_light` preset (the shipped weights, learned and geometric correspondences,
    /// cliques, ICP within one voxel): the rule of the calibration grid with the highest recall at precision
    /// 0.99 on the service's answers on the benchmark pairs of two 3DMatch scenes
    /// (`cofinet-bench benchmark --calibrate`, `weights/README.md`).
    pub const INDOOR_LIGHT: Self = Self {
        min_inliers: 50,
        min_inlier_fraction: 0.03,
        min_clique: 20,
        min_overlap: 0.2,
        require_geometric_agreement: true,
    };
}

impl Default for ConfidenceRule {
    /// The rule of the reference presets (no ICP, so support by correspondences only); not calibrated.
    fn default() -> Self {
        Self {
            min_inliers: 20,
            min_inlier_fraction: 0.05,
            min_clique: 0,
            min_overlap: 0.0,
            require_geometric_agreement: false,
        }
    }
}

/// The support a pose has, as the rule sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// Correspondences that fed the estimator within its inlier distance of the pose.
    pub inliers: usize,
    /// `inliers` / those correspondences.
    pub inlier_fraction: f64,
    /// Size of the consistency clique the pose was fitted on (the clique estimator; `None` otherwise).
    pub clique: Option<usize>,
    /// Fraction of the prepared source points within the refinement distance of the target under the pose
    /// (measured whether or not ICP ran).
    pub overlap: f64,
    /// With learned and geometric correspondences: whether the candidate fitted on the geometric ones alone
    /// (FPFH, no training behind it) ends at the same pose. `None` when one source fed the estimator.
    pub geometric_agrees: Option<bool>,
}

impl ConfidenceRule {
    /// The verdict on a pose with this support.
    pub fn judge(&self, s: &Support) -> Verdict {
        let small_clique = s.clique.is_some_and(|c| c < self.min_clique);
        let unconfirmed = self.require_geometric_agreement && s.geometric_agrees == Some(false);
        if s.inliers < self.min_inliers
            || unconfirmed
            || s.inlier_fraction < self.min_inlier_fraction
            || small_clique
            || s.overlap < self.min_overlap
        {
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
    /// The estimator found no hypothesis that passed its checks; no pose (the transform is the identity).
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
            Doubt::NoHypothesis => write!(f, "not registered: no pose hypothesis passed the estimator's checks"),
            Doubt::Degenerate => write!(f, "not registered: the correspondences are degenerate"),
            Doubt::WeakSupport { support: s, rule: r } => {
                write!(
                    f,
                    "not confident: {} inliers (rule >= {}), inlier fraction {:.3} (>= {:.3}), overlap {:.3} (>= {:.3})",
                    s.inliers, r.min_inliers, s.inlier_fraction, r.min_inlier_fraction, s.overlap, r.min_overlap
                )?;
                if let Some(c) = s.clique {
                    write!(f, ", clique {c} (>= {})", r.min_clique)?;
                }
                match (r.require_geometric_agreement, s.geometric_agrees) {
                    (true, Some(false)) => write!(f, ", the geometric correspondences' candidate reaches another pose"),
                    _ => Ok(()),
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

    fn support(inliers: usize, inlier_fraction: f64, overlap: f64) -> Support {
        Support { inliers, inlier_fraction, clique: None, overlap, geometric_agrees: None }
    }

    #[test]
    fn every_check_of_the_rule_must_hold() {
        let rule = ConfidenceRule {
            min_inliers: 30,
            min_inlier_fraction: 0.1,
            min_clique: 12,
            min_overlap: 0.2,
            require_geometric_agreement: true,
        };
        assert!(rule.judge(&support(40, 0.2, 0.3)).is_confident(), "no clique: the clique check does not apply");
        let agrees = |a: bool| Support { geometric_agrees: Some(a), ..support(40, 0.2, 0.3) };
        assert!(rule.judge(&agrees(true)).is_confident());
        let unconfirmed = rule.judge(&agrees(false));
        assert!(!unconfirmed.is_confident());
        assert!(unconfirmed.doubt().map(ToString::to_string).unwrap_or_default().contains("another pose"));
        let lenient = ConfidenceRule { require_geometric_agreement: false, ..rule };
        assert!(lenient.judge(&agrees(false)).is_confident(), "the check applies only when the rule asks");
        let clique = |c: usize| Support { clique: Some(c), ..support(40, 0.2, 0.3) };
        assert!(rule.judge(&clique(12)).is_confident());
        for weak in [support(29, 0.2, 0.3), support(40, 0.09, 0.3), support(40, 0.2, 0.19), clique(11)] {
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
        assert!(d.to_string().contains("no pose hypothesis"));
        assert!(Doubt::from_estimator(&RegistrationError::TooFewCorrespondences { found: 2, required: 3 }).is_some());
        assert!(Doubt::from_estimator(&RegistrationError::NonFinite).is_none(), "a bug, not an answer");
    }
}
