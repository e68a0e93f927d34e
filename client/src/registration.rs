//! A successful registration as the client sees it.

use cofinet_protocol::{Correspondence, PoseSource, ResponseFlags, ResponseHeader, StageTimings};

/// The service's answer to a registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The request's id.
    pub request_id: u64,
    /// Maps source into target: `tgt = T * src`.
    pub transform: [[f64; 4]; 4],
    /// Correspondences that fed the estimator and agree with the transform.
    pub inliers: u32,
    /// The verified overlap: the fraction of the (prepared) source within the refinement distance of the
    /// target under the transform.
    pub overlap: f32,
    /// RMS residual (metres): ICP's when it ran, else the estimator's.
    pub inlier_rmse: f32,
    /// `inliers` over the correspondences that fed the estimator, in [0, 1].
    pub confidence: f32,
    /// Whether the engine trusts the transform; if not, treat the registration as failed.
    pub confident: bool,
    /// Answered after the request's deadline (the engine had started in time and finished late).
    pub late: bool,
    /// Learned and geometric correspondences both fed the estimator, and the candidate of the geometric
    /// ones alone ends at this pose (one of the confidence rule's checks).
    pub geometric_agrees: bool,
    /// Why not, when not confident (e.g. "not registered: no pose hypothesis passed the estimator's checks").
    pub doubt: Option<String>,
    /// 6x6 information matrix of the pose over (rotation about x, y, z; translation x, y, z), metres, in the
    /// convention of Open3D's `get_information_matrix_from_point_clouds` and the 3DMatch `gt.info`: what a
    /// pose-graph edge needs. Zero without a pose.
    pub information: [[f64; 6]; 6],
    /// Source and target points the service dropped for a non-finite coordinate.
    pub dropped: [u32; 2],
    /// Which candidate the transform is: the estimator's pose on learned, geometric or both correspondences,
    /// or the request's guess refined by ICP (only with `RegisterOptions::guess`); `None` for a value this
    /// client does not know.
    pub pose_source: Option<PoseSource>,
    /// Size of the consistency clique the pose was fitted on (the clique estimator), else 0.
    pub clique: u32,
    /// Engine stages (microseconds).
    pub timings: StageTimings,
    /// Queue wait in the service (microseconds).
    pub queue_us: u64,
    /// Receipt to response in the service (microseconds).
    pub service_us: u64,
    /// Correspondences, if asked for.
    pub correspondences: Vec<Correspondence>,
}

impl Registration {
    pub(crate) fn from_wire(h: &ResponseHeader, correspondences: &[Correspondence]) -> Self {
        Self {
            request_id: h.request_id,
            transform: h.transform_rows(),
            inliers: h.inliers,
            overlap: h.overlap,
            inlier_rmse: h.inlier_rmse,
            confidence: h.confidence,
            confident: h.has(ResponseFlags::CONFIDENT),
            late: h.has(ResponseFlags::LATE),
            geometric_agrees: h.has(ResponseFlags::GEOMETRIC_AGREES),
            doubt: (!h.has(ResponseFlags::CONFIDENT) && !h.message.as_str().is_empty())
                .then(|| h.message.as_str().to_owned()),
            information: std::array::from_fn(|i| std::array::from_fn(|j| h.information[i * 6 + j])),
            dropped: h.dropped,
            pose_source: h.pose_source(),
            clique: h.clique,
            timings: h.timings(),
            queue_us: h.queue_us,
            service_us: h.service_us,
            correspondences: correspondences.to_vec(),
        }
    }

    /// Applies the transform to points (e.g. to align the source with the target).
    ///
    /// ```
    /// # let mut r = cofinet_ipc_client::Registration::identity_for_docs();
    /// r.transform[0][3] = 2.0;
    /// assert_eq!(r.apply(&[[1.0, 0.0, 0.0]]), vec![[3.0, 0.0, 0.0]]);
    /// ```
    pub fn apply(&self, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
        let t = &self.transform;
        points
            .iter()
            .map(|p| {
                let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                std::array::from_fn(|r| (t[r][0] * x + t[r][1] * y + t[r][2] * z + t[r][3]) as f32)
            })
            .collect()
    }

    #[doc(hidden)]
    pub fn identity_for_docs() -> Self {
        Self::from_wire(&ResponseHeader::default(), &[])
    }
}
