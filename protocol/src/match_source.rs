//! Which correspondences feed the pose estimator, on the wire.

/// The correspondence source a request asks for. `Default` leaves the choice to the service's preset.
///
/// ```
/// use cofinet_protocol::MatchSource;
/// assert_eq!(MatchSource::from_name("both"), Some(MatchSource::Both));
/// assert_eq!(MatchSource::from_wire(MatchSource::Geometric as u32), Some(MatchSource::Geometric));
/// assert_eq!(MatchSource::from_wire(9), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum MatchSource {
    /// The preset's choice.
    #[default]
    Default = 0,
    /// The network's correspondences.
    Learned = 1,
    /// FPFH correspondences of the prepared clouds.
    Geometric = 2,
    /// Both; the poses from the learned, the geometric and their union compete.
    Both = 3,
}

impl MatchSource {
    /// Decodes the header field; `None` for an unknown value.
    pub fn from_wire(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Default),
            1 => Some(Self::Learned),
            2 => Some(Self::Geometric),
            3 => Some(Self::Both),
            _ => None,
        }
    }

    /// Parses `default`, `learned`, `geometric` or `both`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "default" => Some(Self::Default),
            "learned" => Some(Self::Learned),
            "geometric" => Some(Self::Geometric),
            "both" => Some(Self::Both),
            _ => None,
        }
    }

    /// The canonical name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Learned => "learned",
            Self::Geometric => "geometric",
            Self::Both => "both",
        }
    }
}
