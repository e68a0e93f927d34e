//! The one call for library users: `Registrar::register(&src, &tgt)` -> transform, inliers, fitness,
//! correspondences and per-stage timings. Input handling follows the reference (voxelise to the preset's
//! cell, cap the point count deterministically) and refuses clouds whose scale does not fit the preset.

use crate::checkpoint::{CheckpointError, load};
use crate::cofinet::CoFiNet;
use crate::config::ModelConfig;
use crate::pipeline::{MatchOutput, MatchSettings, StageTimings, match_pyramid};
use burn::prelude::*;
use cofinet::geometry::se3::{scale_points, scale_translation};
use cofinet::geometry::{Pyramid, PyramidSettings, grid_subsample, voxel};
use cofinet::registration::{IcpSettings, RansacSettings, RegistrationError, icp, kabsch, ransac, weighted_sample_without_replacement};
use nalgebra::Matrix4;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::time::Instant;

/// Everything that shapes a registration, with the paper's defaults per preset.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrarSettings {
    /// Preset name, for logs and errors.
    pub preset: &'static str,
    /// Network architecture (must match the weights).
    pub model: ModelConfig,
    /// Test-time matcher settings (pyramid, tau_c, tau_m, patch size, Sinkhorn iterations).
    pub matcher: MatchSettings,
    /// Input voxel size in metres: denser clouds are grid-subsampled to it first.
    pub voxel_size: f32,
    /// At most this many points per cloud after voxelisation (a seeded random subset beyond).
    pub max_points: usize,
    /// Correspondences sampled by confidence for RANSAC (the benchmark's N).
    pub samples: usize,
    /// Robust pose estimation; `None` fits Kabsch/SVD on all correspondences weighted by c_global.
    pub ransac: Option<RansacSettings>,
    /// ICP refinement of the pose on the prepared clouds (voxelised, capped; prepared units, so object and
    /// LiDAR scans use the same distances); `None` returns the RANSAC pose as it is.
    pub icp: Option<IcpSettings>,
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
            preset: "indoor_3dmatch",
            model: ModelConfig::default(),
            matcher: MatchSettings::default(),
            voxel_size: 0.025,
            max_points: 30_000,
            samples: 5000,
            ransac: Some(RansacSettings::default()),
            icp: None,
            return_correspondences: false,
            seed: 0,
            object_span: Some(3.5),
            lidar_voxel: Some(0.3),
            lidar_always: false,
        }
    }

    /// Indoor fragments at 5 cm voxels: the resolution the project's own weights are trained at (a network
    /// trained on 2 CPU cores); RANSAC threshold two voxels, then point-to-plane ICP within one voxel, the
    /// spacing of the voxelised clouds (on the 21 pairs of `../shared/data` it cut the mean rotation error of
    /// the registered indoor pairs from 2.4 to about 1 degree and brought the ETH LiDAR pair from 6 to 0.1
    /// degrees; two voxels did less on every kind; the reference presets leave it off, as the paper's protocol does).
    pub fn indoor_light() -> Self {
        let dl = 0.05;
        let pyramid = PyramidSettings { first_subsampling_dl: dl, ..PyramidSettings::default() };
        let ransac = RansacSettings { max_correspondence_distance: 2.0 * dl as f64, distance_check: Some(2.0 * dl as f64), ..RansacSettings::default() };
        Self {
            preset: "indoor_light",
            model: ModelConfig { first_subsampling_dl: dl, ..ModelConfig::default() },
            matcher: MatchSettings { pyramid, ..MatchSettings::default() },
            voxel_size: dl,
            max_points: 10_000,
            samples: 5000,
            ransac: Some(ransac),
            icp: Some(IcpSettings { max_correspondence_distance: dl, ..IcpSettings::default() }),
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
        let model = ModelConfig { first_subsampling_dl: pyramid.first_subsampling_dl, conv_radius: pyramid.conv_radius, ..ModelConfig::default() };
        Self {
            preset: "outdoor_kitti",
            model,
            matcher: MatchSettings { pyramid, ..MatchSettings::default() },
            voxel_size: 0.3,
            max_points: 30_000,
            samples: 5000,
            ransac: Some(RansacSettings::kitti()),
            icp: None,
            return_correspondences: false,
            seed: 0,
            object_span: None,
            lidar_voxel: None,
            lidar_always: false,
        }
    }

    /// A preset by name: `indoor_3dmatch` (alias `indoor`, `3dmatch`), `indoor_light` (`light`) or
    /// `outdoor_kitti` (`outdoor`, `kitti`).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "indoor_3dmatch" | "indoor" | "3dmatch" => Some(Self::indoor_3dmatch()),
            "outdoor_kitti" | "outdoor" | "kitti" => Some(Self::outdoor_kitti()),
            "indoor_light" | "light" => Some(Self::indoor_light()),
            _ => None,
        }
    }
}

impl Default for RegistrarSettings {
    fn default() -> Self {
        Self::indoor_3dmatch()
    }
}

/// A point correspondence (indices into the clouds as given to `register`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Index into `src`.
    pub src: usize,
    /// Index into `tgt`.
    pub tgt: usize,
    /// c_global = c_fine * c_coarse.
    pub confidence: f32,
}

/// Per-stage wall times in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Timings {
    /// Validation, voxelisation and capping.
    pub prepare_us: u64,
    /// The network stages.
    pub network: StageTimings,
    /// Sampling and RANSAC (or Kabsch).
    pub pose_us: u64,
    /// Everything.
    pub total_us: u64,
}

/// The result of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Maps src into tgt: tgt = T * src.
    pub transform: Matrix4<f64>,
    /// Inlier correspondences under `transform` (of the sampled ones).
    pub inliers: usize,
    /// Inliers / sampled correspondences.
    pub fitness: f64,
    /// RMS residual of the inliers in metres.
    pub inlier_rmse: f64,
    /// What ICP did, when it ran.
    pub refinement: Option<Refinement>,
    /// All correspondences the network found (before sampling).
    pub num_correspondences: usize,
    /// The correspondences, when asked for.
    pub correspondences: Option<Vec<Correspondence>>,
    /// Points per cloud that entered the network.
    pub points_used: [usize; 2],
    /// Per-stage times.
    pub timings: Timings,
}

/// The ICP refinement's outcome (distances in the input's units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// Prepared source points with a target point within the ICP distance under the refined pose.
    pub inliers: usize,
    /// `inliers` / prepared source points.
    pub fitness: f64,
    /// RMS distance of those points in metres.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}

impl RegistrarSettings {
    /// The refinement used when a request asks for ICP and the preset has none: point-to-plane within one voxel.
    pub fn default_icp(&self) -> IcpSettings {
        IcpSettings { max_correspondence_distance: self.voxel_size, ..IcpSettings::default() }
    }
}

/// Why a registration could not be done.
#[derive(Debug, thiserror::Error)]
pub enum RegistrarError {
    /// The input failed a check; the message says which and what to change.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The weights could not be loaded.
    #[error(transparent)]
    Weights(#[from] CheckpointError),
    /// Pose estimation failed (too few or degenerate correspondences).
    #[error("pose estimation failed: {0}")]
    Pose(#[from] RegistrationError),
}

/// Holds the network on its device and registers pairs.
#[derive(Debug)]
pub struct Registrar {
    model: CoFiNet,
    device: Device,
    settings: RegistrarSettings,
}

impl Registrar {
    /// Builds the network on `device` and loads `weights` (`.pth` official checkpoint or `.safetensors`).
    pub fn new(settings: RegistrarSettings, weights: &Path, device: &Device) -> Result<Self, RegistrarError> {
        let model = load(CoFiNet::new(&settings.model, settings.seed, device), weights)?;
        Ok(Self { model, device: device.clone(), settings })
    }

    /// Wraps an existing network (e.g. one being trained).
    pub fn from_model(model: CoFiNet, settings: RegistrarSettings, device: &Device) -> Self {
        Self { model, device: device.clone(), settings }
    }

    /// The settings in use.
    pub fn settings(&self) -> &RegistrarSettings {
        &self.settings
    }

    /// Registers `src` onto `tgt` (metres). The same input always gives the same output.
    pub fn register(&self, src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<Registration, RegistrarError> {
        let t = Instant::now();
        let prepared = self.settings.prepare(src, tgt)?;
        let matches = self.run_network(&prepared)?;
        let mut reg = self.settings.estimate_pose(&prepared, &matches)?;
        reg.timings.total_us = t.elapsed().as_micros() as u64;
        Ok(reg)
    }

    /// The device part: the network on a prepared pair.
    pub fn run_network(&self, prepared: &PreparedPair) -> Result<MatchOutput, RegistrarError> {
        let s = &self.settings;
        let mut out = match_pyramid(&self.model, &prepared.pyramid, &s.matcher, &self.device);
        out.timings.pyramid_us = prepared.pyramid_us;
        if out.nodes[0] < 3 || out.nodes[1] < 3 {
            return Err(RegistrarError::InvalidInput(format!(
                "only {} src / {} tgt coarse nodes at the {} preset's {:.3} m node spacing: the clouds are too small for this preset (scale them or choose a smaller voxel)",
                out.nodes[0],
                out.nodes[1],
                s.preset,
                s.matcher.pyramid.cell(s.matcher.pyramid.num_levels.saturating_sub(2))
            )));
        }
        Ok(out)
    }
}

/// A pair after the CPU preparation: checked, voxelised, capped, with its pyramid.
#[derive(Debug, Clone)]
pub struct PreparedPair {
    /// For each kept src point, its index in the input.
    pub src_idx: Vec<usize>,
    /// Kept src points.
    pub src: Vec<[f32; 3]>,
    /// For each kept tgt point, its index in the input.
    pub tgt_idx: Vec<usize>,
    /// Kept tgt points.
    pub tgt: Vec<[f32; 3]>,
    /// The KPConv pyramid of the kept points.
    pub pyramid: Pyramid,
    /// Time of checks, voxelisation and cap.
    pub prepare_us: u64,
    /// Time of the pyramid.
    pub pyramid_us: u64,
    /// Factor the input was multiplied by before voxelisation (1 unless an object scan was scaled up); the
    /// kept points and the pyramid are in scaled units, `Registration`s in the input's.
    pub scale: f32,
}

impl PreparedPair {
    /// A transform of the input's units in the prepared (scaled) units: the translation times `scale`.
    pub fn to_prepared_units(&self, t: &Matrix4<f64>) -> Matrix4<f64> {
        scale_translation(t, self.scale as f64)
    }

    /// A transform of the prepared units in the input's: the translation divided by `scale`.
    pub fn to_input_units(&self, t: &Matrix4<f64>) -> Matrix4<f64> {
        scale_translation(t, 1.0 / self.scale as f64)
    }
}

/// Input points, borrowed as given or owned when scaled.
type Points<'a> = std::borrow::Cow<'a, [[f32; 3]]>;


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
        (_, Some(cell)) if cell > 0.0 && (s.lidar_always || (small > LIDAR_ABOVE_M && large < LIDAR_BELOW_M)) => s.voxel_size / cell,
        _ => 1.0,
    }
}

impl RegistrarSettings {
    /// The CPU part before the device: checks, voxelisation, cap and pyramid. Needs no network, so it can run
    /// on another thread while the device works on the previous pair.
    pub fn prepare(&self, src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<PreparedPair, RegistrarError> {
        let t = Instant::now();
        // Step 1: object scans scaled up, LiDAR scans down, to the scale the network knows (one factor for both).
        // The extents are measured once here (a pass over every point) and scaled for the checks of `prepare`.
        let (src_diag, tgt_diag) = (voxel::diagonal(src), voxel::diagonal(tgt));
        let scale = scene_scale(src_diag, tgt_diag, self);
        let (src, tgt): (Points<'_>, Points<'_>) = if scale == 1.0 { (src.into(), tgt.into()) } else { (scale_points(src, scale).into(), scale_points(tgt, scale).into()) };
        // Step 2: checks, voxel grid, cap; then the pyramid.
        let (src_idx, src_pts) = prepare("src", &src, src_diag * scale, self, self.seed)?;
        let (tgt_idx, tgt_pts) = prepare("tgt", &tgt, tgt_diag * scale, self, self.seed.wrapping_add(1))?;
        let prepare_us = t.elapsed().as_micros() as u64;
        let t = Instant::now();
        let pyramid = Pyramid::build(&src_pts, &tgt_pts, &self.matcher.pyramid);
        Ok(PreparedPair { src_idx, src: src_pts, tgt_idx, tgt: tgt_pts, pyramid, prepare_us, pyramid_us: t.elapsed().as_micros() as u64, scale })
    }

    /// The CPU part after the device: confidence-weighted sampling of N correspondences and the pose.
    pub fn estimate_pose(&self, prepared: &PreparedPair, matches: &MatchOutput) -> Result<Registration, RegistrarError> {
        let (src_pts, tgt_pts) = (&prepared.src, &prepared.tgt);
        let t = Instant::now();
        let fine = &matches.fine;
        let pick = weighted_sample_without_replacement(&fine.conf, self.samples, self.seed);
        let cs: Vec<[f32; 3]> = pick.iter().map(|&i| src_pts[fine.src[i]]).collect();
        let ct: Vec<[f32; 3]> = pick.iter().map(|&i| tgt_pts[fine.tgt[i]]).collect();
        let (transform, inliers, inlier_rmse) = match &self.ransac {
            Some(r) => {
                let r = RansacSettings { seed: self.seed, ..r.clone() };
                let res = ransac(&cs, &ct, &r)?;
                (res.transform, res.inlier_count, res.inlier_rmse)
            }
            None => {
                let w: Vec<f32> = pick.iter().map(|&i| fine.conf[i]).collect();
                let t = kabsch(&cs, &ct, Some(&w))?;
                (t, cs.len(), 0.0)
            }
        };
        // Optional ICP on the prepared clouds, from the RANSAC pose.
        // A refinement that cannot run (e.g. a degenerate tree) leaves the RANSAC pose, reported unrefined.
        let refined = self.icp.as_ref().and_then(|s| icp(src_pts, tgt_pts, &transform, s).ok());
        let (transform, refinement) = match refined {
            Some(r) => {
                let scale = prepared.scale as f64;
                (r.transform, Some(Refinement { inliers: r.inliers, fitness: r.fitness, inlier_rmse: r.inlier_rmse / scale, iterations: r.iterations }))
            }
            None => (transform, None),
        };
        let pose_us = t.elapsed().as_micros() as u64;
        // Back to the input's units (object scans were scaled up).
        let (transform, inlier_rmse) = (prepared.to_input_units(&transform), inlier_rmse / prepared.scale as f64);
        // Report with indices into the clouds as given.
        let correspondences = self.return_correspondences.then(|| {
            (0..fine.len())
                .map(|i| Correspondence { src: prepared.src_idx[fine.src[i]], tgt: prepared.tgt_idx[fine.tgt[i]], confidence: fine.conf[i] })
                .collect()
        });
        let network = StageTimings { pyramid_us: prepared.pyramid_us, ..matches.timings };
        let total_us = prepared.prepare_us + prepared.pyramid_us + pose_us + network_us(&matches.timings);
        Ok(Registration {
            transform,
            inliers,
            fitness: if cs.is_empty() { 0.0 } else { inliers as f64 / cs.len() as f64 },
            inlier_rmse,
            refinement,
            num_correspondences: fine.len(),
            correspondences,
            points_used: [src_pts.len(), tgt_pts.len()],
            timings: Timings { prepare_us: prepared.prepare_us, network, pose_us, total_us },
        })
    }
}

/// Sum of the device-side stages.
fn network_us(t: &StageTimings) -> u64 {
    t.upload_us + t.encoder_us + t.coarse_us + t.selection_us + t.decoder_us + t.patches_us + t.fine_us + t.extraction_us
}

/// Median distance to the nearest other point over a deterministic subset of up to 2000 points.
fn median_spacing(points: &[[f32; 3]]) -> f32 {
    let Ok(tree) = kiddo_tree(points) else { return 0.0 };
    let step = (points.len() / 2000).max(1);
    let mut d: Vec<f32> = points
        .iter()
        .step_by(step)
        .map(|p| {
            let nn = tree.query(p).nearest_n::<kiddo::SquaredEuclidean<f32>>(std::num::NonZero::<usize>::MIN.saturating_add(1)).execute();
            nn.get(1).map(|h| h.distance.sqrt()).unwrap_or(0.0)
        })
        .collect();
    d.sort_by(f32::total_cmp);
    d.get(d.len() / 2).copied().unwrap_or(0.0)
}

fn kiddo_tree(points: &[[f32; 3]]) -> Result<kiddo::ImmutableKdTree<f32, 3>, String> {
    kiddo::ImmutableKdTree::new_from_slice(points).map_err(|e| format!("{e:?}"))
}

/// Checks a cloud, voxelises it when denser than the preset's voxel and caps it. Returns the kept points and,
/// for each, its index in the input (for voxelised clouds: the first input point of its cell).
fn prepare(name: &str, points: &[[f32; 3]], diag: f32, s: &RegistrarSettings, seed: u64) -> Result<(Vec<usize>, Vec<[f32; 3]>), RegistrarError> {
    let bad = |m: String| Err(RegistrarError::InvalidInput(format!("{name}: {m}")));
    // Step 1: basic checks.
    if points.len() < 3 {
        return bad(format!("{} points; at least 3 are needed", points.len()));
    }
    if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return bad(format!("point {i} has a non-finite coordinate {:?}", points[i]));
    }
    // Step 2: the extent must fit the voxel size (catches millimetres vs metres).
    let v = s.voxel_size;
    if diag < 10.0 * v {
        return bad(format!(
            "the cloud spans only {diag:.4} m, {:.1} voxels of {v} m (preset {}): scale it to metres of a real scene or use a smaller voxel",
            diag / v,
            s.preset
        ));
    }
    if diag > 20_000.0 * v {
        return bad(format!(
            "the cloud spans {diag:.1} m, {:.0} voxels of {v} m (preset {}): are the coordinates in millimetres? Scale by 0.001, or use the outdoor preset for LiDAR",
            diag / v,
            s.preset
        ));
    }
    // Step 3: voxelise clouds denser than the voxel (pre-voxelised fragments pass through unchanged).
    let (mut idx, mut pts): (Vec<usize>, Vec<[f32; 3]>) = if median_spacing(points) < 0.7 * v {
        let kept = grid_subsample(points, v);
        let first = cofinet::geometry::voxel_filter_indices(points, v);
        (first, kept)
    } else {
        ((0..points.len()).collect(), points.to_vec())
    };
    // Step 4: deterministic cap.
    if pts.len() > s.max_points {
        let mut order: Vec<usize> = (0..pts.len()).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        order.truncate(s.max_points);
        order.sort_unstable();
        idx = order.iter().map(|&i| idx[i]).collect();
        pts = order.iter().map(|&i| pts[i]).collect();
    }
    Ok((idx, pts))
}
