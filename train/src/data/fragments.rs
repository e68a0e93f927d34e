//! Fragments of 3DMatch scenes with their poses in the scene: every ordered pair of fragments of one scene whose
//! overlap is above a floor, the kind of pair the paper trains on (Sec. 4.1: 3DMatch fragment pairs with their
//! ground truth from the scene reconstruction).
//!
//! Layout: `DIR/fragments/<scene>/cloud_bin_N.ply` with `cloud_bin_N.info.txt` beside each (a header line, then
//! the 4x4 pose P_N that maps the fragment into the scene). The pair (src j, tgt i) has ground truth
//! inv(P_i) P_j, as a `gt.log` record `i j`. Its overlap is the fraction of the voxelised src points with a tgt
//! point within the overlap radius under that ground truth. Both directions of a fragment pair are pairs.
//!
//! Scenes are chosen by name (a substring of exactly one scene folder, e.g. `redkitchen`), so that a training
//! run and its validation name disjoint scenes.

use super::{PairSource, TrainPair};
use crate::error::DataError;
use cofinet_geometry::cloud::grid_subsample;
use cofinet_geometry::cloud::se3::{apply_all, from_matrix};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Matrix4};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The least overlap of a training pair (3DLoMatch's floor).
pub const MIN_OVERLAP: f64 = 0.1;

/// One fragment: its scene, index, voxelised points (fragment frame) and pose in the scene.
#[derive(Debug, Clone)]
struct Fragment {
    scene: String,
    index: usize,
    points: Vec<[f32; 3]>,
    pose: Isometry3<f64>,
}

/// An ordered pair of fragments of one scene (indices into the fragment list).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FragmentPair {
    /// Source fragment (list index).
    src: usize,
    /// Target fragment (list index).
    tgt: usize,
    /// Overlap of the source with the target.
    pub overlap: f64,
}

/// The fragment pairs of some scenes, clouds held in memory.
#[derive(Debug, Clone)]
pub struct FragmentSource {
    dir: PathBuf,
    fragments: Vec<Fragment>,
    pairs: Vec<FragmentPair>,
    min_overlap: f64,
}

/// The scene folders under `DIR/fragments` that `names` choose: each name must be a substring of exactly one.
pub fn choose_scenes(dir: &Path, names: &[String]) -> Result<Vec<String>, DataError> {
    let root = dir.join("fragments");
    let err = |m: String| DataError::File { path: root.clone(), message: m };
    let mut all: Vec<String> = std::fs::read_dir(&root)
        .map_err(|e| err(e.to_string()))?
        .flatten()
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    all.sort();
    let mut chosen = Vec::new();
    for name in names.iter().filter(|n| !n.is_empty()) {
        let hits: Vec<&String> = all.iter().filter(|s| s.contains(name.as_str())).collect();
        match hits.as_slice() {
            [one] => chosen.push((*one).clone()),
            [] => return Err(err(format!("no scene folder matches {name:?} (scenes: {})", all.join(", ")))),
            many => return Err(err(format!("{name:?} matches several scenes: {many:?}"))),
        }
    }
    if chosen.is_empty() {
        return Err(DataError::Empty(format!("{}: no scene named (give --scenes)", root.display())));
    }
    Ok(chosen)
}

/// Parses a `cloud_bin_N.info.txt`: a header line, then the 4x4 pose, row-major.
pub fn read_fragment_pose(path: &Path) -> Result<Isometry3<f64>, DataError> {
    let err = |m: String| DataError::File { path: path.to_path_buf(), message: m };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let values: Vec<f64> = text
        .lines()
        .skip(1)
        .flat_map(str::split_whitespace)
        .map(|t| t.parse::<f64>().map_err(|_| err(format!("not a number: {t:?}"))))
        .collect::<Result<_, _>>()?;
    if values.len() != 16 {
        return Err(err(format!("{} numbers after the header, a 4x4 pose has 16", values.len())));
    }
    Ok(from_matrix(&Matrix4::from_row_slice(&values)))
}

/// The fragments of one scene folder, sorted by index, voxelised at `voxel` (0 = as read).
fn read_scene(folder: &Path, scene: &str, voxel: f32) -> Result<Vec<Fragment>, DataError> {
    let err = |m: String| DataError::File { path: folder.to_path_buf(), message: m };
    let mut indices: Vec<usize> = std::fs::read_dir(folder)
        .map_err(|e| err(e.to_string()))?
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("cloud_bin_")?.strip_suffix(".ply")?.parse().ok()
        })
        .collect();
    indices.sort_unstable();
    indices
        .par_iter()
        .map(|&index| {
            let ply = folder.join(format!("cloud_bin_{index}.ply"));
            let raw = cofinet_io::read_points(&ply)
                .map_err(|e| DataError::File { path: ply.clone(), message: e.to_string() })?;
            let points = if voxel > 0.0 { grid_subsample(&raw, voxel) } else { raw };
            let pose = read_fragment_pose(&folder.join(format!("cloud_bin_{index}.info.txt")))?;
            Ok(Fragment { scene: scene.to_string(), index, points, pose })
        })
        .collect()
}

/// Axis-aligned bounds of points in the scene frame, grown by `margin`.
fn bounds(points: &[[f32; 3]], margin: f32) -> [[f32; 3]; 2] {
    let mut b = [[f32::INFINITY; 3], [f32::NEG_INFINITY; 3]];
    for p in points {
        for a in 0..3 {
            b[0][a] = b[0][a].min(p[a] - margin);
            b[1][a] = b[1][a].max(p[a] + margin);
        }
    }
    b
}

/// Fraction of `src` (scene frame) with a point of `tgt_tree` within sqrt(`r2`).
fn overlap(src: &[[f32; 3]], tgt_tree: &ImmutableKdTree<f32, 3>, r2: f32) -> f64 {
    let hits = src
        .iter()
        .filter(|q| tgt_tree.query(q).nearest_one::<SquaredEuclidean<f32>>().execute().distance <= r2)
        .count();
    hits as f64 / src.len().max(1) as f64
}

/// Every ordered pair (src j, tgt i), i != j, of the fragments of one scene at `first..last`, with its overlap
/// at `radius`, kept when the overlap is above `min_overlap`.
fn scene_pairs(
    fragments: &[Fragment],
    first: usize,
    radius: f32,
    min_overlap: f64,
) -> Result<Vec<FragmentPair>, DataError> {
    let world: Vec<Vec<[f32; 3]>> = fragments.par_iter().map(|f| apply_all(&f.pose, &f.points)).collect();
    let boxes: Vec<[[f32; 3]; 2]> = world.iter().map(|w| bounds(w, radius)).collect();
    let trees: Vec<ImmutableKdTree<f32, 3>> = world
        .par_iter()
        .map(|w| ImmutableKdTree::new_from_slice(w).map_err(|e| DataError::Empty(format!("kd-tree: {e}"))))
        .collect::<Result<_, _>>()?;
    let meet = |a: &[[f32; 3]; 2], b: &[[f32; 3]; 2]| (0..3).all(|k| a[0][k] <= b[1][k] && b[0][k] <= a[1][k]);
    let n = fragments.len();
    let r2 = radius * radius;
    Ok((0..n * n)
        .into_par_iter()
        .filter(|&k| k / n != k % n && !world[k / n].is_empty() && !world[k % n].is_empty())
        .filter(|&k| meet(&boxes[k / n], &boxes[k % n]))
        .filter_map(|k| {
            let (src, tgt) = (k / n, k % n);
            let o = overlap(&world[src], &trees[tgt], r2);
            (o > min_overlap).then_some(FragmentPair { src: first + src, tgt: first + tgt, overlap: o })
        })
        .collect())
}

impl FragmentSource {
    /// The fragment pairs of `scenes` (see [`choose_scenes`]) under `dir` with overlap above `min_overlap`
    /// at `radius` metres; fragments voxelised at `voxel`.
    pub fn open(dir: &Path, scenes: &[String], voxel: f32, radius: f32, min_overlap: f64) -> Result<Self, DataError> {
        let mut fragments = Vec::new();
        let mut pairs = Vec::new();
        for scene in choose_scenes(dir, scenes)? {
            let frags = read_scene(&dir.join("fragments").join(&scene), &scene, voxel)?;
            pairs.extend(scene_pairs(&frags, fragments.len(), radius, min_overlap)?);
            fragments.extend(frags);
        }
        if pairs.is_empty() {
            return Err(DataError::Empty(format!(
                "{}: no fragment pair of {scenes:?} overlaps more than {min_overlap}",
                dir.display()
            )));
        }
        Ok(Self { dir: dir.to_path_buf(), fragments, pairs, min_overlap })
    }

    /// The pairs, ordered by scene, then source, then target (until [`Self::shuffled`]).
    pub fn pairs(&self) -> &[FragmentPair] {
        &self.pairs
    }

    /// The same pairs in an order drawn from `seed`, so that consecutive steps see unrelated pairs.
    pub fn shuffled(mut self, seed: u64) -> Self {
        self.pairs.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        self
    }

    /// The scene and fragment indices (src, tgt) of a pair.
    pub fn indices(&self, pair: &FragmentPair) -> (&str, usize, usize) {
        let (s, t) = (&self.fragments[pair.src], &self.fragments[pair.tgt]);
        (&s.scene, s.index, t.index)
    }

    /// `count` pairs spread evenly over the list (all when it holds fewer): a fixed validation set.
    pub fn spread(&self, count: usize) -> Result<Vec<TrainPair>, DataError> {
        let n = self.pairs.len();
        let count = count.min(n);
        (0..count).map(|k| self.pair((k * n / count.max(1)) as u64)).collect()
    }
}

impl PairSource for FragmentSource {
    fn len(&self) -> Option<usize> {
        Some(self.pairs.len())
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let p = &self.pairs[(index % self.pairs.len().max(1) as u64) as usize];
        let (src, tgt) = (&self.fragments[p.src], &self.fragments[p.tgt]);
        Ok(TrainPair {
            name: format!("3dmatch_{}_{:03}_to_{:03}", src.scene, src.index, tgt.index),
            src: src.points.clone(),
            tgt: tgt.points.clone(),
            gt: tgt.pose.inverse() * src.pose,
        })
    }

    fn describe(&self) -> String {
        let mut scenes: Vec<&str> = self.fragments.iter().map(|f| f.scene.as_str()).collect();
        scenes.dedup();
        format!(
            "{} fragment pairs (overlap > {}) of {} fragments of {} in {}",
            self.pairs.len(),
            self.min_overlap,
            self.fragments.len(),
            scenes.join(", "),
            self.dir.display()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cofinet_geometry::cloud::se3::same_pose;

    /// A scene of two fragments cut from one wall, posed in the scene: the pair's ground truth maps the src
    /// points onto the tgt points, the overlap is the shared share, and a name matching no scene is an error.
    #[test]
    fn ground_truth_and_overlap_of_two_posed_fragments() {
        let dir = std::env::temp_dir().join(format!("cofinet-fragments-{}", std::process::id()));
        let scene = dir.join("fragments/scene-a");
        std::fs::create_dir_all(&scene).expect("dirs");
        // The wall in the scene: x in [0, 4), y in [0, 2), 0.05 m apart; fragment 0 holds x < 3, fragment 1 x >= 1.
        let wall: Vec<[f32; 3]> =
            (0..80 * 40).map(|k| [(k % 80) as f32 * 0.05, (k / 80) as f32 * 0.05, 0.01 * (k % 3) as f32]).collect();
        let poses =
            [Isometry3::translation(0.2, -0.1, 0.3), Isometry3::new([1.0, 2.0, 0.0].into(), [0.1, 0.5, -0.2].into())];
        let parts = [
            wall.iter().filter(|p| p[0] < 3.0).copied().collect::<Vec<_>>(),
            wall.iter().filter(|p| p[0] >= 1.0).copied().collect(),
        ];
        for (k, (pose, part)) in poses.iter().zip(&parts).enumerate() {
            let local = apply_all(&pose.inverse(), part);
            let ply = cofinet_io::encode_ply(&local, cofinet_io::PlyFormat::BinaryLittleEndian);
            std::fs::write(scene.join(format!("cloud_bin_{k}.ply")), ply).expect("write");
            let m = pose.to_homogeneous();
            let rows: String =
                (0..4).map(|r| format!("{} {} {} {}\n", m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)])).collect();
            std::fs::write(scene.join(format!("cloud_bin_{k}.info.txt")), format!("scene-a\tseq\t{k}\n{rows}"))
                .expect("write");
        }
        let source = FragmentSource::open(&dir, &["a".into()], 0.0, 0.03, MIN_OVERLAP).expect("open");
        assert_eq!(source.len(), Some(2), "{}", source.describe());
        for k in 0..2 {
            let pair = source.pair(k).expect("pair");
            let tgt = ImmutableKdTree::<f32, 3>::new_from_slice(&pair.tgt).expect("tree");
            let on = overlap(&apply_all(&pair.gt, &pair.src), &tgt, 1e-6);
            // Each fragment holds 60 of the wall's 80 columns, 40 of them shared.
            let expected = 2.0 / 3.0;
            assert!((on - expected).abs() < 0.02, "{}: {on}", pair.name);
            assert!((source.pairs()[k as usize].overlap - expected).abs() < 0.02);
        }
        let err = FragmentSource::open(&dir, &["kitchen".into()], 0.0, 0.03, MIN_OVERLAP).expect_err("no scene");
        assert!(err.to_string().contains("scene-a"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// On the benchmark's own scene, at the training voxel and tau_p, the poses give the gt.log transforms,
    /// and the pairs above the floor hold the benchmark's 3DMatch and 3DLoMatch pairs.
    #[test]
    #[cfg_attr(not(shared_data), ignore = "needs the benchmark data in ../shared")]
    fn the_poses_give_the_benchmarks_ground_truth_and_pairs() {
        let dir = PathBuf::from(env!("COFINET_SHARED_DIR")).join("data/3dmatch-dev");
        let scene = "sun3d-hotel_umd-maryland_hotel3";
        let source = FragmentSource::open(&dir, &["hotel3".into()], 0.05, 0.075, MIN_OVERLAP).expect("open");
        // Ground truth: every gt.log record i j equals inv(P_i) P_j.
        let mut benchmark = std::collections::HashSet::new();
        for bench in ["3DMatch", "3DLoMatch"] {
            let log = cofinet_io::read_gt_log(dir.join(bench).join(scene).join("gt.log")).expect("gt.log");
            for r in &log {
                let p = source
                    .pairs()
                    .iter()
                    .position(|p| source.indices(p).1 == r.src() && source.indices(p).2 == r.tgt());
                if let Some(k) = p {
                    let pair = source.pair(k as u64).expect("pair");
                    assert!(same_pose(&pair.gt, &from_matrix(&r.transform), 1e-3), "{}", pair.name);
                }
                benchmark.insert((r.src(), r.tgt()));
            }
        }
        // Pairs: the benchmark's (src j > tgt i) against ours in that direction.
        let ours: std::collections::HashSet<(usize, usize)> = source
            .pairs()
            .iter()
            .map(|p| source.indices(p))
            .filter(|(_, s, t)| s > t)
            .map(|(_, s, t)| (s, t))
            .collect();
        let both = ours.intersection(&benchmark).count();
        // Every benchmark pair is ours; ours add pairs near the floor (a coarser voxel, a wider radius).
        assert_eq!(both, benchmark.len(), "ours {} benchmark {}", ours.len(), benchmark.len());
        assert!(ours.len() <= 2 * benchmark.len(), "ours {} benchmark {}", ours.len(), benchmark.len());
    }
}
