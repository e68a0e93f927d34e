//! Point-to-point ICP of a scan against the local map (KISS-ICP, Sec. III-D). Each iteration pairs every
//! moved source point `p` with its nearest map point `q` within the threshold `tau`, and takes one
//! Gauss-Newton step on the Geman-McClure cost
//!
//! `chi(T) = sum rho(|T p - q|)`, `rho(e) = (e^2 / 2) / (kappa + e^2)`,
//!
//! i.e. a least-squares step weighted by `w(e) = kappa^2 / (kappa + e^2)^2`, with the residual `r = T p - q`,
//! its Jacobian `J = [I | -[T p]x]` over the left increment `(t, omega)`, and the kernel scale `kappa = sigma`
//! (the scale of the authors' current implementation). It stops when the increment's norm falls below
//! `convergence` or after `max_iterations`; the rotation is renormalised after every increment.

use super::local_map::LocalMap;
use crate::cloud::se3::point_map;
use nalgebra::{Isometry3, Matrix3, Matrix6, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;

/// When ICP stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpStop {
    /// Iteration cap.
    pub max_iterations: usize,
    /// Stop when the increment `(t, omega)` is shorter than this.
    pub convergence: f64,
}

/// The aligned pose and what the final pairs say of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// Sensor into world.
    pub pose: Isometry3<f64>,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the increment fell below the convergence bound.
    pub converged: bool,
    /// Source points with a map point within `tau` at the final pose.
    pub pairs: usize,
    /// RMS distance of those pairs (metres).
    pub rms: f64,
    /// Information of the pose from the final pairs, `sum G^T G` over them, `G = [-[q]x | I]` over
    /// (rotation x, y, z; translation x, y, z): the convention of the service's answers (and of Open3D's
    /// `get_information_matrix_from_point_clouds`), about the world frame.
    pub information: Matrix6<f64>,
}

/// One Gauss-Newton system's sums.
#[derive(Clone, Copy)]
struct Normal {
    jtj: Matrix6<f64>,
    jtr: Vector6<f64>,
}

impl Normal {
    fn zero() -> Self {
        Self { jtj: Matrix6::zeros(), jtr: Vector6::zeros() }
    }

    fn add(mut self, o: Self) -> Self {
        self.jtj += o.jtj;
        self.jtr += o.jtr;
        self
    }
}

/// `[v]x`, the cross-product matrix.
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Pairs of the source moved by `pose` with the map within `tau`: `(moved point, map point)`.
fn pairs(source: &[[f32; 3]], map: &LocalMap, pose: &Isometry3<f64>, tau: f64) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let (moved, tau2) = (point_map(pose), (tau * tau) as f32);
    source
        .par_iter()
        .filter_map(|&p| {
            let m = moved(p);
            let (q, d2) = map.nearest(&m)?;
            (d2 < tau2).then(|| (v64(&m), v64(&q)))
        })
        .collect()
}

fn v64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// The robust normal equations of the pairs.
fn normal(pairs: &[(Vector3<f64>, Vector3<f64>)], kappa: f64) -> Normal {
    pairs
        .par_iter()
        .fold(Normal::zero, |mut n, (p, q)| {
            let r = p - q;
            let e2 = r.norm_squared();
            let w = kappa * kappa / (kappa + e2).powi(2);
            let mut j = nalgebra::Matrix3x6::zeros();
            j.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
            j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-skew(p)));
            n.jtj += w * j.transpose() * j;
            n.jtr += w * j.transpose() * r;
            n
        })
        .reduce(Normal::zero, Normal::add)
}

/// The left increment `(t, omega)` as a transform.
fn exp(dx: &Vector6<f64>) -> Isometry3<f64> {
    let rotation = Rotation3::new(Vector3::new(dx[3], dx[4], dx[5]));
    Isometry3::from_parts(Translation3::new(dx[0], dx[1], dx[2]), UnitQuaternion::from_rotation_matrix(&rotation))
}

/// Aligns `source` (sensor frame) to `map` from `initial`, pairs within `tau`, kernel scale `kappa`.
pub fn align(
    source: &[[f32; 3]],
    map: &LocalMap,
    initial: &Isometry3<f64>,
    tau: f64,
    kappa: f64,
    stop: IcpStop,
) -> Alignment {
    let mut pose = *initial;
    let (mut iterations, mut converged) = (0, false);
    while iterations < stop.max_iterations {
        iterations += 1;
        let n = normal(&pairs(source, map, &pose, tau), kappa);
        let Some(dx) = n.jtj.cholesky().map(|c| c.solve(&(-n.jtr))) else { break };
        pose = exp(&dx) * pose;
        pose.rotation.renormalize();
        if dx.norm() < stop.convergence {
            converged = true;
            break;
        }
    }
    let last = pairs(source, map, &pose, tau);
    let sse: f64 = last.iter().map(|(p, q)| (p - q).norm_squared()).sum();
    let information = last.iter().fold(Matrix6::zeros(), |acc, (_, q)| {
        let mut g = nalgebra::Matrix3x6::zeros();
        g.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(q)));
        g.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        acc + g.transpose() * g
    });
    let rms = if last.is_empty() { f64::INFINITY } else { (sse / last.len() as f64).sqrt() };
    Alignment { pose, iterations, converged, pairs: last.len(), rms, information }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three walls of a room and a ball, sampled at random (a regular grid would let point-to-point ICP
    /// settle one grid step off).
    fn room() -> Vec<[f32; 3]> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        (0..6000)
            .map(|i| {
                let (a, b): (f32, f32) = (rng.random_range(0.0..2.0), rng.random_range(0.0..2.0));
                match i % 4 {
                    0 => [a, b, 0.0],
                    1 => [a, 0.0, b],
                    2 => [0.0, a, b],
                    _ => {
                        let (t, p) = (a * std::f32::consts::PI, b * std::f32::consts::PI);
                        [1.0 + 0.3 * t.sin() * p.cos(), 1.0 + 0.3 * t.sin() * p.sin(), 0.5 + 0.3 * t.cos()]
                    }
                }
            })
            .collect()
    }

    #[test]
    fn a_small_offset_is_undone() {
        let world = room();
        // Voxels that keep every point but those within 0.2 mm of another: each scan point's own world
        // point is in the map, or one within a fraction of a millimetre.
        let mut map = LocalMap::new(0.2, 1_000_000);
        map.add(&world);
        let truth = Isometry3::new(Vector3::new(0.05, -0.04, 0.03), Vector3::new(0.01, -0.02, 0.03));
        // The scan sees the world from the sensor at `truth`.
        let scan: Vec<[f32; 3]> = world.iter().map(|&p| crate::cloud::se3::apply(&truth.inverse(), p)).collect();
        let stop = IcpStop { max_iterations: 100, convergence: 1e-6 };
        let a = align(&scan, &map, &Isometry3::identity(), 0.3, 0.05, stop);
        assert!(a.converged, "{a:?}");
        assert!(crate::cloud::se3::same_pose(&a.pose, &truth, 1e-4), "{} vs {truth}", a.pose);
        assert_eq!(a.pairs, scan.len());
        assert!(a.rms < 1e-4, "{}", a.rms);
    }
}
