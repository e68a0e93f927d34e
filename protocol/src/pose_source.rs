//! Where the returned pose comes from, on the wire.

/// Which candidate won: the estimator's pose on which correspondences, or the request's guess (each refined
/// by ICP where the preset or the request asks for it; the largest verified overlap wins).
///
/// ```
/// use cofinet_protocol::PoseSource;
/// assert_eq!(PoseSource::from_wire(PoseSource::Guess as u32), Some(PoseSource::Guess));
/// assert_eq!(PoseSource::Both.name(), "both");
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum PoseSource {
    /// The network's correspondences.
    #[default]
    Learned = 0,
    /// FPFH correspondences.
    Geometric = 1,
    /// The union of both.
    Both = 2,
    /// The request's guess refined by ICP.
    Guess = 3,
}

impl PoseSource {
    /// Decodes the header field; `None` for an unknown value.
    pub fn from_wire(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Learned),
            1 => Some(Self::Geometric),
            2 => Some(Self::Both),
            3 => Some(Self::Guess),
            _ => None,
        }
    }

    /// `learned`, `geometric`, `both` or `guess`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Learned => "learned",
            Self::Geometric => "geometric",
            Self::Both => "both",
            Self::Guess => "guess",
        }
    }
}
