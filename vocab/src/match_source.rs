//! Which correspondences feed the pose estimator.

use crate::wire_enum::wire_enum;

wire_enum! {
    /// The correspondences the pose estimator runs on (a request without one gets the preset's).
    ///
    /// ```
    /// use cofinet_vocab::MatchSource;
    /// assert_eq!(MatchSource::from_name("both"), Some(MatchSource::Both));
    /// assert_eq!(MatchSource::from_wire(MatchSource::Geometric as u32), Some(MatchSource::Geometric));
    /// assert_eq!(MatchSource::from_wire(9), None);
    /// ```
    pub enum MatchSource {
        /// The network's (a c_global-weighted sample of the fine matches): the paper's protocol.
        Learned = 1 => ["learned"],
        /// FPFH descriptors of the prepared clouds, mutual nearest neighbours in feature space.
        Geometric = 2 => ["geometric"],
        /// Both: the estimator runs on the learned, the geometric and their union, and the poses compete.
        Both = 3 => ["both"],
    }
}
