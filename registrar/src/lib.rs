//! # cofinet-registrar
//!
//! The registration pipeline around the network (`cofinet-network`), on the geometry of `cofinet-geometry`.
//!
//! The one call for library users, `Registrar::register(&src, &tgt)`, and the three stages it wires, each a
//! method returning a value the next one takes (the service runs them on three threads):
//!
//! 1. [`Registrar::prepare`] (CPU): scale, checks, voxel grid, cap, pyramid -> [`PreparedPair`];
//! 2. [`Registrar::run_network`] (device): CoFiNet on the pyramid -> [`MatchOutput`] (correspondences
//!    with c_global);
//! 3. [`Registrar::estimate_pose`] (CPU): sampling, RANSAC, ICP, verdict -> [`Registration`].
//!
//! Input handling follows the reference (voxelise to the preset's cell, cap the point count
//! deterministically) and refuses clouds whose scale does not fit the preset; a pair that does not
//! register is a [`Registration`] whose [`Verdict`] says why, not an error.

pub mod calibration;
mod error;
mod pose;
mod prepare;
mod result;
mod settings;
mod verdict;

/// The choices and values a registration shares with the wire, one type each.
pub use cofinet_vocab::{Correspondence, Estimator, MatchSource, PoseSource, Preset};
pub use error::RegistrarError;
pub use prepare::PreparedPair;
pub use result::{Refinement, Registration};
pub use settings::{LIDAR_ABOVE_M, LIDAR_BELOW_M, OBJECT_BELOW_M, PoseEstimator, RegistrarSettings, scene_scale};
pub use verdict::{ConfidenceRule, Doubt, Support, Verdict};

use burn::prelude::*;
use cofinet_network::checkpoint::load;
use cofinet_network::layers::{MAX_BUFFER_BYTES, host_fast_path};
use cofinet_network::network::CoFiNet;
pub use cofinet_network::pipeline::MatchOutput;
use cofinet_network::pipeline::{MAX_DEVICE_POINTS, match_pyramid};
use std::path::Path;
use std::time::Instant;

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

    /// Builds the network on `device` with weights held in memory (project safetensors, float32 or
    /// float16), e.g. ones embedded in the binary; `name` names them in errors.
    pub fn from_safetensors_bytes(
        settings: RegistrarSettings,
        bytes: &[u8],
        name: &str,
        device: &Device,
    ) -> Result<Self, RegistrarError> {
        let model = CoFiNet::new(&settings.model, settings.seed, device);
        let model = cofinet_network::checkpoint::load_safetensors_bytes(model, bytes, Path::new(name))?;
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
        let prepared = self.prepare(src, tgt)?;
        let matches = self.run_network(&prepared)?;
        let mut reg = self.estimate_pose(&prepared, &matches)?;
        reg.timings.total = t.elapsed().as_micros() as u64;
        Ok(reg)
    }

    /// Registers `src` onto `tgt` from an initial estimate `guess` of the transform (source into target,
    /// metres): the guess refined by ICP and the learned matcher's pose compete, the one with the larger
    /// overlap is returned and [`Registration::pose_source`] says which.
    pub fn register_from(
        &self,
        src: &[[f32; 3]],
        tgt: &[[f32; 3]],
        guess: &nalgebra::Isometry3<f64>,
    ) -> Result<Registration, RegistrarError> {
        let t = Instant::now();
        let prepared = self.prepare(src, tgt)?.with_guess(guess);
        let matches = self.run_network(&prepared)?;
        let mut reg = self.estimate_pose(&prepared, &matches)?;
        reg.timings.total = t.elapsed().as_micros() as u64;
        Ok(reg)
    }

    /// Stage 1 with the registrar's settings (see [`RegistrarSettings::prepare`]).
    pub fn prepare(&self, src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<PreparedPair, RegistrarError> {
        self.settings.prepare(src, tgt)
    }

    /// Stage 2, the device part: the network on a prepared pair, with the pair's geometric correspondences
    /// (when its preset uses them) found beside it on the CPU.
    pub fn run_network(&self, prepared: &PreparedPair) -> Result<MatchOutput, RegistrarError> {
        let (out, _) = rayon::join(|| self.network(prepared), || prepared.geometric().len());
        out
    }

    fn network(&self, prepared: &PreparedPair) -> Result<MatchOutput, RegistrarError> {
        let s = &self.settings;
        let n0 = prepared.pyramid.levels.first().map_or(0, |l| l.points.len());
        if n0 > MAX_DEVICE_POINTS && !host_fast_path(&self.device) {
            return Err(RegistrarError::InvalidInput(format!(
                "{n0} points at level 0 (both clouds) exceed the device path's {MAX_DEVICE_POINTS}: a (N, 256) float32 buffer must stay within {} MiB on the GPU; lower max_points",
                MAX_BUFFER_BYTES >> 20
            )));
        }
        let mut out = match_pyramid(&self.model, &prepared.pyramid, &s.matcher, &self.device);
        out.timings.pyramid = prepared.pyramid_us;
        if out.nodes[0] < 3 || out.nodes[1] < 3 {
            return Err(RegistrarError::InvalidInput(format!(
                "only {} src / {} tgt coarse nodes at the {} preset's {:.3} m node spacing: the clouds are too small for this preset (scale them or choose a smaller voxel)",
                out.nodes[0],
                out.nodes[1],
                s.preset_name(),
                s.matcher.pyramid.cell(s.matcher.pyramid.num_levels.saturating_sub(2))
            )));
        }
        Ok(out)
    }

    /// Stage 3 with the registrar's settings (see [`RegistrarSettings::estimate_pose`]).
    pub fn estimate_pose(
        &self,
        prepared: &PreparedPair,
        matches: &MatchOutput,
    ) -> Result<Registration, RegistrarError> {
        self.settings.estimate_pose(prepared, matches)
    }
}
