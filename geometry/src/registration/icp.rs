//! ICP refinement of an initial pose: nearest neighbours with kiddo, then either a Kabsch fit of the pairs
//! (point-to-point) or one Gauss-Newton step on the distances along the target normals (point-to-plane).

use super::{RegistrationError, kabsch};
use crate::cloud::se3::{from_rotation_translation, point_map};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};
use rayon::prelude::*;

/// What ICP minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IcpMetric {
    /// Squared distances between matched points (needs the two samplings to coincide to be unbiased).
    PointToPoint,
    /// Squared distances of source points to the tangent planes of their targets (normals from the
    /// target's 10 nearest neighbours): unbiased when the clouds are sampled differently, e.g. voxelised and capped.
    #[default]
    PointToPlane,
}

/// ICP settings.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpSettings {
    /// Pairs farther apart than this (metres) are ignored.
    pub max_correspondence_distance: f32,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Stop when the pose changes by less than this (translation metres / rotation radians, summed).
    pub tolerance: f64,
    /// The distance minimised.
    pub metric: IcpMetric,
}

impl Default for IcpSettings {
    fn default() -> Self {
        Self { max_correspondence_distance: 0.05, max_iterations: 30, tolerance: 1e-6, metric: IcpMetric::default() }
    }
}

/// The refined pose and its final inlier statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// Refined transform (src into tgt).
    pub transform: Isometry3<f64>,
    /// Source points with a target neighbour within the distance.
    pub inliers: usize,
    /// Inliers / source points.
    pub overlap: f64,
    /// RMS distance of the inliers.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}

/// A target cloud prepared once for any number of ICP runs and overlap checks against it: its k-d tree and,
/// for point-to-plane, its normals.
pub struct IcpTarget<'a> {
    points: &'a [[f32; 3]],
    tree: ImmutableKdTree<f32, 3>,
    normals: Option<Vec<Vector3<f64>>>,
}

impl<'a> IcpTarget<'a> {
    /// The tree of `tgt` and, for [`IcpMetric::PointToPlane`], its normals.
    ///
    /// # Errors
    /// [`RegistrationError::TooFewCorrespondences`] under 3 points, [`RegistrationError::Degenerate`] when no
    /// tree can be built.
    pub fn new(tgt: &'a [[f32; 3]], metric: IcpMetric) -> Result<Self, RegistrationError> {
        if tgt.len() < 3 {
            return Err(RegistrationError::TooFewCorrespondences { found: tgt.len(), required: 3 });
        }
        let tree = ImmutableKdTree::new_from_slice(tgt).map_err(|_| RegistrationError::Degenerate)?;
        let normals = match metric {
            IcpMetric::PointToPlane => Some(normals(tgt, &tree)),
            IcpMetric::PointToPoint => None,
        };
        Ok(Self { points: tgt, tree, normals })
    }

    /// Source points with a target point within `distance` under `transform`.
    pub fn overlap(&self, src: &[[f32; 3]], transform: &Isometry3<f64>, distance: f32) -> usize {
        let (r2, map) = (distance * distance, point_map(transform));
        src.par_iter()
            .filter(|p| self.tree.query(&map(**p)).nearest_one::<SquaredEuclidean<f32>>().execute().distance <= r2)
            .count()
    }

    /// Refines `initial` by ICP of `src` onto this target (its metric: point-to-plane when it has normals).
    ///
    /// # Errors
    /// [`RegistrationError::TooFewCorrespondences`] when `src` has under 3 points.
    pub fn align(
        &self,
        src: &[[f32; 3]],
        initial: &Isometry3<f64>,
        settings: &IcpSettings,
    ) -> Result<IcpResult, RegistrationError> {
        if src.len() < 3 {
            return Err(RegistrationError::TooFewCorrespondences { found: src.len(), required: 3 });
        }
        let (tgt, tree) = (self.points, &self.tree);
        let r2 = settings.max_correspondence_distance * settings.max_correspondence_distance;
        let normals = match settings.metric {
            IcpMetric::PointToPlane => self.normals.as_ref(),
            IcpMetric::PointToPoint => None,
        };
        let mut t = *initial;
        let mut iterations = 0;
        // Nearest target of every moved source point within the distance: (src index, tgt index, d^2).
        let matches = |t: &Isometry3<f64>| -> Vec<(usize, usize, f32)> {
            let apply = point_map(t);
            src.par_iter()
                .enumerate()
                .filter_map(|(i, p)| {
                    let nn = tree.query(&apply(*p)).nearest_one::<SquaredEuclidean<f32>>().execute();
                    (nn.distance < r2).then_some((i, nn.item as usize, nn.distance))
                })
                .collect()
        };
        for _ in 0..settings.max_iterations {
            // Step 1: correspondences under the current pose.
            let m = matches(&t);
            if m.len() < 3 {
                break;
            }
            // Step 2: the best rigid motion for these pairs.
            let next = match normals {
                Some(n) => match plane_step(src, tgt, n, &m, &t) {
                    Some(next) => next,
                    None => break,
                },
                None => {
                    let a: Vec<[f32; 3]> = m.iter().map(|&(i, _, _)| src[i]).collect();
                    let b: Vec<[f32; 3]> = m.iter().map(|&(_, j, _)| tgt[j]).collect();
                    kabsch(&a, &b, None)?
                }
            };
            iterations += 1;
            let change = (next.to_homogeneous() - t.to_homogeneous()).abs().sum();
            t = next;
            if change < settings.tolerance {
                break;
            }
        }
        let m = matches(&t);
        let rmse = if m.is_empty() { 0.0 } else { (m.iter().map(|x| x.2 as f64).sum::<f64>() / m.len() as f64).sqrt() };
        Ok(IcpResult {
            transform: t,
            inliers: m.len(),
            overlap: m.len() as f64 / src.len() as f64,
            inlier_rmse: rmse,
            iterations,
        })
    }
}

/// Refines `initial` by ICP of `src` onto `tgt` (one run; [`IcpTarget`] prepares a target for several).
pub fn icp(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    initial: &Isometry3<f64>,
    settings: &IcpSettings,
) -> Result<IcpResult, RegistrationError> {
    if src.len() < 3 {
        return Err(RegistrationError::TooFewCorrespondences { found: src.len().min(tgt.len()), required: 3 });
    }
    IcpTarget::new(tgt, settings.metric)?.align(src, initial, settings)
}

/// Unit normal of every target point: the least-variance direction of it and its 9 nearest neighbours.
fn normals(tgt: &[[f32; 3]], tree: &ImmutableKdTree<f32, 3>) -> Vec<Vector3<f64>> {
    let k = std::num::NonZero::new(10).expect("10 > 0");
    tgt.par_iter()
        .map(|p| {
            let nn = tree.query(p).nearest_n::<SquaredEuclidean<f32>>(k).execute();
            let q: Vec<Vector3<f64>> = nn.iter().map(|h| v64(tgt[h.item as usize])).collect();
            let mean = q.iter().sum::<Vector3<f64>>() / q.len() as f64;
            let cov = q.iter().fold(Matrix3::zeros(), |c, x| c + (x - mean) * (x - mean).transpose());
            let eig = cov.symmetric_eigen();
            eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned()
        })
        .collect()
}

/// One Gauss-Newton step of the point-to-plane distances `n . (T p - q)`, linearised in a small rotation `w`
/// and translation `v` applied after `t`: residual `r + (Tp x n) . w + n . v`. `None` when the 6 x 6 system
/// is singular (all normals parallel: the pose is not determined).
fn plane_step(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    normals: &[Vector3<f64>],
    m: &[(usize, usize, f32)],
    t: &Isometry3<f64>,
) -> Option<Isometry3<f64>> {
    // Normal equations: (sum J^T J) x = -sum J^T r, J = [Tp x n, n]  // (6, 6), (6,)
    let apply = point_map(t);
    let (a, b) = m
        .par_iter()
        .map(|&(i, j, _)| {
            let p = v64(apply(src[i]));
            let n = normals[j];
            let r = n.dot(&(p - v64(tgt[j])));
            let c = p.cross(&n);
            let jac = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
            (jac * jac.transpose(), jac * r)
        })
        .reduce(|| (Matrix6::zeros(), Vector6::zeros()), |x, y| (x.0 + y.0, x.1 + y.1));
    let x = a.cholesky()?.solve(&(-b));
    // The so(3) exponential of the rotation part (nalgebra's Rodrigues).
    let rotation = nalgebra::Rotation3::new(Vector3::new(x[0], x[1], x[2])).into_inner();
    let step = from_rotation_translation(&rotation, &Vector3::new(x[3], x[4], x[5]));
    Some(step * t)
}

fn v64(p: [f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::{apply_all, from_axis_angle, from_rotation_translation};
    use crate::eval::metrics::{rre_deg, rte};
    use nalgebra::{Matrix4, Vector3};

    #[test]
    fn recovers_a_small_offset_on_a_structured_cloud() {
        // Random points on three orthogonal planes (a corner): well constrained, no grid aliasing.
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut src = Vec::new();
        for _ in 0..3000 {
            let (u, v): (f32, f32) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
            src.extend([[u, v, 0.0], [u, 0.0, v], [0.0, u, v]]);
        }
        let truth = from_rotation_translation(
            &from_axis_angle(&Vector3::new(0.2, 1.0, 0.3).normalize(), 0.04),
            &Vector3::new(0.02, -0.015, 0.0),
        );
        let tgt = apply_all(&truth, &src);
        for metric in [IcpMetric::PointToPoint, IcpMetric::PointToPlane] {
            let s = IcpSettings { max_correspondence_distance: 0.1, max_iterations: 200, tolerance: 1e-9, metric };
            let r = icp(&src, &tgt, &Isometry3::identity(), &s).expect("icp");
            assert!(rre_deg(&r.transform, &truth) < 0.1, "{metric:?}: {}", r.transform);
            assert!(rte(&r.transform, &truth) < 1e-3, "{metric:?}");
            assert!(r.overlap > 0.99, "{metric:?}");
        }
    }

    /// Two different random samplings of the same corner: point-to-point is pulled by the sampling, point-to-plane
    /// lands on the surface (the reason the registrar refines with it on voxelised, capped clouds).
    #[test]
    fn point_to_plane_is_unbiased_between_different_samplings() {
        use rand::{RngExt, SeedableRng};
        let corner = |seed: u64, n: usize| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut pts = Vec::new();
            for _ in 0..n {
                let (u, v): (f32, f32) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
                pts.extend([[u, v, 0.0], [u, 0.0, v], [0.0, u, v]]);
            }
            pts
        };
        let truth = from_rotation_translation(
            &from_axis_angle(&Vector3::new(1.0, 0.3, 0.2).normalize(), 0.03),
            &Vector3::new(-0.01, 0.02, 0.015),
        );
        let (src, tgt) = (corner(1, 800), apply_all(&truth, &corner(2, 800)));
        let s = IcpSettings {
            max_correspondence_distance: 0.1,
            max_iterations: 100,
            tolerance: 1e-9,
            metric: IcpMetric::PointToPlane,
        };
        let r = icp(&src, &tgt, &Isometry3::identity(), &s).expect("icp");
        let t_err = rte(&r.transform, &truth);
        assert!(rre_deg(&r.transform, &truth) < 0.2 && t_err < 3e-3, "{t_err} {}", r.transform);
    }

    /// A single plane leaves three degrees of freedom free: point-to-plane stops (singular system) instead of
    /// returning a made-up pose, and the result stays at the start.
    #[test]
    fn point_to_plane_on_one_plane_keeps_the_start() {
        let src: Vec<[f32; 3]> = (0..400).map(|i| [(i % 20) as f32 * 0.05, (i / 20) as f32 * 0.05, 0.0]).collect();
        let r = icp(
            &src,
            &src,
            &Isometry3::identity(),
            &IcpSettings { max_correspondence_distance: 0.1, ..IcpSettings::default() },
        )
        .expect("icp");
        let m = r.transform.to_homogeneous();
        assert!(m.iter().all(|v| v.is_finite()));
        assert!((m - Matrix4::identity()).norm() < 1e-6, "{}", r.transform);
    }
}
