//! Stage 1, on the CPU before the device: the clouds brought to the scale the network knows, checked,
//! voxelised, capped, the KPConv pyramid built. The [`PreparedPair`] is a value to keep: the network and the
//! pose stages take it. The geometric (FPFH) correspondences, when the preset uses them, are found on first
//! use ([`PreparedPair::geometric`]): the network stage starts them beside the network, where the CPU has
//! room while the device (or a forward that does not fill every core) works.

use crate::error::RegistrarError;
use crate::settings::{RegistrarSettings, scene_scale};
use cofinet_geometry::cloud::se3::{scale_points, scale_translation};
use cofinet_geometry::cloud::{self, Pyramid, first_non_finite, grid_subsample_with_first, voxel};
use cofinet_geometry::features::{FeatureMatch, geometric_correspondences};
use cofinet_vocab::MatchSource;
use nalgebra::Isometry3;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;
use std::time::Instant;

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
    /// Points of the source and the target dropped for a non-finite coordinate.
    pub dropped: [usize; 2],
    /// An initial estimate of the transform in the prepared units (see [`Self::with_guess`]).
    pub guess: Option<Isometry3<f64>>,
    /// The FPFH correspondences and the time they took, once computed.
    geometric: OnceLock<(Vec<FeatureMatch>, u64)>,
    /// The settings the pair was prepared with, for the stages after it.
    settings: RegistrarSettings,
}

impl PreparedPair {
    /// The settings the pair was prepared with (the request's, resolved once): the pose stage takes the
    /// same ones.
    pub fn settings(&self) -> &RegistrarSettings {
        &self.settings
    }

    /// FPFH correspondences between the kept points (indices into `src` / `tgt`), computed on the first call
    /// (by whichever stage asks first; later calls wait for it); empty unless the preset's matches are
    /// geometric or both.
    pub fn geometric(&self) -> &[FeatureMatch] {
        &self.geometric_with_time().0
    }

    /// Time of the descriptors and their matching (they run beside the network: not on the critical path
    /// where the CPU has room); 0 when not computed yet.
    pub fn features_us(&self) -> u64 {
        self.geometric.get().map_or(0, |g| g.1)
    }

    fn geometric_with_time(&self) -> &(Vec<FeatureMatch>, u64) {
        self.geometric.get_or_init(|| {
            let t = Instant::now();
            let matches = match self.settings.matches {
                MatchSource::Learned => Vec::new(),
                MatchSource::Geometric | MatchSource::Both => {
                    geometric_correspondences(&self.src, &self.tgt, &self.settings.geometric)
                }
            };
            (matches, t.elapsed().as_micros() as u64)
        })
    }

    /// The pair with an initial estimate of the transform (source into target, the input's units), e.g. a
    /// motion prediction: the pose stage refines it by ICP beside the learned matcher's pose and keeps
    /// whichever fits the clouds better.
    pub fn with_guess(mut self, guess: &Isometry3<f64>) -> Self {
        self.guess = Some(self.to_prepared_units(guess));
        self
    }

    /// A transform of the input's units in the prepared (scaled) units: the translation times `scale`.
    pub fn to_prepared_units(&self, t: &Isometry3<f64>) -> Isometry3<f64> {
        scale_translation(t, self.scale as f64)
    }

    /// A transform of the prepared units in the input's: the translation divided by `scale`.
    pub fn to_input_units(&self, t: &Isometry3<f64>) -> Isometry3<f64> {
        scale_translation(t, 1.0 / self.scale as f64)
    }
}

/// Input points, borrowed as given or owned when scaled.
type Points<'a> = std::borrow::Cow<'a, [[f32; 3]]>;

impl RegistrarSettings {
    /// The CPU part before the device: checks, voxelisation, cap and pyramid. Needs no network, so it can run
    /// on another thread while the device works on the previous pair.
    pub fn prepare(&self, src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<PreparedPair, RegistrarError> {
        let t = Instant::now();
        // Step 0: points with a non-finite coordinate dropped (or the cloud refused), with the map back.
        let (n_src, n_tgt) = (src.len(), tgt.len());
        let (src, src_map) = finite_points("src", src, self.drop_invalid)?;
        let (tgt, tgt_map) = finite_points("tgt", tgt, self.drop_invalid)?;
        let dropped = [n_src - src.len(), n_tgt - tgt.len()];
        let (src, tgt) = (&src[..], &tgt[..]);
        // Step 1: object scans scaled up, LiDAR scans down, to the scale the network knows (one factor for both).
        // The extents are measured once here (a pass over every point) and scaled for the checks of `prepare`.
        let (src_diag, tgt_diag) = (voxel::diagonal(src), voxel::diagonal(tgt));
        let scale = scene_scale(src_diag, tgt_diag, self);
        let (src, tgt): (Points<'_>, Points<'_>) = if scale == 1.0 {
            (src.into(), tgt.into())
        } else {
            (scale_points(src, scale).into(), scale_points(tgt, scale).into())
        };
        // Step 2: checks, voxel grid, cap; then the pyramid.
        let (src_idx, src_pts) = prepare("src", &src, src_diag * scale, self, self.seed)?;
        let (tgt_idx, tgt_pts) = prepare("tgt", &tgt, tgt_diag * scale, self, self.seed.wrapping_add(1))?;
        let (src_idx, tgt_idx) = (to_input_indices(src_idx, src_map), to_input_indices(tgt_idx, tgt_map));
        let prepare_us = t.elapsed().as_micros() as u64;
        let t = Instant::now();
        let pyramid = Pyramid::build(&src_pts, &tgt_pts, &self.matcher.pyramid);
        let pyramid_us = t.elapsed().as_micros() as u64;
        // The geometric correspondences, when the preset uses them, are found on first use (with the
        // settings kept here).
        Ok(PreparedPair {
            src_idx,
            src: src_pts,
            tgt_idx,
            tgt: tgt_pts,
            pyramid,
            prepare_us,
            pyramid_us,
            scale,
            dropped,
            guess: None,
            geometric: OnceLock::new(),
            settings: self.clone(),
        })
    }
}

/// The finite points of a cloud and, when some were dropped, the input index of each kept one. With
/// `drop` false a non-finite point refuses the cloud, naming the point.
fn finite_points<'a>(
    name: &str,
    points: &'a [[f32; 3]],
    drop: bool,
) -> Result<(Points<'a>, Option<Vec<usize>>), RegistrarError> {
    match first_non_finite(points) {
        Some(first) if !drop => Err(RegistrarError::InvalidInput(format!(
            "{name}: point {first} has a non-finite coordinate {:?}",
            points[first]
        ))),
        _ => Ok(cloud::finite_points(points)),
    }
}

/// Indices into the finite points, as indices into the input.
fn to_input_indices(idx: Vec<usize>, map: Option<Vec<usize>>) -> Vec<usize> {
    match map {
        Some(m) => idx.into_iter().map(|i| m[i]).collect(),
        None => idx,
    }
}

/// Checks a cloud of finite points, voxelises it when denser than the preset's voxel and caps it. Returns the kept points and,
/// for each, its index in the input (for voxelised clouds: the first input point of its cell).
fn prepare(
    name: &str,
    points: &[[f32; 3]],
    diag: f32,
    s: &RegistrarSettings,
    seed: u64,
) -> Result<(Vec<usize>, Vec<[f32; 3]>), RegistrarError> {
    let bad = |m: String| Err(RegistrarError::InvalidInput(format!("{name}: {m}")));
    // Step 1: basic checks (every point is finite by now).
    if points.len() < 3 {
        return bad(format!("{} finite points; at least 3 are needed", points.len()));
    }
    // Step 2: the extent must fit the voxel size (catches millimetres vs metres).
    let v = s.voxel_size;
    if diag < 10.0 * v {
        return bad(format!(
            "the cloud spans only {diag:.4} m, {:.1} voxels of {v} m (preset {}): scale it to metres of a real scene or use a smaller voxel",
            diag / v,
            s.preset_name()
        ));
    }
    if diag > 20_000.0 * v {
        return bad(format!(
            "the cloud spans {diag:.1} m, {:.0} voxels of {v} m (preset {}): are the coordinates in millimetres? Scale by 0.001, or use the outdoor preset for LiDAR",
            diag / v,
            s.preset_name()
        ));
    }
    // Step 3: voxelise clouds denser than the voxel: those whose grid keeps at most half the points (a
    // surface sampled about 0.7 voxels apart or closer); pre-voxelised fragments pass through unchanged.
    let (kept, first) = grid_subsample_with_first(points, v);
    let (mut idx, mut pts): (Vec<usize>, Vec<[f32; 3]>) =
        if 2 * kept.len() <= points.len() { (first, kept) } else { ((0..points.len()).collect(), points.to_vec()) };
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
