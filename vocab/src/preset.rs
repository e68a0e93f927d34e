//! Registration presets.

use crate::wire_enum::wire_enum;

wire_enum! {
    /// Which parameter set the engine uses (a request without one gets the service's).
    ///
    /// ```
    /// use cofinet_vocab::Preset;
    /// assert_eq!(Preset::from_name("kitti"), Some(Preset::OutdoorKitti));
    /// assert_eq!("indoor_light".parse(), Ok(Preset::IndoorLight));
    /// assert_eq!(Preset::from_wire(Preset::IndoorThreeDMatch as u32), Some(Preset::IndoorThreeDMatch));
    /// assert_eq!(Preset::from_wire(0), None);
    /// ```
    pub enum Preset {
        /// Indoor RGB-D fragments (3DMatch scale, 2.5 cm voxels).
        IndoorThreeDMatch = 1 => ["indoor_3dmatch", "indoor", "3dmatch"],
        /// Outdoor LiDAR scans (KITTI scale, 30 cm voxels).
        OutdoorKitti = 2 => ["outdoor_kitti", "outdoor", "kitti"],
        /// Indoor scans at 5 cm voxels (the project's own weights, embedded in the service; object and LiDAR
        /// scans scaled to it).
        IndoorLight = 3 => ["indoor_light", "light"],
    }
}
