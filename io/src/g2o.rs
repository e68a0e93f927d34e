//! Pose graphs as g2o text: `VERTEX_SE3:QUAT id x y z qx qy qz qw` a node, `EDGE_SE3:QUAT i j x y z qx qy qz
//! qw` and the 21 upper-triangle entries of the 6x6 information (row by row, over translation then the
//! quaternion's vector part) an edge. g2o, gtsam's `readG2o` and Ceres' pose-graph example read it.

use super::IoError;
use nalgebra::{Matrix4, Rotation3, UnitQuaternion};
use std::fmt::Write as _;
use std::path::Path;

/// One edge: node `to`'s pose in node `from`'s frame and its information.
#[derive(Debug, Clone, PartialEq)]
pub struct G2oEdge {
    pub from: usize,
    pub to: usize,
    /// `T_from^-1 T_to`, homogeneous.
    pub measurement: Matrix4<f64>,
    /// Over (translation x, y, z; quaternion x, y, z), symmetric.
    pub information: [[f64; 6]; 6],
}

/// `x y z qx qy qz qw` of a rigid homogeneous matrix (the quaternion with `qw >= 0`).
fn pose_text(m: &Matrix4<f64>) -> String {
    let r = Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    let mut q = UnitQuaternion::from_rotation_matrix(&r).into_inner();
    if q.w < 0.0 {
        q = -q;
    }
    format!("{:e} {:e} {:e} {:e} {:e} {:e} {:e}", m[(0, 3)], m[(1, 3)], m[(2, 3)], q.i, q.j, q.k, q.w)
}

/// g2o text of the nodes `poses` (numbered from 0) and `edges`.
pub fn encode_g2o(poses: &[Matrix4<f64>], edges: &[G2oEdge]) -> String {
    let mut out = String::new();
    for (i, p) in poses.iter().enumerate() {
        let _ = writeln!(out, "VERTEX_SE3:QUAT {i} {}", pose_text(p));
    }
    for e in edges {
        let upper: Vec<String> = (0..6)
            .flat_map(|r| (r..6).map(move |c| (r, c)))
            .map(|(r, c)| format!("{:e}", e.information[r][c]))
            .collect();
        let _ = writeln!(out, "EDGE_SE3:QUAT {} {} {} {}", e.from, e.to, pose_text(&e.measurement), upper.join(" "));
    }
    out
}

/// Writes [`encode_g2o`] to `path`.
pub fn write_g2o(path: impl AsRef<Path>, poses: &[Matrix4<f64>], edges: &[G2oEdge]) -> Result<(), IoError> {
    let path = path.as_ref();
    std::fs::write(path, encode_g2o(poses, edges)).map_err(|source| IoError::Io { path: path.to_owned(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_node_and_an_edge_by_hand() {
        let mut turn = Matrix4::identity();
        // 90 degrees about z, then 1 m along x.
        turn[(0, 0)] = 0.0;
        turn[(0, 1)] = -1.0;
        turn[(1, 0)] = 1.0;
        turn[(1, 1)] = 0.0;
        turn[(0, 3)] = 1.0;
        let mut info = [[0.0; 6]; 6];
        (0..6).for_each(|i| info[i][i] = (i + 1) as f64);
        info[0][5] = 0.5;
        let text = encode_g2o(
            &[Matrix4::identity(), turn],
            &[G2oEdge { from: 0, to: 1, measurement: turn, information: info }],
        );
        let lines: Vec<Vec<f64>> = text
            .lines()
            .map(|l| l.split_whitespace().skip(1).map(|t| t.parse().expect("a number")).collect())
            .collect();
        assert!(text.starts_with("VERTEX_SE3:QUAT 0 ") && text.contains("\nEDGE_SE3:QUAT 0 1 "));
        assert_eq!(lines[0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let e = &lines[2];
        assert_eq!(e.len(), 2 + 7 + 21);
        let expected = [0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, h, h];
        assert!(e[..9].iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-12), "{e:?}");
        assert_eq!(&e[9..16], &[1.0, 0.0, 0.0, 0.0, 0.0, 0.5, 2.0], "the first row, then the second's diagonal");
    }
}
