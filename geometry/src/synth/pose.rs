//! Camera poses (sensor to world).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Unit, Vector3};

use crate::cloud::se3::from_rotation_translation;

/// Sensor-to-world pose of a camera at `position` looking along heading `yaw`
/// (radians about world z, 0 = +x), tilted by `pitch` (positive looks up) and `roll`.
///
/// The sensor frame is the usual depth-camera one: x right, y down, z forward.
pub fn camera_pose(position: Point3<f64>, yaw: f64, pitch: f64, roll: f64) -> Isometry3<f64> {
    // forward, right and down axes, then roll about forward
    let f = Vector3::new(pitch.cos() * yaw.cos(), pitch.cos() * yaw.sin(), pitch.sin());
    let r = Vector3::new(yaw.sin(), -yaw.cos(), 0.0);
    let d = f.cross(&r);
    let spin = Rotation3::from_axis_angle(&Unit::new_unchecked(f), roll);
    let rot = Matrix3::from_columns(&[spin * r, spin * d, f]);
    from_rotation_translation(&rot, &position.coords)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::rotation_matrix;

    #[test]
    fn camera_axes_are_a_right_handed_frame() {
        let m = camera_pose(Point3::new(1.0, 2.0, 1.5), 0.0, 0.0, 0.0);
        // forward (sensor z) is world +x, down (sensor y) is world -z
        let fwd = m.transform_vector(&Vector3::z());
        let down = m.transform_vector(&Vector3::y());
        assert!((fwd - Vector3::x()).norm() < 1e-12 && (down + Vector3::z()).norm() < 1e-12);
        let m = camera_pose(Point3::new(1.0, 2.0, 1.5), 0.7, -0.3, 0.1);
        assert!((rotation_matrix(&m).determinant() - 1.0).abs() < 1e-12);
        assert!((m.translation.vector - Vector3::new(1.0, 2.0, 1.5)).norm() < 1e-15);
    }
}
