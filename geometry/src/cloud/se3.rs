//! Rigid transforms as `nalgebra::Isometry3<f64>`, and what nalgebra leaves to us: applying one to `[f32; 3]`
//! points, building one from a rotation matrix or from a homogeneous matrix read from a file or the wire,
//! random poses. The so(3) exponential and logarithm are nalgebra's (`Rotation3::new`, `scaled_axis`).
//!
//! Convention: a transform maps source coordinates into target coordinates, `tgt = T * src`; `a * b` applies
//! `b` first, then `a`.

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, RngExt};

/// Rigid transform from a proper rotation matrix and a translation (`r` is taken as orthonormal).
pub fn from_rotation_translation(r: &Matrix3<f64>, t: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(*t), quaternion(r))
}

/// The rotation of `t` as a matrix.
pub fn rotation_matrix(t: &Isometry3<f64>) -> Matrix3<f64> {
    t.rotation.to_rotation_matrix().into_inner()
}

/// The nearest rigid transform to a homogeneous matrix (its rotation block re-orthonormalised, its translation
/// column kept): for poses written with a few decimals. Check [`is_rigid`] first where a non-rigid input is an
/// error rather than rounding.
pub fn from_matrix(m: &Matrix4<f64>) -> Isometry3<f64> {
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let t = m.fixed_view::<3, 1>(0, 3).into_owned();
    // An exact rotation is taken as it is (an SVD would add its own rounding).
    let exact = (r.transpose() * r - Matrix3::identity()).amax() <= 1e-14 && r.determinant() > 0.0;
    from_rotation_translation(&if exact { r } else { orthonormalize(&r) }, &t)
}

/// [`from_matrix`] of a homogeneous matrix given as its rows (the wire's and JSON's `[[f64; 4]; 4]`).
pub fn from_rows(rows: &[[f64; 4]; 4]) -> Isometry3<f64> {
    from_matrix(&Matrix4::from_fn(|r, c| rows[r][c]))
}

/// Whether two poses are the same within `tol`: the Frobenius norm of the difference of their rotation
/// matrices plus the distance of their translations (how far apart they move a point 1 m from the origin,
/// at most).
pub fn same_pose(a: &Isometry3<f64>, b: &Isometry3<f64>, tol: f64) -> bool {
    let d = a.to_homogeneous() - b.to_homogeneous();
    d.fixed_view::<3, 3>(0, 0).norm() + d.fixed_view::<3, 1>(0, 3).norm() < tol
}

/// Applies `t` to one point (computed in f64).
pub fn apply(t: &Isometry3<f64>, p: [f32; 3]) -> [f32; 3] {
    let q = t * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    [q.x as f32, q.y as f32, q.z as f32]
}

/// Applies `t` to every point of a slice, returning new points.
pub fn apply_all(t: &Isometry3<f64>, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
    let map = point_map(t);
    points.iter().map(|&p| map(p)).collect()
}

/// Applies `t` to every point of a slice in place.
pub fn apply_in_place(t: &Isometry3<f64>, points: &mut [[f32; 3]]) {
    let map = point_map(t);
    points.iter_mut().for_each(|p| *p = map(*p));
}

/// `t` as a function on points, for loops over many (its rotation as a matrix: cheaper per point than the
/// quaternion [`apply`] uses).
pub fn point_map(t: &Isometry3<f64>) -> impl Fn([f32; 3]) -> [f32; 3] + Sync + Copy {
    let (r, c) = (rotation_matrix(t), t.translation.vector);
    move |p| {
        let q = r * Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64) + c;
        [q.x as f32, q.y as f32, q.z as f32]
    }
}

/// The transform between the same two clouds both scaled by `f`: the rotation kept, the translation times `f`.
pub fn scale_translation(t: &Isometry3<f64>, f: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(t.translation.vector * f), t.rotation)
}

/// Every point times `f` (a change of units).
pub fn scale_points(points: &[[f32; 3]], f: f32) -> Vec<[f32; 3]> {
    points.iter().map(|p| p.map(|v| v * f)).collect()
}

/// Rotation from an axis and an angle in radians (the axis is normalised here; a zero axis gives the identity).
pub fn from_axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    match nalgebra::Unit::try_new(*axis, 0.0) {
        Some(a) => Rotation3::from_axis_angle(&a, angle).into_inner(),
        None => Matrix3::identity(),
    }
}

/// Unit quaternion of a rotation matrix, sign chosen so that `w >= 0`.
pub fn quaternion(r: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    if q.w < 0.0 { UnitQuaternion::new_unchecked(-q.into_inner()) } else { q }
}

/// Angle of a rotation matrix in degrees, `acos((tr R - 1) / 2)` with clamping.
pub fn rotation_angle_deg_of(r: &Matrix3<f64>) -> f64 {
    ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Angle in degrees of the relative rotation `a^T b` between two rotations.
pub fn rotation_angle_deg(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    rotation_angle_deg_of(&(a.transpose() * b))
}

/// Nearest proper rotation (Frobenius sense) to `m` via SVD, det = +1.
pub fn orthonormalize(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Matrix3::identity();
    };
    let mut u = u;
    // Flip the direction of the smallest singular value on a reflection.
    if (u * v_t).determinant() < 0.0 {
        let k = argmin(svd.singular_values.as_slice());
        u.column_mut(k).neg_mut();
    }
    u * v_t
}

/// Random rigid transform: uniform rotation (Shoemake's unit quaternion) and a
/// translation uniform in the box `[-max_translation, max_translation]^3`.
pub fn random_rigid<R: Rng + ?Sized>(rng: &mut R, max_translation: f64) -> Isometry3<f64> {
    let q = random_quaternion(rng);
    let m = max_translation.abs();
    let t = if m > 0.0 { Vector3::from_fn(|_, _| rng.random_range(-m..=m)) } else { Vector3::zeros() };
    Isometry3::from_parts(Translation3::from(t), q)
}

/// Uniformly distributed random rotation (Shoemake 1992).
pub fn random_rotation<R: Rng + ?Sized>(rng: &mut R) -> Matrix3<f64> {
    random_quaternion(rng).to_rotation_matrix().into_inner()
}

/// Shoemake's uniform unit quaternion.
fn random_quaternion<R: Rng + ?Sized>(rng: &mut R) -> UnitQuaternion<f64> {
    let u1: f64 = rng.random();
    let u2: f64 = rng.random::<f64>() * std::f64::consts::TAU;
    let u3: f64 = rng.random::<f64>() * std::f64::consts::TAU;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(b * u3.cos(), a * u2.sin(), a * u2.cos(), b * u3.sin()))
}

/// True when a homogeneous matrix is a finite rigid transform: `R^T R = I` and `det R = 1`
/// within `tol`, bottom row `[0 0 0 1]`.
pub fn is_rigid(t: &Matrix4<f64>, tol: f64) -> bool {
    if t.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let r = t.fixed_view::<3, 3>(0, 0).into_owned();
    let ortho = (r.transpose() * r - Matrix3::identity()).amax() <= tol;
    let det = (r.determinant() - 1.0).abs() <= tol;
    let row = t.fixed_view::<1, 4>(3, 0);
    let bottom = row[0].abs() <= tol && row[1].abs() <= tol && row[2].abs() <= tol;
    ortho && det && bottom && (row[3] - 1.0).abs() <= tol
}

/// Index of the smallest value (first on ties).
fn argmin(v: &[f64]) -> usize {
    let mut k = 0;
    for (i, &x) in v.iter().enumerate() {
        if x < v[k] {
            k = i;
        }
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rigid(seed: u64) -> Isometry3<f64> {
        random_rigid(&mut ChaCha8Rng::seed_from_u64(seed), 5.0)
    }

    #[test]
    fn axis_angle_rotations() {
        assert_eq!(from_axis_angle(&Vector3::zeros(), 1.0), Matrix3::identity());
        let rz = from_axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2);
        assert!((rotation_angle_deg_of(&rz) - 90.0).abs() < 1e-9);
        let x = apply(&from_rotation_translation(&rz, &Vector3::zeros()), [1.0, 0.0, 0.0]);
        assert!((Vector3::new(x[0] as f64, x[1] as f64, x[2] as f64) - Vector3::y()).norm() < 1e-7);
    }

    #[test]
    fn orthonormalize_fixes_noise_and_reflection() {
        let r = rotation_matrix(&rigid(3));
        let noisy = r + Matrix3::from_element(1e-4);
        let fixed = orthonormalize(&noisy);
        assert!(is_rigid(&from_rotation_translation(&fixed, &Vector3::zeros()).to_homogeneous(), 1e-12));
        assert!(rotation_angle_deg(&fixed, &r) < 0.1);
        let mirror = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!((orthonormalize(&mirror).determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn from_matrix_rounds_a_written_pose_to_a_rigid_one() {
        let t = rigid(7);
        let written = t.to_homogeneous().map(|v| (v * 1e6).round() / 1e6);
        let back = from_matrix(&written);
        assert!(is_rigid(&back.to_homogeneous(), 1e-12));
        assert!((back.to_homogeneous() - t.to_homogeneous()).amax() < 1e-5);
    }

    #[test]
    fn is_rigid_rejects_non_rigid() {
        assert!(is_rigid(&rigid(1).to_homogeneous(), 1e-9));
        let mut scaled = rigid(1).to_homogeneous();
        scaled[(0, 0)] *= 1.1;
        assert!(!is_rigid(&scaled, 1e-6));
        assert!(!is_rigid(&Matrix4::from_element(f64::NAN), 1.0));
    }

    proptest! {
        #[test]
        fn apply_all_agrees_with_the_isometry(seed in any::<u64>(), p in prop::array::uniform3(-10.0f32..10.0)) {
            let t = rigid(seed);
            let (one, all) = (apply(&t, p), apply_all(&t, &[p])[0]);
            let mut in_place = [p];
            apply_in_place(&t, &mut in_place);
            for k in 0..3 {
                prop_assert!((one[k] - all[k]).abs() < 1e-4 && all[k] == in_place[0][k]);
            }
        }

        #[test]
        fn apply_respects_composition(a in any::<u64>(), b in any::<u64>(), p in prop::array::uniform3(-10.0f32..10.0)) {
            let (a, b) = (rigid(a), rigid(b));
            let (l, r) = (apply(&(a * b), p), apply(&a, apply(&b, p)));
            for k in 0..3 {
                prop_assert!((l[k] - r[k]).abs() < 1e-4);
            }
        }

        #[test]
        fn scaled_translation_is_the_transform_of_scaled_clouds(seed in any::<u64>(), f in 0.1f64..10.0) {
            let t = rigid(seed);
            let p = Point3::new(0.3, -1.2, 2.0);
            let lhs = scale_translation(&t, f) * (p * f);
            prop_assert!((lhs - (t * p) * f).norm() < 1e-9);
        }
    }
}
