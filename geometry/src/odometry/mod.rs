//! Scan-to-map tracking of a LiDAR sequence after KISS-ICP (Vizzo, Guadagnino, Mersch, Wiesmann, Behley and
//! Stachniss, "KISS-ICP: In Defense of Point-to-Point ICP -- Simple, Accurate, and Robust Registration If
//! Done the Right Way", RA-L 2023), with a verdict on every step so that a full registration can take over
//! where tracking fails. One file a stage, in the order a scan goes through them:
//!
//! - [`preprocess`]: range crop, the map's and the registration's voxel samplings (Sec. III-B);
//! - [`tracker`]: the constant-velocity prediction (Sec. III-A), and the wiring of the stages;
//! - [`threshold`]: the adaptive correspondence threshold from the model's deviation (Sec. III-C);
//! - [`icp`]: robust point-to-point ICP against the map (Sec. III-D);
//! - [`local_map`]: the voxel-hash local map (Sec. III-E);
//! - [`keyframes`]: keyframes and loop candidates for a pose graph;
//! - [`pose_graph`]: a registration's information as a g2o edge's.
//!
//! No deskewing: scans are taken as rigid.
//!
//! ```
//! use cofinet_geometry::odometry::{Tracker, TrackerConfig};
//! // Two walls and a floor seen twice, the sensor 5 cm further along x the second time.
//! let scene: Vec<[f32; 3]> = (0..60)
//!     .flat_map(|i| (0..60).map(move |j| (i as f32 * 0.1, j as f32 * 0.1)))
//!     .flat_map(|(a, b)| [[a, b, 0.0], [a, 0.0, b], [0.0, a, b]])
//!     .collect();
//! let moved: Vec<[f32; 3]> = scene.iter().map(|p| [p[0] - 0.05, p[1], p[2]]).collect();
//! let mut tracker = Tracker::new(TrackerConfig::for_range(10.0));
//! assert!(tracker.track(&scene, None).verdict.is_ok());
//! let step = tracker.track(&moved, None);
//! assert!(step.verdict.is_ok());
//! assert!((step.pose.translation.x - 0.05).abs() < 0.01);
//! ```

pub mod icp;
pub mod keyframes;
pub mod local_map;
pub mod pose_graph;
pub mod preprocess;
pub mod threshold;
pub mod tracker;

pub use keyframes::{Keyframe, Keyframes};
pub use pose_graph::Edge;
pub use preprocess::scan_range;
pub use tracker::{Lost, LostRule, StageTimes, Step, Tracker, TrackerConfig};
