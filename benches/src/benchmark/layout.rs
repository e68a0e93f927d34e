//! The benchmark's folder: `fragments/<scene>/cloud_bin_<i>.ply` and, per benchmark, `<benchmark>/<scene>/`
//! with `gt.log` (the pairs and their true poses) and `gt.info` (each pair's information matrix).

use crate::error::BenchError;
use cofinet_geometry::cloud::se3;
use nalgebra::{Isometry3, Matrix6};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The two benchmarks of the 3DMatch test scenes: pairs with more than 30 % overlap, and 10-30 %.
pub const BENCHMARKS: [&str; 2] = ["3DMatch", "3DLoMatch"];

/// One pair of `gt.log`: fragment `src` (its `j`) registered onto fragment `tgt` (its `i`).
#[derive(Debug, Clone)]
pub struct Pair {
    /// The source fragment (`j`).
    pub src: usize,
    /// The target fragment (`i`).
    pub tgt: usize,
    /// Fragments in the scene (the third number of a record).
    pub n_fragments: usize,
    /// `tgt = T src`.
    pub gt: Isometry3<f64>,
    /// The pair's information matrix (`gt.info`), when the file has the pair.
    pub info: Option<Matrix6<f64>>,
}

impl Pair {
    /// Whether the benchmark scores the pair: fragments that are not neighbours in the sequence (j - i > 1).
    pub fn scored(&self) -> bool {
        self.src > self.tgt + 1
    }
}

/// One scene of one benchmark.
#[derive(Debug, Clone)]
pub struct Scene {
    /// `3DMatch` or `3DLoMatch`.
    pub benchmark: &'static str,
    /// The scene's folder name.
    pub name: String,
    /// The folder of its `gt.log` (and of other est.logs kept beside it).
    pub dir: PathBuf,
    /// The folder of its fragments.
    pub fragments: PathBuf,
    /// The pairs, in `gt.log` order.
    pub pairs: Vec<Pair>,
}

impl Scene {
    /// The fragment file of `id`.
    pub fn fragment(&self, id: usize) -> PathBuf {
        self.fragments.join(format!("cloud_bin_{id}.ply"))
    }

    /// `<benchmark>/<scene>`: where this scene's files sit below a benchmark folder or a results folder.
    pub fn key(&self) -> PathBuf {
        Path::new(self.benchmark).join(&self.name)
    }
}

/// Every scene of both benchmarks under `dir` whose name contains `only` (all when `None`), in name order.
pub fn scenes(dir: &Path, only: Option<&str>) -> Result<Vec<Scene>, BenchError> {
    let data = |m: String| BenchError::Data(m);
    let mut out = Vec::new();
    for benchmark in BENCHMARKS {
        let root = dir.join(benchmark);
        let Ok(entries) = std::fs::read_dir(&root) else { continue };
        let mut names: Vec<String> = entries
            .flatten()
            .filter(|e| e.path().join("gt.log").is_file())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| only.is_none_or(|o| n.contains(o)))
            .collect();
        names.sort();
        for name in names {
            let scene_dir = root.join(&name);
            let log = cofinet_io::read_gt_log(scene_dir.join("gt.log")).map_err(|e| data(e.to_string()))?;
            let info_path = scene_dir.join("gt.info");
            let info: BTreeMap<(usize, usize), Matrix6<f64>> = match info_path.is_file() {
                true => cofinet_io::read_gt_info(&info_path)
                    .map_err(|e| data(e.to_string()))?
                    .into_iter()
                    .map(|e| ((e.tgt(), e.src()), e.information))
                    .collect(),
                false => BTreeMap::new(),
            };
            let pairs = log
                .iter()
                .map(|e| Pair {
                    src: e.src(),
                    tgt: e.tgt(),
                    n_fragments: e.n_fragments,
                    gt: se3::from_matrix(&e.transform),
                    info: info.get(&(e.tgt(), e.src())).copied(),
                })
                .collect();
            let fragments = dir.join("fragments").join(&name);
            if !fragments.is_dir() {
                return Err(data(format!("{}: no fragments folder for {}", fragments.display(), scene_dir.display())));
            }
            out.push(Scene { benchmark, name, dir: scene_dir, fragments, pairs });
        }
    }
    if out.is_empty() {
        return Err(data(format!(
            "{}: no <3DMatch|3DLoMatch>/<scene>/gt.log{}",
            dir.display(),
            only.map(|o| format!(" for a scene matching {o:?}")).unwrap_or_default()
        )));
    }
    Ok(out)
}
