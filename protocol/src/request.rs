//! The request's user header.

use crate::{FLOATS_PER_POINT, PROTOCOL_VERSION};
use iceoryx2::prelude::ZeroCopySend;

/// Bits of [`RequestHeader::flags`].
#[derive(Debug)]
pub struct RequestFlags;

impl RequestFlags {
    /// Refine the pose with ICP after RANSAC (point-to-plane, on the prepared clouds), whatever the preset says.
    pub const ICP: u32 = 1;
    /// Return the correspondences in the response payload.
    pub const CORRESPONDENCES: u32 = 1 << 1;
    /// Return the RANSAC pose unrefined, even where the preset refines by default. Excludes [`Self::ICP`].
    pub const NO_ICP: u32 = 1 << 2;
    /// Refuse a cloud with a non-finite point (`InvalidInput`) instead of dropping such points (the default,
    /// as for organised depth-camera clouds, whose invalid pixels are NaN).
    pub const KEEP_INVALID: u32 = 1 << 3;
    /// [`RequestHeader::guess`] holds an initial estimate of the transform (e.g. the odometry's motion
    /// prediction). The service refines it by ICP beside the estimated poses and returns whichever fits the
    /// clouds better (`ResponseHeader::pose_source` says when it was the guess).
    pub const GUESS: u32 = 1 << 4;
}

/// Header of one registration request. The `[f32]` payload holds `3 * (n_src + n_tgt)` floats: the source
/// points first, then the target points.
///
/// ```
/// use cofinet_protocol::{RequestHeader, PROTOCOL_VERSION};
/// let h = RequestHeader::new(7, 100, 120);
/// assert_eq!(h.version, PROTOCOL_VERSION);
/// assert_eq!(h.payload_len(), 660);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cofinet::RequestHeader")]
#[repr(C)]
pub struct RequestHeader {
    /// Must equal [`PROTOCOL_VERSION`].
    pub version: u32,
    /// [`RequestFlags`] bits.
    pub flags: u32,
    /// Chosen by the client, echoed in the response and in the service's logs.
    pub request_id: u64,
    /// Id (`UniqueListenerId::value()`) of the client's listener on the reply event service: the service
    /// wakes only this listener. 0: wake nobody (the client polls).
    pub reply_to: u128,
    /// Number of source points.
    pub n_src: u32,
    /// Number of target points.
    pub n_tgt: u32,
    /// [`Preset`](crate::Preset) as `u32`; 0 keeps the service's.
    pub preset: u32,
    /// Input voxel size in metres; 0 keeps the preset's.
    pub voxel_size: f32,
    /// Learned correspondences sampled for the estimator; 0 keeps the preset's.
    pub samples: u32,
    /// Time budget in milliseconds from the moment the service receives the request; 0: none. A request
    /// still queued when it runs out is answered with `DeadlineExceeded` without running the engine.
    pub deadline_ms: u32,
    /// [`MatchSource`](crate::MatchSource) as `u32`: which correspondences feed the estimator; 0 keeps the preset's.
    pub matches: u32,
    /// [`Estimator`](crate::Estimator) as `u32`; 0 keeps the preset's.
    pub estimator: u32,
    /// 4x4 row-major rigid transform, source into target (metres), read when [`RequestFlags::GUESS`] is set.
    pub guess: [f64; 16],
}

impl RequestHeader {
    /// A header for the current protocol version with default options.
    pub fn new(request_id: u64, n_src: u32, n_tgt: u32) -> Self {
        Self {
            version: PROTOCOL_VERSION,
            flags: 0,
            request_id,
            reply_to: 0,
            n_src,
            n_tgt,
            preset: 0,
            voxel_size: 0.0,
            samples: 0,
            deadline_ms: 0,
            matches: 0,
            estimator: 0,
            guess: crate::IDENTITY,
        }
    }

    /// Floats the payload must hold for the counts in this header (saturating).
    pub fn payload_len(&self) -> usize {
        (self.n_src as usize).saturating_add(self.n_tgt as usize).saturating_mul(FLOATS_PER_POINT)
    }

    /// Whether a flag bit is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }
}

impl Default for RequestHeader {
    fn default() -> Self {
        Self::new(0, 0, 0)
    }
}
