//! The pose estimator a request asks for.

use crate::wire_enum::wire_enum;

wire_enum! {
    /// How the pose is fitted to the correspondences (a request without one gets the preset's).
    ///
    /// ```
    /// use cofinet_vocab::Estimator;
    /// assert_eq!(Estimator::from_name("clique"), Some(Estimator::Clique));
    /// assert_eq!(Estimator::from_wire(Estimator::Ransac as u32), Some(Estimator::Ransac));
    /// ```
    pub enum Estimator {
        /// RANSAC over samples of three (four for KITTI), at the preset's inlier distance.
        Ransac = 1 => ["ransac"],
        /// Cliques of the pairwise-consistency graph, at the preset's inlier distance.
        Clique = 2 => ["clique"],
    }
}
