//! Bench inputs: the parity pair from ../shared when present, else a synthetic pair.

use cofinet_geometry::cloud::se3::{apply_all, random_rigid};
use rand::{RngExt, SeedableRng};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// A src/tgt pair and where it came from.
pub struct Pair {
    /// Source points.
    pub src: Vec<[f32; 3]>,
    /// Target points.
    pub tgt: Vec<[f32; 3]>,
    /// Description for the report.
    pub origin: String,
}

/// The reference folder, if present.
pub fn reference_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/cofinet");
    dir.join("parity_3dmatch.npz").exists().then_some(dir)
}

/// The parity pair (or a synthetic stand-in, said so in `origin`).
pub fn parity_pair() -> Result<Pair, String> {
    if let Some(dir) = reference_dir() {
        let npz = dir.join("parity_3dmatch.npz");
        let get = |name: &str| -> Result<Vec<[f32; 3]>, String> {
            let a = cofinet_io::read_npz_array(&npz, name).map_err(|e| e.to_string())?;
            a.to_points().ok_or_else(|| format!("{name} is not (N, 3)"))
        };
        return Ok(Pair {
            src: get("input_src_points")?,
            tgt: get("input_tgt_points")?,
            origin: "parity pair (3DMatch, ../shared)".into(),
        });
    }
    let p = cofinet_geometry::synth::make_pair(1, &cofinet_geometry::synth::PairSettings::default())
        .map_err(|e| e.to_string())?;
    let src = cofinet_geometry::cloud::grid_subsample(&p.src, 0.025);
    let tgt = cofinet_geometry::cloud::grid_subsample(&p.tgt, 0.025);
    Ok(Pair { src, tgt, origin: "synthetic room pair (../shared absent)".into() })
}

/// One pair of a request stream: two cloud files of ../shared/data, or a synthetic pair by seed.
#[derive(Debug, Clone)]
pub enum PairSpec {
    /// 3DMatch fragments listed in ../shared/data/pairs.json.
    File {
        /// The pair's name in pairs.json.
        name: String,
        /// Source cloud file.
        src: PathBuf,
        /// Target cloud file.
        tgt: PathBuf,
    },
    /// `cofinet_geometry::synth::make_pair(seed, default settings)`.
    Synthetic(u64),
}

/// ../shared/data, if present.
fn shared_data_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");
    dir.join("pairs.json").is_file().then_some(dir)
}

/// The stream's pairs: the 3DMatch pairs of ../shared/data/pairs.json, else eight synthetic room pairs.
/// The string says which.
pub fn stream_pairs() -> Result<(Vec<PairSpec>, String), String> {
    let Some(dir) = shared_data_dir() else {
        return Ok(((1..=8).map(PairSpec::Synthetic).collect(), "synthetic room pairs (../shared/data absent)".into()));
    };
    let path = dir.join("pairs.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let list: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let entries = list.as_array().ok_or_else(|| format!("{} is not a JSON array", path.display()))?;
    let mut specs = Vec::new();
    for e in entries {
        let field = |k: &str| e.get(k).and_then(|v| v.as_str());
        if let (Some(name), Some(src), Some(tgt)) = (field("name"), field("src"), field("tgt"))
            && name.starts_with("3dmatch")
        {
            specs.push(PairSpec::File { name: name.into(), src: dir.join(src), tgt: dir.join(tgt) });
        }
    }
    if specs.is_empty() {
        return Err(format!("{} lists no 3dmatch pair", path.display()));
    }
    let origin = format!("{} 3DMatch pairs of ../shared/data/pairs.json, full resolution", specs.len());
    Ok((specs, origin))
}

/// A shared, read-only cloud.
pub type Cloud = Arc<Vec<[f32; 3]>>;

/// A loaded pair of a request stream.
pub struct StreamPair {
    /// Name for the report.
    pub name: String,
    /// Source points.
    pub src: Cloud,
    /// Target points.
    pub tgt: Cloud,
}

/// Loads a pair; `cache` keeps clouds already read (fragments appear in several pairs).
pub fn load_pair(spec: &PairSpec, cache: &mut HashMap<PathBuf, Cloud>) -> Result<StreamPair, String> {
    match spec {
        PairSpec::File { name, src, tgt } => {
            let mut get = |p: &PathBuf| -> Result<Cloud, String> {
                if let Some(c) = cache.get(p) {
                    return Ok(c.clone());
                }
                let c = Arc::new(cofinet_io::read_points(p).map_err(|e| format!("{}: {e}", p.display()))?);
                cache.insert(p.clone(), c.clone());
                Ok(c)
            };
            Ok(StreamPair { name: name.clone(), src: get(src)?, tgt: get(tgt)? })
        }
        PairSpec::Synthetic(seed) => {
            let p = cofinet_geometry::synth::make_pair(*seed, &cofinet_geometry::synth::PairSettings::default())
                .map_err(|e| e.to_string())?;
            Ok(StreamPair { name: format!("synthetic seed {seed}"), src: Arc::new(p.src), tgt: Arc::new(p.tgt) })
        }
    }
}

/// 5000 correspondences: half true (1 cm noise) under a random rigid motion, half random pairs.
pub fn ransac_correspondences() -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    correspondences(5000, 2, 7)
}

/// `n` correspondences in a room-sized box, one in `every` an inlier of a random pose (1 cm noise), the rest
/// uniform.
pub fn correspondences(n: usize, every: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let t = random_rigid(&mut rng, 1.0);
    let src: Vec<[f32; 3]> = (0..n)
        .map(|_| [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(0.0..3.0)])
        .collect();
    let mut tgt = apply_all(&t, &src);
    for (i, p) in tgt.iter_mut().enumerate() {
        if i % every != 0 {
            *p = [rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0), rng.random_range(-1.0..4.0)];
        } else {
            for v in p.iter_mut() {
                *v += rng.random_range(-0.01..0.01);
            }
        }
    }
    (src, tgt)
}
