//! `cofinet-weights eval`: a pairs folder, a weights file, per-pair and summary IR / FMR / RR / RRE / RTE.

use crate::checkpoint::config_for_weights;
use crate::data::{FolderSource, ListSource, PairSource, TrainPair};
use crate::error::TrainError;
use crate::validate::{EvalSummary, PairResult, evaluate, registrar_settings};
use burn::prelude::*;
use cofinet_geometry::cloud::se3::{scale_points, scale_translation};
use cofinet_network::CoFiNet;
use cofinet_network::checkpoint::load;
use cofinet_registrar::{PoseEstimator, Preset, RegistrarSettings, scene_scale};
use serde::Serialize;
use std::path::Path;

/// The full evaluation result (what `--json` prints).
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// Weights evaluated.
    pub weights: String,
    /// Settings used: preset name, voxel, points cap.
    pub preset: String,
    /// Voxel size in metres.
    pub voxel: f32,
    /// Per pair.
    pub pairs: Vec<PairResult>,
    /// Over all pairs.
    pub summary: EvalSummary,
}

/// Settings for `weights`, as the service would register with them: with a checkpoint JSON next to the
/// weights, the inference preset of its training voxel (0.05 m: `indoor_light`, 0.025 m: `indoor_3dmatch`,
/// 0.3 m: `outdoor_kitti`) with the JSON's architecture, else its training-validation settings; without a
/// JSON the 3DMatch preset.
pub fn settings_for(weights: &Path, ransac_iters: Option<usize>) -> RegistrarSettings {
    let mut s = match config_for_weights(weights) {
        Some(cfg) => {
            let trained = registrar_settings(&cfg);
            let preset = Preset::ALL
                .iter()
                .map(|&p| RegistrarSettings::preset(p))
                .find(|p| (p.voxel_size - cfg.voxel).abs() < 1e-6);
            match preset {
                Some(p) => RegistrarSettings {
                    model: trained.model,
                    matcher: trained.matcher,
                    return_correspondences: true,
                    ..p
                },
                None => trained,
            }
        }
        None => RegistrarSettings::indoor_3dmatch(),
    };
    if let (Some(n), PoseEstimator::Ransac(r)) = (ransac_iters, &mut s.estimator) {
        r.max_iterations = n;
    }
    s
}

/// Loads the pairs of `dir` and the weights. Clouds are scaled by `scale` (e.g. 15 cm objects to room
/// size; the ground truth's translation scales with them) and voxelised at the settings' voxel.
/// With `info` (a reference pair list), `dir` is its data root and every listed pair is loaded.
pub fn load_inputs(
    weights: &Path,
    dir: &Path,
    info: Option<&Path>,
    kinds: &[String],
    settings: &RegistrarSettings,
    scale: f32,
) -> Result<(CoFiNet, Vec<TrainPair>), TrainError> {
    let model = load(CoFiNet::new(&settings.model, 0, &Device::flex()), weights)?;
    // A light pre-voxelisation only (a sixteenth of the voxel, in the clouds' own units): the registrar
    // voxelises itself, as the service does with raw clouds. An object scan (under 1 m once scaled by
    // `scale`) is pre-voxelised a sixteenth of the voxel the registrar will use on it after scaling it up, so
    // that it is not thinner here than the service would see it.
    let voxel = |points: &[[f32; 3]]| {
        // The registrar's own factor for a pair of two such clouds; LiDAR scans (scaled down) keep the plain one.
        let diag = cofinet_geometry::cloud::voxel::diagonal(points) * scale;
        let up = scene_scale(diag, diag, settings).max(1.0);
        settings.voxel_size / scale / up / 16.0
    };
    let pairs: Vec<TrainPair> = match info {
        Some(list) => {
            let source = ListSource::open(dir, list, settings.voxel_size / scale / 16.0, 0.0)?;
            (0..source.listed().len() as u64).map(|i| source.pair(i)).collect::<Result<_, _>>()?
        }
        None => FolderSource::open_with(dir, kinds, voxel)?.pairs().to_vec(),
    };
    let scaled = pairs
        .iter()
        .map(|p| TrainPair {
            name: p.name.clone(),
            src: scale_points(&p.src, scale),
            tgt: scale_points(&p.tgt, scale),
            gt: scale_translation(&p.gt, scale as f64),
        })
        .collect();
    Ok((model, scaled))
}

/// Runs the evaluation, calling `on_pair` after each pair.
pub fn run_eval(
    weights: &Path,
    model: CoFiNet,
    settings: RegistrarSettings,
    pairs: &[TrainPair],
    on_pair: impl FnMut(&PairResult),
) -> EvalReport {
    let (preset, voxel) = (settings.preset_name().to_string(), settings.voxel_size);
    let (pairs, summary) = evaluate(model, settings, pairs, on_pair);
    EvalReport { weights: weights.display().to_string(), preset, voxel, pairs, summary }
}

/// A plain-text table of the report.
pub fn format_table(r: &EvalReport) -> String {
    let mut out = format!(
        "{:<40} {:>7} {:>9} {:>9} {:>8} {:>6} {:>5} {:>7} {:>6}\n",
        "pair", "IR", "RRE(deg)", "RTE(m)", "RMSE(m)", "reg", "conf", "corr", "s"
    );
    let yes = |b: bool| if b { "yes" } else { "no" };
    for p in &r.pairs {
        out += &format!(
            "{:<40} {:>7.3} {:>9.2} {:>9.3} {:>8.3} {:>6} {:>5} {:>7} {:>6.1}{}\n",
            p.name,
            p.inlier_ratio,
            p.rre_deg,
            p.rte_m,
            p.rmse,
            yes(p.registered),
            yes(p.confident),
            p.correspondences,
            p.secs,
            p.error.as_ref().map(|e| format!("  ({e})")).unwrap_or_default()
        );
    }
    let s = &r.summary;
    let opt = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_else(|| "-".into());
    out += &format!(
        "\n{} pairs  IR {:.3}  FMR {:.3}  RR {:.3}  RRE {} deg  RTE {} m  (preset {}, voxel {} m)\n",
        s.pairs,
        s.inlier_ratio,
        s.fmr,
        s.rr,
        opt(s.rre_deg, 2),
        opt(s.rte_m, 3),
        r.preset,
        r.voxel
    );
    let flagged = r.pairs.iter().filter(|p| p.confident).count();
    let right = r.pairs.iter().filter(|p| p.confident && p.registered).count();
    let registered = r.pairs.iter().filter(|p| p.registered).count();
    out += &format!(
        "confident: {flagged} pairs, {right} of them registered (precision {}), {right} of the {registered} registered pairs flagged (recall {})\n",
        ratio(right, flagged),
        ratio(right, registered)
    );
    out
}

fn ratio(a: usize, b: usize) -> String {
    if b == 0 { "-".into() } else { format!("{:.2}", a as f64 / b as f64) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plain `cofinet-weights eval` on the shipped weights registers as the service does: their preset, with ICP.
    #[test]
    fn shipped_weights_evaluate_with_the_service_preset() {
        let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/cofinet-indoor-light.safetensors");
        let s = settings_for(&weights, None);
        let service = RegistrarSettings::indoor_light();
        assert_eq!((s.preset, s.voxel_size, s.max_points), (service.preset, service.voxel_size, service.max_points));
        assert_eq!((&s.icp, &s.estimator, &s.matcher), (&service.icp, &service.estimator, &service.matcher));
        assert_eq!(s.matches, service.matches);
        assert!(s.return_correspondences, "the metrics need the correspondences");
        // Weights without a JSON (e.g. an official .pth) get the 3DMatch preset.
        assert_eq!(settings_for(Path::new("best_3dmatch.pth"), None).preset, Some(Preset::IndoorThreeDMatch));
    }

    /// A 15 cm object scan keeps the density the registrar needs after scaling it up (a 3 mm pre-voxel
    /// would leave it a few hundred points), a room-sized cloud gets the plain sixteenth of the voxel.
    #[test]
    fn object_scans_are_pre_voxelised_at_their_own_scale() {
        use cofinet_io::{PlyFormat, write_ply};
        let dir = std::env::temp_dir().join(format!("cofinet-eval-object-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        // A 15 cm square sheet at 0.5 mm spacing (300 x 300 points) and a 1.2 m one at 1.5 mm (800 x 800).
        let sheet = |size: f32, n: usize| -> Vec<[f32; 3]> {
            (0..n * n).map(|i| [(i % n) as f32 * size / n as f32, (i / n) as f32 * size / n as f32, 0.0]).collect()
        };
        write_ply(dir.join("small.ply"), &sheet(0.15, 300), PlyFormat::BinaryLittleEndian).expect("ply");
        write_ply(dir.join("large.ply"), &sheet(1.2, 800), PlyFormat::BinaryLittleEndian).expect("ply");
        let id = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
        let json = format!(
            r#"[{{"name":"s","src":"small.ply","tgt":"small.ply","T_src_to_tgt":{id},"kind":"object-scan"}},{{"name":"l","src":"large.ply","tgt":"large.ply","T_src_to_tgt":{id},"kind":"object-scan"}}]"#
        );
        std::fs::write(dir.join("pairs.json"), json).expect("pairs.json");
        let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/cofinet-indoor-light.safetensors");
        let settings = settings_for(&weights, None);
        let (_, pairs) = load_inputs(&weights, &dir, None, &[], &settings, 1.0).expect("load");
        let _ = std::fs::remove_dir_all(&dir);
        // Small: scaled up 3.5 / 0.21 = 16.5x, pre-voxel 0.05 / 16.5 / 16 = 0.19 mm < spacing: every point.
        assert_eq!(pairs[0].src.len(), 90_000);
        // Large (diagonal 1.7 m, not an object): 0.05 / 16 = 3.1 mm cells, about (1.2 / 0.0031)^2 = 147k of 640k.
        assert!(pairs[1].src.len() < 200_000, "{}", pairs[1].src.len());
    }
}
