//! Where the returned pose comes from.

use crate::wire_enum::wire_enum;

wire_enum! {
    /// Which candidate won: the estimator's pose on which correspondences, or the request's guess (each
    /// refined by ICP where the preset or the request asks for it; the largest verified overlap wins).
    ///
    /// ```
    /// use cofinet_vocab::PoseSource;
    /// assert_eq!(PoseSource::from_wire(PoseSource::Guess as u32), Some(PoseSource::Guess));
    /// assert_eq!(PoseSource::Both.name(), "both");
    /// ```
    #[derive(Default)]
    pub enum PoseSource {
        /// The network's correspondences.
        #[default]
        Learned = 0 => ["learned"],
        /// FPFH correspondences.
        Geometric = 1 => ["geometric"],
        /// The union of both.
        Both = 2 => ["both"],
        /// The request's guess refined by ICP.
        Guess = 3 => ["guess"],
    }
}
