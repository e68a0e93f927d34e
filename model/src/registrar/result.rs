//! What a registration returns: the pose with its support, the verdict, the correspondences and timings.

use super::verdict::{Support, Verdict};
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
    /// Geometric descriptors and their matching (zero when the preset uses learned matches only).
    pub features_us: u64,
    /// The network stages.
    pub network: StageTimings,
    /// Sampling, the estimator on each correspondence set, ICP and the verdict.
    pub pose_us: u64,
    /// Everything.
    pub total_us: u64,
}

/// The result of one registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// Maps src into tgt: tgt = T * src.
    pub transform: Matrix4<f64>,
    /// Correspondences that fed the estimator (sampled learned ones, geometric ones, or both) within its
    /// inlier distance under `transform`.
    pub inliers: usize,
    /// `inliers` / those correspondences.
    pub fitness: f64,
    /// RMS residual of the inliers in metres.
    pub inlier_rmse: f64,
    /// What ICP did, when it ran.
    pub refinement: Option<Refinement>,
    /// All correspondences the network found (before sampling).
    pub num_correspondences: usize,
    /// Geometric (FPFH) correspondences found, when the preset uses them.
    pub geometric_matches: usize,
    /// The network's correspondences, when asked for.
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
    /// Per-stage times.
    pub timings: Timings,
}

/// Which candidate pose a registration returns: the estimator's on which correspondences, or the guess
/// (each refined by ICP when it runs; the largest verified overlap wins).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PoseSource {
    /// The network's correspondences.
    #[default]
    Learned,
    /// The geometric (FPFH) correspondences.
    Geometric,
    /// The union of both.
    Both,
    /// The caller's initial guess refined by ICP.
    Guess,
}

impl PoseSource {
    /// `learned`, `geometric`, `both` or `guess`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Learned => "learned",
            Self::Geometric => "geometric",
            Self::Both => "both",
            Self::Guess => "guess",
        }
    }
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
