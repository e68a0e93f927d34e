//! Where training pairs come from: endless synthetic rooms, a folder of PLY pairs with `pairs.json` (or the
//! 3DMatch benchmark layout), fragment pairs of 3DMatch scenes with their poses, the reference's pair lists (`.pkl`) over its fragments, KITTI odometry
//! sequences, or pairs cut from single real scans. Every source is deterministic in the index.

mod crops;
mod folder;
mod fragments;
mod kitti;
mod list;
mod synthetic;

pub use crops::{CropSettings, CropSource};
pub use folder::{
    FolderPair, FolderSource, cloud_name, distinct_clouds, read_benchmark_layout, read_entries, read_pairs_json,
};
pub use fragments::{FragmentPair, FragmentSource, MIN_OVERLAP, choose_scenes, read_fragment_pose};
pub use kitti::{KittiSource, MIN_PAIR_DISTANCE_M};
pub use list::ListSource;
pub use synthetic::SyntheticSource;

use crate::error::DataError;
use nalgebra::Isometry3;

/// One registration pair with ground truth `tgt = gt * src` (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct TrainPair {
    /// For logs.
    pub name: String,
    /// Source points.
    pub src: Vec<[f32; 3]>,
    /// Target points.
    pub tgt: Vec<[f32; 3]>,
    /// Maps src into tgt.
    pub gt: Isometry3<f64>,
}

/// A cloud with its name (the file name without extension).
pub type NamedCloud = (String, Vec<[f32; 3]>);

/// A deterministic, indexable stream of pairs.
pub trait PairSource: Send + Sync {
    /// Number of distinct pairs; `None` for an endless source. Trainers wrap indices modulo this.
    fn len(&self) -> Option<usize>;
    /// Whether the source holds no pair (an endless one never is empty).
    fn is_empty(&self) -> bool {
        self.len() == Some(0)
    }
    /// The pair at `index` (the same index always gives the same pair).
    fn pair(&self, index: u64) -> Result<TrainPair, DataError>;
    /// One line for logs.
    fn describe(&self) -> String;
}

/// Pairs held in memory (tests, validation sets, single-pair overfitting).
#[derive(Debug, Clone)]
pub struct MemorySource {
    /// The pairs, cycled by index.
    pub pairs: Vec<TrainPair>,
}

impl PairSource for MemorySource {
    fn len(&self) -> Option<usize> {
        Some(self.pairs.len())
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let n = self.pairs.len().max(1) as u64;
        self.pairs.get((index % n) as usize).cloned().ok_or_else(|| DataError::Empty("memory source".into()))
    }

    fn describe(&self) -> String {
        format!("{} in-memory pairs", self.pairs.len())
    }
}

/// Interleaves several sources: index i takes pair i / n of source i % n (n sources).
pub struct MixedSource {
    /// The sources, in turn.
    pub sources: Vec<Box<dyn PairSource>>,
}

impl PairSource for MixedSource {
    fn len(&self) -> Option<usize> {
        None
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let n = self.sources.len().max(1) as u64;
        let source = self.sources.get((index % n) as usize).ok_or_else(|| DataError::Empty("mixed source".into()))?;
        let inner = index / n;
        let inner = source.len().map_or(inner, |l| inner % l.max(1) as u64);
        source.pair(inner)
    }

    fn describe(&self) -> String {
        let parts: Vec<String> = self.sources.iter().map(|s| s.describe()).collect();
        format!("interleaved: {}", parts.join(" | "))
    }
}
