//! A successful registration as the client sees it.

use cofinet_protocol::{Correspondence, ResponseFlags, ResponseHeader, StageTimings};

/// The service's answer to a registration.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// The request's id.
    pub request_id: u64,
    /// Maps source into target: `tgt = T * src`.
    pub transform: [[f64; 4]; 4],
    /// Inlier correspondences.
    pub inliers: u32,
    /// Inlier ratio.
    pub fitness: f32,
    /// Inlier RMSE (metres).
    pub inlier_rmse: f32,
    /// Engine confidence in [0, 1].
    pub confidence: f32,
    /// Whether the engine trusts the transform; if not, treat the registration as failed.
    pub confident: bool,
    /// Why not, when not confident (e.g. "not registered: no RANSAC hypothesis passed its checks").
    pub doubt: Option<String>,
    /// 6x6 information matrix of the pose over (rotation about x, y, z; translation x, y, z), metres, in the
    /// convention of Open3D's `get_information_matrix_from_point_clouds` and the 3DMatch `gt.info`: what a
    /// pose-graph edge needs. Zero without a pose.
    pub information: [[f64; 6]; 6],
    /// Source and target points the service dropped for a non-finite coordinate.
    pub dropped: [u32; 2],
    /// The transform is the request's guess refined by ICP: it fitted the clouds better than the learned
    /// matcher's pose (only with `RegisterOptions::guess`).
    pub from_guess: bool,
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
            fitness: h.fitness,
            inlier_rmse: h.inlier_rmse,
            confidence: h.confidence,
            confident: h.has(ResponseFlags::CONFIDENT),
            doubt: (!h.has(ResponseFlags::CONFIDENT) && !h.message.as_str().is_empty())
                .then(|| h.message.as_str().to_owned()),
            information: std::array::from_fn(|i| std::array::from_fn(|j| h.information[i * 6 + j])),
            dropped: h.dropped,
            from_guess: h.has(ResponseFlags::FROM_GUESS),
            timings: h.timings,
            queue_us: h.queue_us,
            service_us: h.service_us,
            correspondences: correspondences.to_vec(),
        }
    }

    /// Applies the transform to points (e.g. to align the source with the target).
    ///
    /// ```
    /// # let mut r = cofinet_client::Registration::identity_for_docs();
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
