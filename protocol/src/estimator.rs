//! The pose estimator a request asks for, on the wire.

/// How the pose is fitted to the correspondences. `Default` leaves the choice to the service's preset.
///
/// ```
/// use cofinet_protocol::Estimator;
/// assert_eq!(Estimator::from_name("clique"), Some(Estimator::Clique));
/// assert_eq!(Estimator::from_wire(Estimator::Ransac as u32), Some(Estimator::Ransac));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Estimator {
    /// The preset's estimator.
    #[default]
    Default = 0,
    /// RANSAC over samples of three (four for KITTI), at the preset's inlier distance.
    Ransac = 1,
    /// Cliques of the pairwise-consistency graph, at the preset's inlier distance.
    Clique = 2,
}

impl Estimator {
    /// Decodes the header field; `None` for an unknown value.
    pub fn from_wire(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Default),
            1 => Some(Self::Ransac),
            2 => Some(Self::Clique),
            _ => None,
        }
    }

    /// Parses `default`, `ransac` or `clique`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "default" => Some(Self::Default),
            "ransac" => Some(Self::Ransac),
            "clique" => Some(Self::Clique),
            _ => None,
        }
    }

    /// The canonical name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Ransac => "ransac",
            Self::Clique => "clique",
        }
    }
}
