//! A folder of pairs, in one of two layouts; clouds are voxelised once at load time.
//!
//! - `pairs.json` (the layout of `shared/data`): entries with `name`, `src`, `tgt` (paths relative to the
//!   folder), `T_src_to_tgt` (4x4 row-major, tgt = T src) and `kind`.
//! - The 3DMatch / 3DLoMatch benchmark: scene folders of fragments `cloud_bin_K.ply`, and per scene a
//!   `gt.log` either in the scene folder or in `<scene>-evaluation/` (the original's spelling
//!   `-evalution` too). Record `i j` maps fragment j into fragment i: src = j, tgt = i. Kind `indoor-rgbd`.

use super::{NamedCloud, PairSource, TrainPair};
use crate::error::DataError;
use cofinet_geometry::cloud::grid_subsample;
use cofinet_geometry::cloud::se3;
use nalgebra::Isometry3;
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
    /// The ground truth (the nearest rigid transform to the stored matrix).
    pub fn gt(&self) -> Isometry3<f64> {
        se3::from_rows(&self.t_src_to_tgt)
    }
}

/// Whether `kind` is among `kinds`; an empty list, or one of empty names only (`--kinds ""`), takes all.
fn wanted(kinds: &[String], kind: &str) -> bool {
    kinds.iter().all(|k| k.is_empty()) || kinds.iter().any(|k| k == kind)
}

/// Parses `dir/pairs.json`, keeping entries whose kind is in `kinds` (all when empty).
pub fn read_pairs_json(dir: &Path, kinds: &[String]) -> Result<Vec<FolderPair>, DataError> {
    let path = dir.join("pairs.json");
    let file = |m: String| DataError::File { path: path.clone(), message: m };
    let text = std::fs::read_to_string(&path).map_err(|e| file(e.to_string()))?;
    let all: Vec<FolderPair> = serde_json::from_str(&text).map_err(|e| file(format!("not a pairs.json list: {e}")))?;
    Ok(all.into_iter().filter(|p| wanted(kinds, &p.kind)).collect())
}

/// Reads and voxelises one cloud.
pub fn read_cloud(path: &Path, voxel: f32) -> Result<Vec<[f32; 3]>, DataError> {
    read_cloud_with(path, &|_: &[[f32; 3]]| voxel)
}

/// As [`read_cloud`], the voxel chosen from the raw points.
fn read_cloud_with(path: &Path, voxel: &impl Fn(&[[f32; 3]]) -> f32) -> Result<Vec<[f32; 3]>, DataError> {
    let pts = cofinet_io::read_points(path)
        .map_err(|e| DataError::File { path: path.to_path_buf(), message: e.to_string() })?;
    let v = voxel(&pts);
    Ok(if v > 0.0 { grid_subsample(&pts, v) } else { pts })
}

/// All pairs of a folder, loaded and voxelised up front.
#[derive(Debug, Clone)]
pub struct FolderSource {
    dir: PathBuf,
    pairs: Vec<TrainPair>,
}

/// The pairs of a 3DMatch-benchmark-layout folder (see the module docs), sorted by scene, as pairs.json
/// entries with paths relative to `dir`. Empty when `dir` holds no `gt.log`.
pub fn read_benchmark_layout(dir: &Path) -> Result<Vec<FolderPair>, DataError> {
    let file = |path: &Path, m: String| DataError::File { path: path.to_path_buf(), message: m };
    let mut logs: Vec<(String, PathBuf)> = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| file(dir, e.to_string()))?;
    for entry in entries.flatten() {
        let sub = entry.path();
        let log = sub.join("gt.log");
        if !log.is_file() {
            continue;
        }
        let name = entry.file_name().to_string_lossy().into_owned();
        let scene = name.trim_end_matches("-evaluation").trim_end_matches("-evalution").to_string();
        logs.push((scene, log));
    }
    logs.sort();
    let mut pairs = Vec::new();
    for (scene, log) in logs {
        let records = cofinet_io::read_gt_log(&log).map_err(|e| file(&log, e.to_string()))?;
        // Fragments sit in the scene folder, or next to gt.log.
        let frag_dir = if dir.join(&scene).is_dir() {
            scene.clone()
        } else {
            log.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        };
        for r in records {
            let t = r.transform;
            pairs.push(FolderPair {
                name: format!("3dmatch_{scene}_{:03}_to_{:03}", r.src(), r.tgt()),
                src: format!("{frag_dir}/cloud_bin_{}.ply", r.src()),
                tgt: format!("{frag_dir}/cloud_bin_{}.ply", r.tgt()),
                t_src_to_tgt: std::array::from_fn(|i| std::array::from_fn(|j| t[(i, j)])),
                kind: "indoor-rgbd".into(),
            });
        }
    }
    Ok(pairs)
}

/// The entries of `dir/pairs.json`, or else of the 3DMatch benchmark layout of `dir`, of the given kinds
/// (empty = all); an error when none is left.
pub fn read_entries(dir: &Path, kinds: &[String]) -> Result<Vec<FolderPair>, DataError> {
    let entries: Vec<FolderPair> = if dir.join("pairs.json").is_file() {
        read_pairs_json(dir, kinds)?
    } else {
        let all = read_benchmark_layout(dir)?;
        if all.is_empty() {
            return Err(DataError::Empty(format!(
                "{}: neither a pairs.json nor a 3DMatch benchmark layout (scene folders with gt.log)",
                dir.display()
            )));
        }
        all.into_iter().filter(|p| wanted(kinds, &p.kind)).collect()
    };
    if entries.is_empty() {
        return Err(DataError::Empty(format!("{}: no pair of kinds {kinds:?}", dir.display())));
    }
    Ok(entries)
}

/// A cloud's name for hold-out lists: its file name without the extension (`3dmatch_hotel3_cloud_bin_15`).
pub fn cloud_name(path: &str) -> String {
    Path::new(path).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| path.to_string())
}

/// The distinct clouds (sources and targets) of a folder's pairs, voxelised, in first-seen order, except the
/// ones named in `hold_out` (see [`cloud_name`]); every held-out name must name a cloud of the folder, so a
/// typo cannot leak a cloud into training.
pub fn distinct_clouds(
    dir: &Path,
    kinds: &[String],
    voxel: f32,
    hold_out: &[String],
) -> Result<Vec<NamedCloud>, DataError> {
    let entries = read_entries(dir, kinds)?;
    let mut paths: Vec<&str> = Vec::new();
    for e in &entries {
        for p in [e.src.as_str(), e.tgt.as_str()] {
            if !paths.contains(&p) {
                paths.push(p);
            }
        }
    }
    if let Some(unknown) = hold_out.iter().find(|h| !paths.iter().any(|p| cloud_name(p) == **h)) {
        let names: Vec<String> = paths.iter().map(|p| cloud_name(p)).collect();
        return Err(DataError::Empty(format!(
            "held-out cloud '{unknown}' is not a cloud of {} (clouds: {})",
            dir.display(),
            names.join(", ")
        )));
    }
    let kept: Vec<&str> = paths.into_iter().filter(|p| !hold_out.contains(&cloud_name(p))).collect();
    if kept.is_empty() {
        return Err(DataError::Empty(format!("{}: every cloud is held out", dir.display())));
    }
    kept.into_iter().map(|p| Ok((cloud_name(p), read_cloud(&dir.join(p), voxel)?))).collect()
}

impl FolderSource {
    /// Loads `dir/pairs.json`, or else the 3DMatch benchmark layout of `dir` (kinds filter, empty = all), and
    /// voxelises every cloud at `voxel`.
    pub fn open(dir: &Path, kinds: &[String], voxel: f32) -> Result<Self, DataError> {
        Self::open_with(dir, kinds, |_| voxel)
    }

    /// As [`Self::open`], with the voxel chosen per cloud from its raw points (0 = keep every point).
    pub fn open_with(dir: &Path, kinds: &[String], voxel: impl Fn(&[[f32; 3]]) -> f32) -> Result<Self, DataError> {
        let entries = read_entries(dir, kinds)?;
        let pairs = entries
            .iter()
            .map(|e| {
                Ok(TrainPair {
                    name: e.name.clone(),
                    src: read_cloud_with(&dir.join(&e.src), &voxel)?,
                    tgt: read_cloud_with(&dir.join(&e.tgt), &voxel)?,
                    gt: e.gt(),
                })
            })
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

#[cfg(test)]
mod tests {
    use super::*;
    use cofinet_io::{GtLogEntry, PlyFormat, write_gt_log, write_ply};
    use nalgebra::Matrix4;

    /// A two-fragment scene in the original benchmark's layout: fragments in `scene/`, gt.log in
    /// `scene-evalution/`; record "0 1" makes fragment 1 the source.
    /// `--kinds ""` (clap's empty default) takes every kind, like no list at all.
    #[test]
    fn an_empty_kind_list_or_empty_names_take_every_kind() {
        let k = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert!(wanted(&k(&[]), "object-scan") && wanted(&k(&[""]), "object-scan"));
        assert!(wanted(&k(&["indoor-rgbd", "object-scan"]), "object-scan"));
        assert!(!wanted(&k(&["indoor-rgbd"]), "object-scan") && !wanted(&k(&["indoor-rgbd", ""]), "outdoor-lidar"));
    }

    #[test]
    fn reads_the_3dmatch_benchmark_layout() {
        let root = std::env::temp_dir().join(format!("cofinet-bench-layout-{}", std::process::id()));
        let scene = root.join("7-scenes-demo");
        std::fs::create_dir_all(&scene).expect("scene dir");
        std::fs::create_dir_all(root.join("7-scenes-demo-evalution")).expect("evaluation dir");
        let a: Vec<[f32; 3]> = (0..50).map(|i| [i as f32 * 0.1, (i % 7) as f32 * 0.1, 0.0]).collect();
        let b: Vec<[f32; 3]> = a.iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect();
        write_ply(scene.join("cloud_bin_0.ply"), &a, PlyFormat::BinaryLittleEndian).expect("ply 0");
        write_ply(scene.join("cloud_bin_1.ply"), &b, PlyFormat::BinaryLittleEndian).expect("ply 1");
        let mut t = Matrix4::identity();
        t[(0, 3)] = -1.0;
        write_gt_log(
            root.join("7-scenes-demo-evalution/gt.log"),
            &[GtLogEntry { first: 0, second: 1, n_fragments: 2, transform: t }],
        )
        .expect("gt.log");
        let source = FolderSource::open(&root, &["indoor-rgbd".to_string()], 0.0).expect("benchmark layout");
        let p = &source.pairs()[0];
        assert_eq!(source.pairs().len(), 1);
        assert_eq!(p.name, "3dmatch_7-scenes-demo_001_to_000");
        assert_eq!((p.src.clone(), p.tgt.clone(), p.gt), (b, a, Isometry3::translation(-1.0, 0.0, 0.0)));
        // A folder with neither layout says so.
        let empty = root.join("empty");
        std::fs::create_dir_all(&empty).expect("empty dir");
        assert!(FolderSource::open(&empty, &[], 0.0).expect_err("no layout").to_string().contains("neither"));
        std::fs::remove_dir_all(&root).ok();
    }

    /// Crop clouds: every distinct cloud once, held-out ones never, and a held-out name that names no cloud
    /// is an error (a typo must not leak the cloud into training).
    #[test]
    fn distinct_clouds_skip_the_held_out_ones() {
        let dir = std::env::temp_dir().join(format!("cofinet-holdout-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        for (i, name) in ["a", "b", "c"].iter().enumerate() {
            let pts: Vec<[f32; 3]> = (0..20).map(|k| [k as f32 * 0.1, i as f32, 0.0]).collect();
            write_ply(dir.join(format!("{name}.ply")), &pts, PlyFormat::BinaryLittleEndian).expect("ply");
        }
        let id = "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]";
        let entry = |n: &str, s: &str, t: &str| {
            format!(r#"{{"name":"{n}","src":"{s}.ply","tgt":"{t}.ply","T_src_to_tgt":{id},"kind":"indoor-rgbd"}}"#)
        };
        std::fs::write(
            dir.join("pairs.json"),
            format!("[{},{},{}]", entry("ab", "a", "b"), entry("cb", "c", "b"), entry("ca", "c", "a")),
        )
        .expect("pairs.json");
        let names = |held: &[&str]| -> Vec<String> {
            let held: Vec<String> = held.iter().map(|s| s.to_string()).collect();
            distinct_clouds(&dir, &[], 0.0, &held).expect("clouds").into_iter().map(|c| c.0).collect()
        };
        assert_eq!(names(&[]), ["a", "b", "c"]);
        assert_eq!(names(&["b"]), ["a", "c"]);
        let e = distinct_clouds(&dir, &[], 0.0, &["d".to_string()]).expect_err("unknown held-out cloud");
        assert!(e.to_string().contains("'d'"), "{e}");
        assert!(distinct_clouds(&dir, &[], 0.0, &["a".into(), "b".into(), "c".into()]).is_err(), "all held out");
        std::fs::remove_dir_all(&dir).ok();
    }
}
