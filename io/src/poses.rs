//! Trajectory files: the KITTI odometry format (one pose a line, the 12 numbers of its 3 x 4 matrix
//! row-major) and the TUM RGB-D format (`timestamp tx ty tz qx qy qz qw`).

use super::IoError;
use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion};
use std::fmt::Write as _;
use std::path::Path;

/// KITTI text of `poses`.
pub fn encode_kitti_poses(poses: &[Matrix4<f64>]) -> String {
    let mut out = String::new();
    for p in poses {
        let row: Vec<String> =
            (0..3).flat_map(|r| (0..4).map(move |c| (r, c))).map(|(r, c)| format!("{:e}", p[(r, c)])).collect();
        let _ = writeln!(out, "{}", row.join(" "));
    }
    out
}

/// Parses KITTI pose text; blank lines are skipped, a line of other than 12 numbers is an error.
pub fn decode_kitti_poses(text: &str, source: &Path) -> Result<Vec<Matrix4<f64>>, IoError> {
    let mut poses = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |reason: String| IoError::Line { path: source.to_owned(), line: i + 1, reason };
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse::<f64>().map_err(|e| bad(format!("{t:?}: {e}"))))
            .collect::<Result<_, _>>()?;
        if v.len() != 12 {
            return Err(bad(format!("{} numbers, a KITTI pose has 12 (3 x 4, row-major)", v.len())));
        }
        let mut m = Matrix4::identity();
        for (k, x) in v.iter().enumerate() {
            m[(k / 4, k % 4)] = *x;
        }
        poses.push(m);
    }
    Ok(poses)
}

/// TUM text of `poses` at `timestamps` (seconds).
pub fn encode_tum_poses(poses: &[Matrix4<f64>], timestamps: &[f64]) -> String {
    let mut out = String::new();
    for (p, t) in poses.iter().zip(timestamps) {
        let r: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let _ = writeln!(
            out,
            "{t:.6} {:e} {:e} {:e} {:e} {:e} {:e} {:e}",
            p[(0, 3)],
            p[(1, 3)],
            p[(2, 3)],
            q.i,
            q.j,
            q.k,
            q.w
        );
    }
    out
}

/// Writes `poses` as a KITTI pose file.
pub fn write_kitti_poses(path: impl AsRef<Path>, poses: &[Matrix4<f64>]) -> Result<(), IoError> {
    let path = path.as_ref();
    std::fs::write(path, encode_kitti_poses(poses)).map_err(|source| IoError::Io { path: path.to_owned(), source })
}

/// Reads a KITTI pose file.
pub fn read_kitti_poses(path: impl AsRef<Path>) -> Result<Vec<Matrix4<f64>>, IoError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| IoError::Io { path: path.to_owned(), source })?;
    decode_kitti_poses(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn kitti_round_trip_is_exact_and_bad_lines_name_their_number() {
        let p = Translation3::new(1.5, -2.0, 0.25).to_homogeneous()
            * Rotation3::from_euler_angles(0.1, -0.2, 0.3).to_homogeneous();
        let text = encode_kitti_poses(&[Matrix4::identity(), p]);
        assert_eq!(text.lines().count(), 2);
        assert_eq!(text.lines().next().map(|l| l.split_whitespace().count()), Some(12));
        let back = decode_kitti_poses(&text, Path::new("poses.txt")).expect("parses");
        assert_eq!(back, vec![Matrix4::identity(), p]);
        let e = decode_kitti_poses("1 0 0 0\n", Path::new("poses.txt")).expect_err("4 numbers");
        assert!(e.to_string().contains("line 1") && e.to_string().contains("12"), "{e}");
    }

    #[test]
    fn tum_lines_carry_the_position_and_a_unit_quaternion() {
        let p = Translation3::new(1.0, 2.0, 3.0).to_homogeneous()
            * Rotation3::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2).to_homogeneous();
        let text = encode_tum_poses(&[p], &[0.1]);
        let v: Vec<f64> = text.split_whitespace().map(|t| t.parse().expect("number")).collect();
        assert_eq!(v.len(), 8);
        assert_eq!(&v[..4], &[0.1, 1.0, 2.0, 3.0]);
        let norm = v[4..].iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12 && (v[6] - (0.5f64).sqrt()).abs() < 1e-12, "{v:?}");
    }
}
