//! Point clouds: finite points, voxel grids, radius neighbours, the KPConv pyramid and SE(3) helpers on points.

pub mod finite;
pub mod neighbors;
pub mod pyramid;
pub mod se3;
pub mod voxel;

pub use finite::{finite_points, first_non_finite, is_finite};
pub use neighbors::{Neighbors, SupportIndex, batch_radius_neighbors};
pub use pyramid::{Level, Pyramid, PyramidSettings};
pub use voxel::{bounds, grid_subsample, grid_subsample_with_first, voxel_filter, voxel_filter_indices};
