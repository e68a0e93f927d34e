//! A folder of PLY pairs described by `pairs.json` (the layout of `shared/data`): entries with `name`, `src`,
//! `tgt` (paths relative to the folder), `T_src_to_tgt` (4x4 row-major, tgt = T src) and `kind`. Clouds are
//! voxelised once at load time.

use super::{PairSource, TrainPair};
use crate::error::DataError;
use cofinet::geometry::grid_subsample;
use nalgebra::Matrix4;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One `pairs.json` entry (other fields are ignored).
#[derive(Debug, Clone, Deserialize)]
pub struct FolderPair {
    /// Pair name.
    pub name: String,
    /// Source cloud, relative to the folder.
    pub src: String,
    /// Target cloud, relative to the folder.
    pub tgt: String,
    /// 4x4 row-major.
    #[serde(rename = "T_src_to_tgt")]
    pub t_src_to_tgt: [[f64; 4]; 4],
    /// indoor-rgbd | outdoor-lidar | object-scan.
    #[serde(default)]
    pub kind: String,
}

impl FolderPair {
    /// The ground truth as a matrix.
    pub fn gt(&self) -> Matrix4<f64> {
        Matrix4::from_fn(|r, c| self.t_src_to_tgt[r][c])
    }
}

/// Parses `dir/pairs.json`, keeping entries whose kind is in `kinds` (all when empty).
pub fn read_pairs_json(dir: &Path, kinds: &[String]) -> Result<Vec<FolderPair>, DataError> {
    let path = dir.join("pairs.json");
    let file = |m: String| DataError::File { path: path.clone(), message: m };
    let text = std::fs::read_to_string(&path).map_err(|e| file(e.to_string()))?;
    let all: Vec<FolderPair> = serde_json::from_str(&text).map_err(|e| file(format!("not a pairs.json list: {e}")))?;
    Ok(all.into_iter().filter(|p| kinds.is_empty() || kinds.iter().any(|k| k == &p.kind)).collect())
}

/// Reads and voxelises one cloud.
pub fn read_cloud(path: &Path, voxel: f32) -> Result<Vec<[f32; 3]>, DataError> {
    let pts = cofinet::io::read_points(path).map_err(|e| DataError::File { path: path.to_path_buf(), message: e.to_string() })?;
    Ok(if voxel > 0.0 { grid_subsample(&pts, voxel) } else { pts })
}

/// All pairs of a folder, loaded and voxelised up front.
#[derive(Debug, Clone)]
pub struct FolderSource {
    dir: PathBuf,
    pairs: Vec<TrainPair>,
}

impl FolderSource {
    /// Loads `dir/pairs.json` (kinds filter, empty = all) and voxelises every cloud at `voxel`.
    pub fn open(dir: &Path, kinds: &[String], voxel: f32) -> Result<Self, DataError> {
        let entries = read_pairs_json(dir, kinds)?;
        if entries.is_empty() {
            return Err(DataError::Empty(format!("{}: no pair of kinds {kinds:?}", dir.display())));
        }
        let pairs = entries
            .iter()
            .map(|e| Ok(TrainPair { name: e.name.clone(), src: read_cloud(&dir.join(&e.src), voxel)?, tgt: read_cloud(&dir.join(&e.tgt), voxel)?, gt: e.gt() }))
            .collect::<Result<Vec<_>, DataError>>()?;
        Ok(Self { dir: dir.to_path_buf(), pairs })
    }

    /// The loaded pairs.
    pub fn pairs(&self) -> &[TrainPair] {
        &self.pairs
    }
}

impl PairSource for FolderSource {
    fn len(&self) -> Option<usize> {
        Some(self.pairs.len())
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let n = self.pairs.len().max(1) as u64;
        self.pairs.get((index % n) as usize).cloned().ok_or_else(|| DataError::Empty(self.dir.display().to_string()))
    }

    fn describe(&self) -> String {
        format!("{} pairs from {}", self.pairs.len(), self.dir.display())
    }
}
