//! What shapes a registration: the network's architecture and matcher settings, the input voxel and cap,
//! which correspondences feed which pose estimator, ICP, the confidence rule, and the scene-scale rules; one
//! preset per kind of data.

use crate::verdict::ConfidenceRule;
use cofinet_geometry::cloud::PyramidSettings;
use cofinet_geometry::features::GeometricSettings;
use cofinet_geometry::registration::{CliqueSettings, IcpSettings, RansacSettings};
use cofinet_network::config::ModelConfig;
use cofinet_network::pipeline::MatchSettings;
use cofinet_vocab::{MatchSource, Preset};

/// How a pose is fitted to correspondences.
#[derive(Debug, Clone, PartialEq)]
pub enum PoseEstimator {
    /// Least squares on all of them, weighted by confidence (no outlier handling).
    Kabsch,
    /// RANSAC over samples of three or four.
    Ransac(RansacSettings),
    /// Cliques of the pairwise-consistency graph ([`cofinet_geometry::registration::clique_pose`]).
    Clique(CliqueSettings),
}

impl PoseEstimator {
    /// The distance within which a correspondence supports a pose (prepared units).
    pub fn inlier_distance(&self) -> Option<f64> {
        match self {
            Self::Kabsch => None,
            Self::Ransac(r) => Some(r.max_correspondence_distance),
            Self::Clique(c) => Some(c.noise_bound),
        }
    }

    /// `kabsch`, `ransac` or `clique`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Kabsch => "kabsch",
            Self::Ransac(_) => "ransac",
            Self::Clique(_) => "clique",
        }
    }
}

/// Everything that shapes a registration, with the paper's defaults per preset.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrarSettings {
    /// The preset these settings start from (for logs and errors, and to check a request's preset); `None`
    /// for settings of one's own (training validation).
    pub preset: Option<Preset>,
    /// Network architecture (must match the weights).
    pub model: ModelConfig,
    /// Test-time matcher settings (pyramid, tau_c, tau_m, patch size, Sinkhorn iterations).
    pub matcher: MatchSettings,
    /// Input voxel size in metres: denser clouds are grid-subsampled to it first.
    pub voxel_size: f32,
    /// At most this many points per cloud after voxelisation (a seeded random subset beyond).
    pub max_points: usize,
    /// Learned correspondences sampled by c_global for the estimator (the benchmark's N).
    pub samples: usize,
    /// Which correspondences feed the estimator.
    pub matches: MatchSource,
    /// The FPFH radii for geometric correspondences (prepared units).
    pub geometric: GeometricSettings,
    /// The pose from correspondences.
    pub estimator: PoseEstimator,
    /// ICP refinement of the pose on the prepared clouds (voxelised, capped; prepared units, so object and
    /// LiDAR scans use the same distances); `None` returns the RANSAC pose as it is.
    pub icp: Option<IcpSettings>,
    /// When a pose counts as confident (see [`ConfidenceRule`]).
    pub confidence: ConfidenceRule,
    /// Drop points with a non-finite coordinate (the invalid pixels of organised clouds are NaN) and report
    /// how many; `false` refuses such a cloud.
    pub drop_invalid: bool,
    /// Whether to return the correspondences.
    pub return_correspondences: bool,
    /// Seed of every random choice (cap, patch overflow, sampling, RANSAC).
    pub seed: u64,
    /// Object scans: when both clouds span less than [`OBJECT_BELOW_M`] (a scanned object, e.g. the 15 cm
    /// Stanford bunny, far below the scale the network was trained at), both are scaled by one factor so the
    /// larger spans this many metres, registered, and the transform is scaled back. `None` registers them as
    /// given (and clouds too small for the voxel are refused).
    pub object_span: Option<f32>,
    /// LiDAR scans: when both clouds span between [`LIDAR_ABOVE_M`] and [`LIDAR_BELOW_M`] (outdoor scans; above
    /// that, coordinates in millimetres are the likelier cause and are refused), both are scaled by
    /// `voxel_size / lidar_voxel`, so that a cell of `lidar_voxel` metres (the reference's 0.3 m for KITTI)
    /// becomes one network voxel; the pose is scaled back. `None` registers them as given.
    pub lidar_voxel: Option<f32>,
    /// Apply the `lidar_voxel` scale whatever the extent (an outdoor request to a service with indoor
    /// weights); without `lidar_voxel` it does nothing.
    pub lidar_always: bool,
}

/// Clouds whose bounding-box diagonals are both below this many metres count as object scans.
pub const OBJECT_BELOW_M: f32 = 1.0;
/// Clouds whose bounding-box diagonals are both above this many metres count as LiDAR scans...
pub const LIDAR_ABOVE_M: f32 = 30.0;
/// ... up to this many.
pub const LIDAR_BELOW_M: f32 = 1000.0;

impl RegistrarSettings {
    /// Indoor RGB-D fragments (3DMatch): 2.5 cm voxels, 30k points, N = 5000, RANSAC 5 cm.
    pub fn indoor_3dmatch() -> Self {
        Self {
            preset: Some(Preset::IndoorThreeDMatch),
            model: ModelConfig::default(),
            matcher: MatchSettings::default(),
            voxel_size: 0.025,
            max_points: 30_000,
            samples: 5000,
            matches: MatchSource::Learned,
            geometric: GeometricSettings::for_voxel(0.025),
            estimator: PoseEstimator::Ransac(RansacSettings::default()),
            icp: None,
            confidence: ConfidenceRule::default(),
            drop_invalid: true,
            return_correspondences: false,
            seed: 0,
            object_span: Some(3.5),
            lidar_voxel: Some(0.3),
            lidar_always: false,
        }
    }

    /// Indoor fragments at 5 cm voxels: the resolution the project's own weights are trained at (a network
    /// trained on 2 CPU cores). Learned and FPFH correspondences both feed the clique estimator (noise bound
    /// two voxels); each candidate is refined by point-to-plane ICP within one voxel, the spacing of the
    /// voxelised clouds, and the one with the larger overlap is kept (the reference presets leave ICP off,
    /// as the paper's protocol does).
    pub fn indoor_light() -> Self {
        let dl = 0.05;
        let pyramid = PyramidSettings { first_subsampling_dl: dl, ..PyramidSettings::default() };
        Self {
            preset: Some(Preset::IndoorLight),
            model: ModelConfig { first_subsampling_dl: dl, ..ModelConfig::default() },
            matcher: MatchSettings { pyramid, ..MatchSettings::default() },
            voxel_size: dl,
            max_points: 10_000,
            samples: 5000,
            matches: MatchSource::Both,
            geometric: GeometricSettings::for_voxel(dl),
            estimator: PoseEstimator::Clique(CliqueSettings::with_noise_bound(2.0 * dl as f64)),
            icp: Some(IcpSettings {
                max_correspondence_distance: dl,
                max_iterations: 20,
                tolerance: 1e-4,
                ..IcpSettings::default()
            }),
            confidence: ConfidenceRule::INDOOR_LIGHT,
            drop_invalid: true,
            return_correspondences: false,
            seed: 0,
            object_span: Some(3.5),
            lidar_voxel: Some(0.3),
            lidar_always: false,
        }
    }

    /// Outdoor LiDAR scans (KITTI scale): 30 cm voxels, RANSAC 0.3 m with 4-point samples.
    pub fn outdoor_kitti() -> Self {
        let pyramid = PyramidSettings::kitti();
        let model = ModelConfig {
            first_subsampling_dl: pyramid.first_subsampling_dl,
            conv_radius: pyramid.conv_radius,
            ..ModelConfig::default()
        };
        Self {
            preset: Some(Preset::OutdoorKitti),
            model,
            matcher: MatchSettings { pyramid, ..MatchSettings::default() },
            voxel_size: 0.3,
            max_points: 30_000,
            samples: 5000,
            matches: MatchSource::Learned,
            geometric: GeometricSettings::for_voxel(0.3),
            estimator: PoseEstimator::Ransac(RansacSettings::kitti()),
            icp: None,
            confidence: ConfidenceRule::default(),
            drop_invalid: true,
            return_correspondences: false,
            seed: 0,
            object_span: None,
            lidar_voxel: None,
            lidar_always: false,
        }
    }

    /// The settings of a preset (names parse with [`Preset::from_name`] or `str::parse`).
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::IndoorThreeDMatch => Self::indoor_3dmatch(),
            Preset::OutdoorKitti => Self::outdoor_kitti(),
            Preset::IndoorLight => Self::indoor_light(),
        }
    }
}

impl RegistrarSettings {
    /// The preset's name, `custom` for settings of one's own.
    pub fn preset_name(&self) -> &'static str {
        self.preset.map_or("custom", Preset::name)
    }
}

impl Default for RegistrarSettings {
    fn default() -> Self {
        Self::indoor_3dmatch()
    }
}

impl RegistrarSettings {
    /// The refinement used when a request asks for ICP and the preset has none: point-to-plane within one voxel.
    pub fn default_icp(&self) -> IcpSettings {
        IcpSettings { max_correspondence_distance: self.voxel_size, ..IcpSettings::default() }
    }

    /// RANSAC (3-point samples, edge-length and distance checks, early exit) at the preset's inlier distance
    /// (two voxels where the estimator has none).
    pub fn ransac_estimator(&self) -> PoseEstimator {
        let d = self.estimator.inlier_distance().unwrap_or(2.0 * self.voxel_size as f64);
        match &self.estimator {
            PoseEstimator::Ransac(r) => PoseEstimator::Ransac(r.clone()),
            _ => PoseEstimator::Ransac(RansacSettings {
                max_correspondence_distance: d,
                distance_check: Some(d),
                ..RansacSettings::default()
            }),
        }
    }

    /// The clique estimator at the preset's inlier distance (two voxels where the estimator has none).
    pub fn clique_estimator(&self) -> PoseEstimator {
        let d = self.estimator.inlier_distance().unwrap_or(2.0 * self.voxel_size as f64);
        match &self.estimator {
            PoseEstimator::Clique(c) => PoseEstimator::Clique(c.clone()),
            _ => PoseEstimator::Clique(CliqueSettings::with_noise_bound(d)),
        }
    }
}

/// The factor applied to both clouds before voxelisation: object scans up to `object_span` metres, LiDAR
/// scans down to `lidar_voxel` cells per network voxel (see [`RegistrarSettings`]), else 1.
/// `a`, `b`: the bounding-box diagonals of the two clouds.
pub fn scene_scale(a: f32, b: f32, s: &RegistrarSettings) -> f32 {
    let (small, large) = (a.min(b), a.max(b));
    // NaN or zero extents fall through to the checks of `prepare`, which name the problem.
    if !(small > 0.0 && large.is_finite()) {
        return 1.0;
    }
    match (s.object_span, s.lidar_voxel) {
        (Some(span), _) if large < OBJECT_BELOW_M => span / large,
        (_, Some(cell)) if cell > 0.0 && (s.lidar_always || (small > LIDAR_ABOVE_M && large < LIDAR_BELOW_M)) => {
            s.voxel_size / cell
        }
        _ => 1.0,
    }
}
