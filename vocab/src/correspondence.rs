//! One correspondence between the two clouds.

/// A putative match: `src` indexes the source points, `tgt` the target points (both from 0, as given).
///
/// ```
/// use cofinet_vocab::Correspondence;
/// let c = Correspondence { src: 4, tgt: 9, confidence: 0.5 };
/// assert!(c.confidence <= 1.0);
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Correspondence {
    /// Index into the source points.
    pub src: u32,
    /// Index into the target points.
    pub tgt: u32,
    /// Confidence in [0, 1] (CoFiNet's c_global).
    pub confidence: f32,
}
