//! What a registration returns: the pose with its support, the verdict, the correspondences and timings.

use super::verdict::Verdict;
use crate::pipeline::StageTimings;
use nalgebra::{Matrix4, Matrix6};

/// A point correspondence (indices into the clouds as given to `register`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Index into `src`.
    pub src: usize,
    /// Index into `tgt`.
    pub tgt: usize,
    /// c_global = c_fine * c_coarse.
    pub confidence: f32,
}

/// Per-stage wall times in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Timings {
    /// Validation, voxelisation and capping.
    pub prepare_us: u64,
    /// The network stages.
    pub network: StageTimings,
    /// Sampling and RANSAC (or Kabsch).
    pub pose_us: u64,
    /// Everything.
    pub total_us: u64,
}

/// The result of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Maps src into tgt: tgt = T * src.
    pub transform: Matrix4<f64>,
    /// Inlier correspondences under `transform` (of the sampled ones).
    pub inliers: usize,
    /// Inliers / sampled correspondences.
    pub fitness: f64,
    /// RMS residual of the inliers in metres.
    pub inlier_rmse: f64,
    /// What ICP did, when it ran.
    pub refinement: Option<Refinement>,
    /// All correspondences the network found (before sampling).
    pub num_correspondences: usize,
    /// The correspondences, when asked for.
    pub correspondences: Option<Vec<Correspondence>>,
    /// Points per cloud that entered the network.
    pub points_used: [usize; 2],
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
    /// Per-stage times.
    pub timings: Timings,
}

/// Which candidate pose a registration returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PoseSource {
    /// The learned matcher's correspondences (RANSAC or Kabsch, then ICP when it runs).
    #[default]
    Matcher,
    /// The caller's initial guess refined by ICP: it fitted the clouds better than the matcher's pose.
    Guess,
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
    pub fitness: f64,
    /// RMS distance of those points in metres.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}
