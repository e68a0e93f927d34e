//! Registration presets on the wire.

/// Which parameter set the engine uses. `Default` leaves the choice to the service's configuration.
///
/// ```
/// use cofinet_protocol::Preset;
/// assert_eq!(Preset::from_name("kitti"), Some(Preset::OutdoorKitti));
/// assert_eq!(Preset::from_wire(Preset::IndoorThreeDMatch as u32), Some(Preset::IndoorThreeDMatch));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Preset {
    /// The service's configured preset.
    #[default]
    Default = 0,
    /// Indoor RGB-D fragments (3DMatch scale, 2.5 cm voxels).
    IndoorThreeDMatch = 1,
    /// Outdoor LiDAR scans (KITTI scale, 30 cm voxels).
    OutdoorKitti = 2,
    /// Indoor scans at 5 cm voxels (the project's own weights, embedded in the service; object and LiDAR
    /// scans scaled to it).
    IndoorLight = 3,
}

impl Preset {
    /// Decodes the header field; `None` for an unknown value.
    pub fn from_wire(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Default),
            1 => Some(Self::IndoorThreeDMatch),
            2 => Some(Self::OutdoorKitti),
            3 => Some(Self::IndoorLight),
            _ => None,
        }
    }

    /// Parses a name as the model crate spells presets (`indoor_3dmatch`, `indoor`, `3dmatch`,
    /// `outdoor_kitti`, `outdoor`, `kitti`, `indoor_light`, `light`, `default`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "default" => Some(Self::Default),
            "indoor_3dmatch" | "indoor" | "3dmatch" => Some(Self::IndoorThreeDMatch),
            "outdoor_kitti" | "outdoor" | "kitti" => Some(Self::OutdoorKitti),
            "indoor_light" | "light" => Some(Self::IndoorLight),
            _ => None,
        }
    }

    /// The canonical name (`default`, `indoor_3dmatch`, `outdoor_kitti`, `indoor_light`), the model crate's
    /// preset name for the others.
    pub fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::IndoorThreeDMatch => "indoor_3dmatch",
            Self::OutdoorKitti => "outdoor_kitti",
            Self::IndoorLight => "indoor_light",
        }
    }
}
