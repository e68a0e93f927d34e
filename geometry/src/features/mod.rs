//! Hand-crafted local descriptors for geometric correspondences beside the learned ones: surface normals by
//! PCA, Fast Point Feature Histograms (Rusu et al., *Fast Point Feature Histograms (FPFH) for 3D
//! Registration*, ICRA 2009) and mutual nearest neighbours in feature space.
//!
//! ```
//! use cofinet_geometry::features::{GeometricSettings, geometric_correspondences};
//! // A corner of three planes and the same corner shifted: every descriptor finds its twin.
//! let mut src = Vec::new();
//! for i in 0..20 { for j in 0..20 {
//!     let (u, v) = (i as f32 * 0.05, j as f32 * 0.05);
//!     src.extend([[u, v, 0.0], [u, 0.0, v + 0.05], [0.0, u + 0.05, v + 0.05]]);
//! } }
//! let tgt: Vec<[f32; 3]> = src.iter().map(|p| [p[0] + 0.3, p[1], p[2]]).collect();
//! let matches = geometric_correspondences(&src, &tgt, &GeometricSettings::for_voxel(0.05));
//! assert!(!matches.is_empty());
//! ```

mod fpfh;
mod matching;
mod normals;

pub use fpfh::{FPFH_BINS, Fpfh, fpfh};
pub use matching::{FeatureMatch, mutual_matches};
pub use normals::estimate_normals;

use kiddo::ImmutableKdTree;

/// Radii of the geometric descriptors, in the clouds' units.
#[derive(Debug, Clone, PartialEq)]
pub struct GeometricSettings {
    /// Normals from the neighbours within this radius...
    pub normal_radius: f32,
    /// ... at most this many of them (the nearest).
    pub normal_max_nn: usize,
    /// FPFH over the neighbours within this radius...
    pub feature_radius: f32,
    /// ... at most this many of them (the nearest).
    pub feature_max_nn: usize,
    /// Where the clouds were seen from: normals are turned to face it (both clouds in their own frame).
    pub viewpoint: [f32; 3],
}

impl GeometricSettings {
    /// The usual scales for clouds voxelised at `voxel`: normals over 3 voxels, FPFH over 5.
    pub fn for_voxel(voxel: f32) -> Self {
        Self {
            normal_radius: 3.0 * voxel,
            normal_max_nn: 30,
            feature_radius: 5.0 * voxel,
            feature_max_nn: 100,
            viewpoint: [0.0; 3],
        }
    }
}

/// FPFH descriptors of both clouds and their mutual nearest neighbours in feature space: `(src index,
/// tgt index, feature distance)`, in source order.
pub fn geometric_correspondences(src: &[[f32; 3]], tgt: &[[f32; 3]], s: &GeometricSettings) -> Vec<FeatureMatch> {
    let describe = |points: &[[f32; 3]]| -> Vec<Fpfh> {
        let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(points) else { return Vec::new() };
        let normals = estimate_normals(points, &tree, s.normal_radius, s.normal_max_nn, s.viewpoint);
        fpfh(points, &normals, &tree, s.feature_radius, s.feature_max_nn)
    };
    let (fs, ft) = rayon::join(|| describe(src), || describe(tgt));
    mutual_matches(&fs, &ft)
}
