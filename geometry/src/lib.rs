//! # cofinet-geometry
//!
//! The pure-Rust core of cofinet-rs: everything around the CoFiNet network that needs no tensor library.
//!
//! - [`cloud`]: voxel grids, radius neighbours, the KPConv pyramid, rigid transforms on points.
//! - [`features`]: normals and FPFH descriptors, mutual matches in feature space.
//! - [`registration`]: Kabsch/SVD, RANSAC and consistency-graph cliques on correspondences, ICP.
//! - [`odometry`]: scan-to-map tracking of LiDAR sequences (KISS-ICP), keyframes and loop candidates.
//! - [`eval`]: Inlier Ratio, Feature Matching Recall, Registration Recall, RRE, RTE.
//! - [`synth`]: procedural indoor scenes and a simulated depth camera with exact ground truth.
//!
//! Conventions: metres; points are `[f32; 3]`; transforms are `nalgebra::Isometry3<f64>` mapping source into
//! target (`tgt = T * src`).

pub mod cloud;
pub mod eval;
pub mod features;
pub mod odometry;
pub mod registration;
pub mod synth;
