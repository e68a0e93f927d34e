//! What a registration returns: the pose with its support, the verdict, the correspondences and timings.

use crate::verdict::{Support, Verdict};
use cofinet_vocab::{Correspondence, PoseSource, StageTimings};
use nalgebra::{Isometry3, Matrix6};

/// The result of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Maps src into tgt: tgt = T * src.
    pub transform: Isometry3<f64>,
    /// Correspondences that fed the estimator (sampled learned ones, geometric ones, or both) within its
    /// inlier distance under `transform`.
    pub inliers: usize,
    /// `inliers` / those correspondences.
    pub inlier_fraction: f64,
    /// RMS residual of the inliers in metres.
    pub inlier_rmse: f64,
    /// What ICP did, when it ran.
    pub refinement: Option<Refinement>,
    /// All correspondences the network found (before sampling).
    pub num_correspondences: usize,
    /// Geometric (FPFH) correspondences found, when the preset uses them.
    pub geometric_matches: usize,
    /// The network's correspondences with c_global = c_fine * c_coarse (indices into the clouds as given),
    /// when asked for.
    pub correspondences: Option<Vec<Correspondence>>,
    /// Points per cloud that entered the network.
    pub points_used: [usize; 2],
    /// What supports the pose, as the confidence rule saw it.
    pub support: Support,
    /// Whether to trust the pose, and why not.
    pub verdict: Verdict,
    /// 6x6 information matrix of the pose over (rotation about x, y, z; translation x, y, z), metres: the
    /// sum of G^T G with G = [-[q]x | I] over the target points q that a prepared source point lies within
    /// the refinement distance of under the pose (Open3D's `get_information_matrix_from_point_clouds`, the
    /// 3DMatch `gt.info` convention). Zero without a pose.
    pub information: Matrix6<f64>,
    /// Points of the source and the target dropped for a non-finite coordinate.
    pub dropped: [usize; 2],
    /// Where the pose comes from.
    pub pose_source: PoseSource,
    /// Per-stage times: `pyramid` holds the voxelisation and the pyramid, `ransac` the pose stage (the
    /// estimator on each correspondence set, ICP, the verdict), `total` everything.
    pub timings: StageTimings,
}

impl Registration {
    /// Whether the pose passed the confidence rule (the service's CONFIDENT flag).
    pub fn confident(&self) -> bool {
        self.verdict.is_confident()
    }
}

/// The ICP refinement's outcome (distances in the input's units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// Prepared source points with a target point within the ICP distance under the refined pose.
    pub inliers: usize,
    /// `inliers` / prepared source points.
    pub overlap: f64,
    /// RMS distance of those points in metres.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}
