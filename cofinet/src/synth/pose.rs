//! Camera poses and rigid transforms (`Matrix4<f64>`, sensor to world).

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Unit, Vector3};

/// Sensor-to-world pose of a camera at `position` looking along heading `yaw`
/// (radians about world z, 0 = +x), tilted by `pitch` (positive looks up) and `roll`.
///
/// The sensor frame is the usual depth-camera one: x right, y down, z forward.
pub fn camera_pose(position: Point3<f64>, yaw: f64, pitch: f64, roll: f64) -> Matrix4<f64> {
    // forward, right and down axes, then roll about forward
    let f = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
    let r = Vector3::new(yaw.sin(), -yaw.cos(), 0.0);
    let d = f.cross(&r);
    let spin = Rotation3::from_axis_angle(&Unit::new_unchecked(f), roll);
    let rot = Matrix3::from_columns(&[spin * r, spin * d, f]);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&position.coords);
    m
}

/// Inverse of a rigid transform (rotation transposed, translation negated).
pub fn rigid_inverse(m: &Matrix4<f64>) -> Matrix4<f64> {
    let rt = m.fixed_view::<3, 3>(0, 0).transpose();
    let t = -(rt * m.fixed_view::<3, 1>(0, 3));
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    out
}

/// Applies `m` to every point (computed in f64).
pub fn transform_points(points: &[[f32; 3]], m: &Matrix4<f64>) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let q = m.transform_point(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_axes_and_inverse() {
        let m = camera_pose(Point3::new(1.0, 2.0, 1.5), 0.0, 0.0, 0.0);
        // forward (sensor z) is world +x, down (sensor y) is world -z
        let fwd = m.transform_vector(&Vector3::z());
        let down = m.transform_vector(&Vector3::y());
        assert!((fwd - Vector3::x()).norm() < 1e-12 && (down + Vector3::z()).norm() < 1e-12);
        let m = camera_pose(Point3::new(1.0, 2.0, 1.5), 0.7, -0.3, 0.1);
        let rot = m.fixed_view::<3, 3>(0, 0).into_owned();
        assert!((rot.determinant() - 1.0).abs() < 1e-12);
        assert!((rigid_inverse(&m) * m - Matrix4::identity()).norm() < 1e-12);
    }
}
