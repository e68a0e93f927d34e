//! The response's user header.

use crate::{FixedText, PoseSource, StageTimings, StatusCode};
use cofinet_vocab::STAGE_NAMES;
use iceoryx2::prelude::ZeroCopySend;

/// Bits of [`ResponseHeader::flags`].
#[derive(Debug)]
pub struct ResponseFlags;

impl ResponseFlags {
    /// The engine trusts the transform (enough inliers, verified overlap above its threshold). Without it the
    /// transform is a best effort: treat it as a failed registration.
    pub const CONFIDENT: u32 = 1;
    /// The answer came after the request's deadline: the engine had started on it in time and was not
    /// interrupted. The pose is as good as any other.
    pub const LATE: u32 = 2;
    /// Learned and geometric correspondences both fed the estimator, and the candidate fitted on the
    /// geometric ones alone ends at the returned pose.
    pub const GEOMETRIC_AGREES: u32 = 4;
}

/// Header of one response. The `[Correspondence]` payload holds `n_correspondences` entries.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("cofinet::ResponseHeader")]
#[repr(C)]
pub struct ResponseHeader {
    /// The protocol version of the service.
    pub version: u32,
    /// [`StatusCode`] as `u32`.
    pub status: u32,
    /// The request's id.
    pub request_id: u64,
    /// 4x4 row-major, maps source into target. Identity unless `status` is Ok.
    pub transform: [f64; 16],
    /// Correspondences that fed the estimator and agree with `transform` (within its inlier distance).
    pub inliers: u32,
    /// Correspondences in the payload.
    pub n_correspondences: u32,
    /// The verified overlap: the fraction of the prepared source within the refinement distance of the
    /// target under `transform` (ICP's overlap when ICP refined it).
    pub overlap: f32,
    /// RMS residual in metres: ICP's over the overlapping points when it ran, else the estimator's over its
    /// inliers.
    pub inlier_rmse: f32,
    /// `inliers` over the correspondences that fed the estimator, in [0, 1].
    pub confidence: f32,
    /// [`ResponseFlags`] bits.
    pub flags: u32,
    /// Engine stages in microseconds, in the order of [`STAGE_NAMES`] ([`ResponseHeader::timings`]).
    pub timings_us: [u64; STAGE_NAMES.len()],
    /// Time the request waited in the queue.
    pub queue_us: u64,
    /// From receipt to response, as the service saw it.
    pub service_us: u64,
    /// Human-readable detail (which check failed, the engine's error, why a pose is not confident).
    pub message: FixedText<192>,
    /// 6x6 information matrix of the pose, row-major, over (rotation about x, y, z; translation x, y, z) in
    /// metres: the sum over the overlapping point pairs of G^T G with G = [-[q]x | I] at the target point q
    /// (the convention of Open3D's `get_information_matrix_from_point_clouds` and the 3DMatch `gt.info`).
    /// Zero without a pose.
    pub information: [f64; 36],
    /// Points dropped from the source and the target for a non-finite coordinate.
    pub dropped: [u32; 2],
    /// [`PoseSource`] as `u32`: which candidate the transform is.
    pub pose_source: u32,
    /// Size of the consistency clique the pose was fitted on (the clique estimator), else 0.
    pub clique: u32,
}

/// The 4x4 identity, row-major.
pub const IDENTITY: [f64; 16] = [1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1., 0., 0., 0., 0., 1.];

impl ResponseHeader {
    /// A response without a result: identity transform, zero scores.
    ///
    /// ```
    /// use cofinet_protocol::{ResponseHeader, StatusCode};
    /// let h = ResponseHeader::failure(3, StatusCode::Busy, "queue full");
    /// assert_eq!(h.status_code(), Some(StatusCode::Busy));
    /// assert_eq!(h.message.as_str(), "queue full");
    /// ```
    pub fn failure(request_id: u64, status: StatusCode, message: &str) -> Self {
        Self { status: status as u32, request_id, message: FixedText::new(message), ..Self::default() }
    }

    /// The decoded status; `None` for a code this client does not know.
    pub fn status_code(&self) -> Option<StatusCode> {
        StatusCode::from_wire(self.status)
    }

    /// The transform as rows.
    pub fn transform_rows(&self) -> [[f64; 4]; 4] {
        let t = &self.transform;
        [[t[0], t[1], t[2], t[3]], [t[4], t[5], t[6], t[7]], [t[8], t[9], t[10], t[11]], [t[12], t[13], t[14], t[15]]]
    }

    /// Whether a flag bit is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// The engine's stage timings.
    pub fn timings(&self) -> StageTimings {
        StageTimings::from_array(self.timings_us)
    }

    /// The decoded pose source; `None` for a value this client does not know.
    pub fn pose_source(&self) -> Option<PoseSource> {
        PoseSource::from_wire(self.pose_source)
    }
}

impl Default for ResponseHeader {
    fn default() -> Self {
        Self {
            version: crate::PROTOCOL_VERSION,
            status: StatusCode::Ok as u32,
            request_id: 0,
            transform: IDENTITY,
            inliers: 0,
            n_correspondences: 0,
            overlap: 0.0,
            inlier_rmse: 0.0,
            confidence: 0.0,
            flags: 0,
            timings_us: [0; STAGE_NAMES.len()],
            queue_us: 0,
            service_us: 0,
            message: FixedText::default(),
            information: [0.0; 36],
            dropped: [0, 0],
            pose_source: PoseSource::Learned as u32,
            clique: 0,
        }
    }
}
