//! The CoFiNet engine: a [`Registrar`] resident on its device. The pyramid (before) and RANSAC (after) run
//! as [`CpuStages`] on the pipeline's CPU threads, so they overlap the network of neighbouring requests.

use super::{CpuStages, Engine, EngineError, EngineInfo, EngineOutput, RegisterInput, RegisterOutput};
use crate::Config;
use cofinet_geometry::cloud::se3;
use cofinet_network::backend::{DeviceChoice, select};
use cofinet_protocol::{Estimator, FixedText, Preset, RegisterOptions, ResponseFlags, ResponseHeader};
use cofinet_registrar::{MatchOutput, PreparedPair, Registrar, RegistrarError, RegistrarSettings, Registration};
use nalgebra::Matrix4;
use std::path::PathBuf;
use std::sync::Arc;

/// The weights the project ships (`weights/`, float32), compiled into the binary: a copied or installed
/// service has them without any file.
pub const EMBEDDED_WEIGHTS: &[u8] = include_bytes!("../../../weights/cofinet-indoor-light.safetensors");
/// How [`EMBEDDED_WEIGHTS`] are named in logs and in the status.
pub const EMBEDDED_NAME: &str = "embedded cofinet-indoor-light";
/// The file in the repository that [`EMBEDDED_WEIGHTS`] hold.
pub const SHIPPED_WEIGHTS: &str = "weights/cofinet-indoor-light.safetensors";
/// Preset of the shipped weights.
pub const SHIPPED_PRESET: Preset = Preset::IndoorLight;

/// Which weights the engine loads.
enum Weights {
    File(PathBuf),
    Embedded,
}

/// CoFiNet behind the service.
pub struct ModelEngine {
    registrar: Registrar,
    stages: Arc<ModelStages>,
    info: EngineInfo,
}

/// The CPU halves of a registration.
struct ModelStages {
    settings: RegistrarSettings,
}

impl ModelEngine {
    /// Picks the device, loads the weights once and keeps them resident.
    pub fn load(config: &Config) -> Result<Self, EngineError> {
        // --weights / the config, else $COFINET_WEIGHTS, else the embedded copy.
        let from_env = std::env::var_os("COFINET_WEIGHTS").filter(|p| !p.is_empty()).map(PathBuf::from);
        let weights = match (&config.weights, from_env) {
            (Some(w), _) => Weights::File(w.clone()),
            (None, Some(w)) => Weights::File(w),
            (None, None) => Weights::Embedded,
        };
        // The preset goes with the weights: the embedded ones know only theirs; a file, the one asked for
        // (the reference's 3DMatch preset by default).
        let preset = match (&weights, config.preset) {
            (_, Some(p)) => p,
            (Weights::File(_), None) => Preset::IndoorThreeDMatch,
            (Weights::Embedded, None) => SHIPPED_PRESET,
        };
        if matches!(weights, Weights::Embedded) && preset != SHIPPED_PRESET {
            return Err(EngineError::Unavailable(format!(
                "preset {preset} without weights: the embedded weights are trained for {SHIPPED_PRESET} only; give --weights (or COFINET_WEIGHTS) with the preset"
            )));
        }
        let settings = RegistrarSettings::preset(preset);
        let choice: DeviceChoice = config.device.parse().map_err(|e| EngineError::Unavailable(format!("{e}")))?;
        let device = select(choice).map_err(|e| EngineError::Unavailable(e.to_string()))?;
        let (registrar, name) = match &weights {
            Weights::File(path) => (Registrar::new(settings.clone(), path, &device.device), path.display().to_string()),
            Weights::Embedded => (
                Registrar::from_safetensors_bytes(settings.clone(), EMBEDDED_WEIGHTS, EMBEDDED_NAME, &device.device),
                EMBEDDED_NAME.to_string(),
            ),
        };
        let registrar = registrar.map_err(|e| EngineError::Unavailable(e.to_string()))?;
        tracing::info!(weights = %name, preset = %preset, device = %device.description, "model engine ready");
        let info =
            EngineInfo { name: "model".into(), device: device.description, weights: format!("{name} ({preset})") };
        Ok(Self { registrar, stages: Arc::new(ModelStages { settings }), info })
    }
}

fn rejected(e: RegistrarError) -> EngineError {
    match e {
        RegistrarError::InvalidInput(m) => EngineError::Rejected(m),
        other => EngineError::Failed(other.to_string()),
    }
}

impl ModelStages {
    /// The preset's settings with the request's overrides.
    fn settings_for(&self, options: &RegisterOptions) -> Result<RegistrarSettings, EngineError> {
        let mut s = self.settings.clone();
        match options.preset {
            None => {}
            Some(p) if Some(p) == s.preset => {}
            // An outdoor request to indoor weights that know the LiDAR scaling: register as LiDAR.
            Some(Preset::OutdoorKitti) if s.lidar_voxel.is_some() => s.lidar_always = true,
            Some(p) => {
                return Err(EngineError::Rejected(format!(
                    "this service runs the {} preset (its weights are trained for it); start a service with --preset {p} and matching --weights for it",
                    s.preset_name()
                )));
            }
        }
        if let Some(v) = options.voxel_size.filter(|v| *v > 0.0) {
            s.voxel_size = v;
        }
        if let Some(n) = options.samples.filter(|n| *n > 0) {
            s.samples = n as usize;
        }
        if let Some(m) = options.matches {
            s.matches = m;
        }
        match options.estimator {
            None => {}
            Some(Estimator::Ransac) => s.estimator = s.ransac_estimator(),
            Some(Estimator::Clique) => s.estimator = s.clique_estimator(),
        }
        match options.icp {
            Some(true) if s.icp.is_none() => s.icp = Some(s.default_icp()),
            Some(false) => s.icp = None,
            _ => {}
        }
        s.return_correspondences = options.return_correspondences;
        s.drop_invalid = options.drop_invalid;
        Ok(s)
    }
}

impl CpuStages for ModelStages {
    fn prepare(&self, input: &RegisterInput<'_>) -> Result<PreparedPair, EngineError> {
        let s = self.settings_for(&input.options)?;
        let prepared = s.prepare(input.src, input.tgt).map_err(rejected)?;
        Ok(match input.options.guess {
            Some(g) => prepared.with_guess(&se3::from_matrix(&Matrix4::from_row_slice(&g))),
            None => prepared,
        })
    }

    fn finish(
        &self,
        input: &RegisterInput<'_>,
        matches: Option<MatchOutput>,
        output: &mut RegisterOutput,
    ) -> Result<(), EngineError> {
        let prepared = prepared(input)?;
        let s = prepared.settings();
        let matches = matches.ok_or_else(|| {
            EngineError::Failed(format!("job {}: the device stage returned no correspondences", input.job_id))
        })?;
        // The estimator on each correspondence set, then ICP when the preset or the request asks for it.
        let reg = s.estimate_pose(prepared, &matches).map_err(rejected)?;
        tracing::debug!(
            job = input.job_id,
            request = input.request_id,
            confident = reg.confident(),
            inliers = reg.inliers,
            "pose estimated"
        );
        output.header = response_header(&reg);
        output.timings = reg.timings;
        output.correspondences = reg.correspondences.unwrap_or_default().into_iter().map(Into::into).collect();
        Ok(())
    }
}

/// The registration as the response header carries it, the one place the registrar's values meet the wire
/// (the server adds the request's id, its queue and service times, and the payload's correspondence count).
fn response_header(reg: &Registration) -> ResponseHeader {
    let count = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
    let rmse = reg.refinement.map_or(reg.inlier_rmse, |r| r.inlier_rmse);
    let m = reg.transform.to_homogeneous();
    ResponseHeader {
        transform: std::array::from_fn(|k| m[(k / 4, k % 4)]),
        inliers: count(reg.support.inliers),
        overlap: reg.support.overlap as f32,
        inlier_rmse: rmse as f32,
        confidence: reg.support.inlier_fraction as f32,
        flags: if reg.confident() { ResponseFlags::CONFIDENT } else { 0 }
            | if reg.support.geometric_agrees == Some(true) { ResponseFlags::GEOMETRIC_AGREES } else { 0 },
        message: FixedText::new(&reg.verdict.doubt().map(ToString::to_string).unwrap_or_default()),
        information: std::array::from_fn(|k| reg.information[(k / 6, k % 6)]),
        dropped: reg.dropped.map(count),
        pose_source: reg.pose_source as u32,
        clique: reg.support.clique.map_or(0, count),
        ..ResponseHeader::default()
    }
}

fn prepared<'a>(input: &RegisterInput<'a>) -> Result<&'a PreparedPair, EngineError> {
    input.prepared.ok_or_else(|| EngineError::Failed(format!("job {}: the prepare stage did not run", input.job_id)))
}

impl Engine for ModelEngine {
    fn describe(&self) -> EngineInfo {
        self.info.clone()
    }

    fn register(&mut self, input: &RegisterInput<'_>) -> Result<EngineOutput, EngineError> {
        // Direct callers (no pipeline) get the CPU stages run here, before and after.
        let local: Option<PreparedPair> =
            if input.prepared.is_none() { Some(self.stages.prepare(input)?) } else { None };
        let input = RegisterInput { prepared: input.prepared.or(local.as_ref()), ..*input };
        let prepared = prepared(&input)?;
        let m = self.registrar.run_network(prepared).map_err(rejected)?;
        tracing::debug!(job = input.job_id, request = input.request_id, correspondences = m.fine.len(), "network done");
        let mut output = RegisterOutput::default();
        if local.is_some() {
            self.stages.finish(&input, Some(m), &mut output)?;
            return Ok(output.into());
        }
        Ok(EngineOutput { output, matches: Some(m) })
    }

    fn cpu_stages(&self) -> Option<Arc<dyn CpuStages>> {
        Some(self.stages.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stages(preset: Preset) -> ModelStages {
        ModelStages { settings: RegistrarSettings::preset(preset) }
    }

    /// An outdoor request to the shipped indoor weights is registered as LiDAR (scaled to the 0.3 m voxel);
    /// an indoor request to an outdoor service is refused with what to do.
    #[test]
    fn outdoor_requests_to_indoor_weights_use_the_lidar_scale() {
        let outdoor = RegisterOptions { preset: Some(Preset::OutdoorKitti), ..Default::default() };
        let s = stages(SHIPPED_PRESET).settings_for(&outdoor).expect("outdoor request accepted");
        assert!(s.lidar_always);
        let plain = stages(SHIPPED_PRESET).settings_for(&RegisterOptions::default()).expect("default");
        assert!(!plain.lidar_always);
        let indoor = RegisterOptions { preset: Some(Preset::IndoorThreeDMatch), ..Default::default() };
        match stages(Preset::OutdoorKitti).settings_for(&indoor) {
            Err(EngineError::Rejected(m)) => assert!(m.contains("--preset indoor_3dmatch"), "{m}"),
            other => panic!("expected a rejection, got {other:?}"),
        }
        // The service's own preset by name, or by default; another indoor preset is refused, not mapped.
        let light = RegisterOptions { preset: Some(Preset::IndoorLight), ..Default::default() };
        assert!(stages(SHIPPED_PRESET).settings_for(&light).is_ok());
        assert!(matches!(stages(SHIPPED_PRESET).settings_for(&indoor), Err(EngineError::Rejected(_))));
    }
}
