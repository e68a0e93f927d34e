//! KITTI odometry pairs, as the seed builds them: within a sequence, each scan and the first later scan at
//! least 10 m away (by the ground-truth positions) form a pair.
//!
//! Layout (the odometry benchmark's): `ROOT/sequences/SS/velodyne/NNNNNN.bin`, `ROOT/sequences/SS/calib.txt`
//! (the `Tr:` line, velodyne -> camera 0, 3x4 row-major) and `ROOT/poses/SS.txt` (one 3x4 camera-0 pose per
//! scan, row-major). Ground truth: T_src->tgt = Tr^-1 P_tgt^-1 P_src Tr. (The reference refines these with
//! ICP; this source does not.) Scans are read and voxelised when a pair is asked for.

use super::{PairSource, TrainPair};
use crate::error::DataError;
use cofinet_geometry::cloud::grid_subsample;
use nalgebra::Matrix4;
use std::path::{Path, PathBuf};

/// Least distance between the two scans of a pair, metres (the seed's 10 m).
pub const MIN_PAIR_DISTANCE_M: f64 = 10.0;

/// One pair: sequence and scan indices, ground truth.
#[derive(Debug, Clone, PartialEq)]
struct KittiPair {
    sequence: String,
    src: usize,
    tgt: usize,
    gt: Matrix4<f64>,
}

/// The pairs of some KITTI odometry sequences; scans are loaded lazily.
#[derive(Debug, Clone)]
pub struct KittiSource {
    root: PathBuf,
    voxel: f32,
    pairs: Vec<KittiPair>,
}

/// Parses twelve numbers as a 3x4 row-major rigid transform, completed to 4x4.
fn transform_3x4(values: &[f64]) -> Option<Matrix4<f64>> {
    (values.len() == 12).then(|| {
        Matrix4::from_fn(|r, c| {
            if r < 3 {
                values[r * 4 + c]
            } else if c == 3 {
                1.0
            } else {
                0.0
            }
        })
    })
}

fn numbers(line: &str) -> Result<Vec<f64>, String> {
    line.split_whitespace().map(|t| t.parse::<f64>().map_err(|_| format!("not a number: {t:?}"))).collect()
}

/// Camera-0 poses, one per line.
fn read_poses(path: &Path) -> Result<Vec<Matrix4<f64>>, DataError> {
    let err = |m: String| DataError::File { path: path.to_path_buf(), message: m };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let v = numbers(l).map_err(|m| err(format!("line {}: {m}", i + 1)))?;
            transform_3x4(&v).ok_or_else(|| err(format!("line {}: {} numbers, a 3x4 pose has 12", i + 1, v.len())))
        })
        .collect()
}

/// The `Tr:` (velodyne -> camera 0) transform of a sequence's calib.txt.
fn read_velo_to_cam(path: &Path) -> Result<Matrix4<f64>, DataError> {
    let err = |m: String| DataError::File { path: path.to_path_buf(), message: m };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let line = text.lines().find_map(|l| l.strip_prefix("Tr:")).ok_or_else(|| err("no \"Tr:\" line".into()))?;
    let v = numbers(line).map_err(err)?;
    transform_3x4(&v).ok_or_else(|| err(format!("Tr has {} numbers, 12 expected", v.len())))
}

/// Pairs (i, first j > i at least `min_distance` away) of one sequence's poses, with src = i, tgt = j.
fn pairs_of(sequence: &str, poses: &[Matrix4<f64>], velo_to_cam: &Matrix4<f64>, min_distance: f64) -> Vec<KittiPair> {
    let Some(cam_to_velo) = velo_to_cam.try_inverse() else { return Vec::new() };
    let position = |m: &Matrix4<f64>| nalgebra::Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    let mut out = Vec::new();
    let mut i = 0;
    while i < poses.len() {
        let Some(j) =
            (i + 1..poses.len()).find(|&j| (position(&poses[j]) - position(&poses[i])).norm() >= min_distance)
        else {
            break;
        };
        if let Some(inv_tgt) = poses[j].try_inverse() {
            out.push(KittiPair {
                sequence: sequence.to_string(),
                src: i,
                tgt: j,
                gt: cam_to_velo * inv_tgt * poses[i] * velo_to_cam,
            });
        }
        // The next pair starts at the target, so pairs do not repeat scans densely.
        i = j;
    }
    out
}

impl KittiSource {
    /// The pairs of `sequences` (e.g. "00".."05" for training, as the seed) under `root`; scans voxelised at
    /// `voxel` (0 = not) when read.
    pub fn open(root: &Path, sequences: &[String], voxel: f32) -> Result<Self, DataError> {
        let mut pairs = Vec::new();
        for seq in sequences {
            let poses = read_poses(&root.join("poses").join(format!("{seq}.txt")))?;
            let tr = read_velo_to_cam(&root.join("sequences").join(seq).join("calib.txt"))?;
            pairs.extend(pairs_of(seq, &poses, &tr, MIN_PAIR_DISTANCE_M));
        }
        if pairs.is_empty() {
            return Err(DataError::Empty(format!(
                "{}: no scan pair {MIN_PAIR_DISTANCE_M} m apart in sequences {sequences:?}",
                root.display()
            )));
        }
        Ok(Self { root: root.to_path_buf(), voxel, pairs })
    }

    fn scan(&self, sequence: &str, index: usize) -> Result<Vec<[f32; 3]>, DataError> {
        let path = self.root.join("sequences").join(sequence).join("velodyne").join(format!("{index:06}.bin"));
        let pts = cofinet_io::read_kitti_bin(&path)
            .map_err(|e| DataError::File { path: path.clone(), message: e.to_string() })?;
        Ok(if self.voxel > 0.0 { grid_subsample(&pts, self.voxel) } else { pts })
    }
}

impl PairSource for KittiSource {
    fn len(&self) -> Option<usize> {
        Some(self.pairs.len())
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let p = &self.pairs[(index % self.pairs.len().max(1) as u64) as usize];
        let name = format!("kitti_{}_{:06}_to_{:06}", p.sequence, p.src, p.tgt);
        let gt = cofinet_geometry::cloud::se3::from_matrix(&p.gt);
        Ok(TrainPair { name, src: self.scan(&p.sequence, p.src)?, tgt: self.scan(&p.sequence, p.tgt)?, gt })
    }

    fn describe(&self) -> String {
        format!("{} KITTI pairs (>= {MIN_PAIR_DISTANCE_M} m apart) from {}", self.pairs.len(), self.root.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cofinet_geometry::cloud::se3::apply_all;

    fn row_3x4(m: &Matrix4<f64>) -> String {
        (0..3)
            .flat_map(|r| (0..4).map(move |c| (r, c)))
            .map(|(r, c)| format!("{:.9}", m[(r, c)]))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// A drive of four scans 0, 6, 12 and 18 m along the camera's z axis, all of one static scene: pairs are
    /// (0 -> 12 m) and (12 m -> 18 m is too close, none), and the ground truth maps the src scan onto the tgt scan.
    #[test]
    fn pairs_are_10_m_apart_and_the_ground_truth_maps_src_onto_tgt() {
        let root = std::env::temp_dir().join(format!("cofinet-kitti-{}", std::process::id()));
        let seq = root.join("sequences/00");
        std::fs::create_dir_all(seq.join("velodyne")).expect("dirs");
        std::fs::create_dir_all(root.join("poses")).expect("dirs");
        // Velodyne -> camera: x_cam = -y_velo, y_cam = -z_velo, z_cam = x_velo, plus an offset.
        let tr = Matrix4::new(0.0, -1.0, 0.0, 0.1, 0.0, 0.0, -1.0, -0.2, 1.0, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0);
        std::fs::write(seq.join("calib.txt"), format!("P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: {}\n", row_3x4(&tr)))
            .expect("calib");
        let poses: Vec<Matrix4<f64>> = [0.0f64, 6.0, 12.0, 18.0]
            .iter()
            .map(|&z| {
                let yaw = z / 40.0;
                Matrix4::new(
                    yaw.cos(),
                    0.0,
                    yaw.sin(),
                    0.5 * z,
                    0.0,
                    1.0,
                    0.0,
                    0.0,
                    -yaw.sin(),
                    0.0,
                    yaw.cos(),
                    z,
                    0.0,
                    0.0,
                    0.0,
                    1.0,
                )
            })
            .collect();
        std::fs::write(root.join("poses/00.txt"), poses.iter().map(row_3x4).collect::<Vec<_>>().join("\n"))
            .expect("poses");
        // The world scene, seen from each scan's velodyne frame: x_velo = Tr^-1 P^-1 x_world.
        let world: Vec<[f32; 3]> =
            (0..200).map(|i| [(i % 20) as f32 - 10.0, (i / 20) as f32 * 0.5, 8.0 + (i % 7) as f32]).collect();
        let tr_inv = tr.try_inverse().expect("invertible");
        for (k, p) in poses.iter().enumerate() {
            let to_velo = tr_inv * p.try_inverse().expect("invertible");
            let to_velo = cofinet_geometry::cloud::se3::from_matrix(&to_velo);
            let bin = cofinet_io::encode_kitti_bin(&apply_all(&to_velo, &world), None).expect("encode");
            std::fs::write(seq.join(format!("velodyne/{k:06}.bin")), bin).expect("bin");
        }
        let source = KittiSource::open(&root, &["00".to_string()], 0.0).expect("kitti");
        assert_eq!(source.len(), Some(1), "{}", source.describe());
        let pair = source.pair(0).expect("pair");
        assert_eq!(pair.name, "kitti_00_000000_to_000002");
        for (a, b) in apply_all(&pair.gt, &pair.src).iter().zip(&pair.tgt) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-3, "{a:?} vs {b:?}");
            }
        }
        // A missing poses file is a typed error naming it.
        assert!(
            KittiSource::open(&root, &["01".to_string()], 0.0).expect_err("missing").to_string().contains("01.txt")
        );
        std::fs::remove_dir_all(&root).ok();
    }
}
