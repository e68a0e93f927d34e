//! Edges of a pose graph in the convention of g2o's `EDGE_SE3:QUAT` (and of gtsam's `readG2o`): the
//! measurement `Z_ij = T_i^-1 T_j` of node `j` in node `i`'s frame, its error `log(Z_ij^-1 T_i^-1 T_j)` a right
//! increment of `Z_ij`, and the information over `(translation x, y, z; quaternion x, y, z)`.
//!
//! Registrations here give their information over a *left* increment `(omega, v)` of a transform `A`
//! (`A' = exp(xi) A`; the service's answers and [`Alignment::information`](super::icp::Alignment)).
//! Since `exp(xi) A = A exp(Ad(A^-1) xi)`, the right increment's information is `Ad(A)^T Info Ad(A)`, with
//! `Ad(A) = [[R, 0], [[t]x R, R]]` over `(omega, v)`; the quaternion's vector part is half the rotation
//! vector, so its rows and columns are scaled by 2.

use nalgebra::{Isometry3, Matrix3, Matrix6};

/// One edge: `to`'s pose in `from`'s frame, and its information in g2o's order.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    pub from: usize,
    pub to: usize,
    /// `T_from^-1 T_to`.
    pub measurement: Isometry3<f64>,
    /// Over `(translation; quaternion vector part)`.
    pub information: Matrix6<f64>,
}

impl Edge {
    /// An edge from a left-increment information `(omega, v)` about `about`, the transform whose increment
    /// it weighs: the measurement itself for a pair registration (target = `from`), `to`'s world pose for
    /// a scan tracked against a world map.
    pub fn from_left_information(
        from: usize,
        to: usize,
        measurement: Isometry3<f64>,
        information: &Matrix6<f64>,
        about: &Isometry3<f64>,
    ) -> Self {
        let ad = adjoint(about);
        let right = ad.transpose() * information * ad; // (omega, v), right increment of `about`
        // Right increments of `about` and of the measurement coincide when `about` is `T_to` (world) and
        // `T_from` is held, and trivially when `about` is the measurement.
        let mut out = Matrix6::zeros();
        let from_order = [3, 4, 5, 0, 1, 2]; // (v, q) from (omega, v)
        let scale = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0];
        for r in 0..6 {
            for c in 0..6 {
                out[(r, c)] = right[(from_order[r], from_order[c])] * scale[r] * scale[c];
            }
        }
        Self { from, to, measurement, information: (out + out.transpose()) * 0.5 }
    }
}

/// `Ad(A)` over `(omega, v)`.
fn adjoint(a: &Isometry3<f64>) -> Matrix6<f64> {
    let r = a.rotation.to_rotation_matrix().into_inner();
    let t = a.translation.vector;
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    let mut ad = Matrix6::zeros();
    ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    ad.fixed_view_mut::<3, 3>(3, 0).copy_from(&(tx * r));
    ad
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector3, Vector6};
    use proptest::prelude::*;

    /// `p -> exp(omega) p + v` for `x = (omega, v)`: to first order the left increment `p + omega x p + v`.
    fn exp(x: &Vector6<f64>) -> Isometry3<f64> {
        Isometry3::new(Vector3::new(x[3], x[4], x[5]), Vector3::new(x[0], x[1], x[2]))
    }

    proptest! {
        /// A small left increment of `A` and the right increment it equals have the same cost.
        #[test]
        fn the_cost_of_an_increment_is_the_same_on_either_side(
            r in prop::array::uniform3(-1.0f64..1.0), t in prop::array::uniform3(-5.0f64..5.0),
            x in prop::array::uniform6(-1e-4f64..1e-4), d in prop::array::uniform6(0.5f64..4.0),
        ) {
            let a = Isometry3::new(Vector3::from(t), Vector3::from(r));
            let info = Matrix6::from_diagonal(&Vector6::from(d));
            let left = Vector6::from(x); // (omega, v)
            let moved = exp(&left) * a;
            // The right increment in g2o's parameters: translation and quaternion vector part.
            let right = a.inverse() * moved;
            let q = right.rotation.quaternion();
            let y = Vector6::new(right.translation.x, right.translation.y, right.translation.z, q.i, q.j, q.k);
            let e = Edge::from_left_information(0, 1, a, &info, &a);
            let (c_left, c_right) = ((left.transpose() * info * left)[0], (y.transpose() * e.information * y)[0]);
            prop_assert!((c_left - c_right).abs() <= 1e-3 * c_left.max(1e-12), "{c_left} vs {c_right}");
        }
    }
}
