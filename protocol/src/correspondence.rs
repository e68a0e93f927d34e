//! One correspondence of the response payload: the wire's form of [`cofinet_vocab::Correspondence`].

use iceoryx2::prelude::ZeroCopySend;

/// A putative match: `src` indexes the request's source points, `tgt` its target points
/// (both from 0, as sent).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("cofinet::Correspondence")]
#[repr(C)]
pub struct Correspondence {
    /// Index into the source points.
    pub src: u32,
    /// Index into the target points.
    pub tgt: u32,
    /// Confidence in [0, 1] (CoFiNet's c_global).
    pub confidence: f32,
}

impl From<cofinet_vocab::Correspondence> for Correspondence {
    fn from(c: cofinet_vocab::Correspondence) -> Self {
        Self { src: c.src, tgt: c.tgt, confidence: c.confidence }
    }
}
