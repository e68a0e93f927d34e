//! The checks every request passes before it reaches the engine.

use crate::Limits;
use cofinet_protocol::{FLOATS_PER_POINT, PROTOCOL_VERSION, RegisterOptions, RequestHeader, StatusCode};

/// A request answered without running the engine.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rejection {
    /// The status of the answer.
    pub code: StatusCode,
    /// Which check failed, for the client.
    pub message: String,
}

impl Rejection {
    /// A rejection with `code`.
    pub fn new(code: StatusCode, message: impl Into<String>) -> Self {
        Self { code, message: message.into() }
    }

    fn invalid(message: impl Into<String>) -> Self {
        Self::new(StatusCode::InvalidInput, message)
    }
}

/// The header checks, cheap and before anything is copied: protocol version, options, counts against the
/// payload length, at least 3 and at most `limits.max_points` points per cloud.
///
/// ```
/// use cofinet_protocol::{RequestHeader, StatusCode};
/// use cofinet_service::{Limits, validate::check_header};
/// let h = RequestHeader::new(1, 2, 5);
/// let err = check_header(&h, 21, &Limits::default()).unwrap_err();
/// assert_eq!(err.code, StatusCode::InvalidInput);
/// assert!(err.message.contains("src has 2 points"));
/// ```
pub fn check_header(header: &RequestHeader, payload_len: usize, limits: &Limits) -> Result<RegisterOptions, Rejection> {
    if header.version != PROTOCOL_VERSION {
        return Err(Rejection::new(
            StatusCode::VersionMismatch,
            format!("request has protocol version {}, this service speaks {PROTOCOL_VERSION}", header.version),
        ));
    }
    let options = RegisterOptions::decode(header).map_err(Rejection::invalid)?;
    if header.payload_len() != payload_len {
        return Err(Rejection::invalid(format!(
            "header counts n_src = {} + n_tgt = {} points need {} floats, the payload has {payload_len}",
            header.n_src,
            header.n_tgt,
            header.payload_len()
        )));
    }
    for (name, n) in [("src", header.n_src), ("tgt", header.n_tgt)] {
        if n == 0 {
            return Err(Rejection::invalid(format!("{name} is empty")));
        }
        if n < 3 {
            return Err(Rejection::invalid(format!("{name} has {n} points, at least 3 are needed")));
        }
        if n > limits.max_points {
            return Err(Rejection::new(
                StatusCode::TooLarge,
                format!("{name} has {n} points, this service accepts at most {}", limits.max_points),
            ));
        }
    }
    Ok(options)
}

/// Copies one cloud out of the payload and checks it: every coordinate finite, not all points identical.
///
/// ```
/// use cofinet_service::validate::copy_cloud;
/// let err = copy_cloud("tgt", &[1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 1.0, 2.0, 3.0]).unwrap_err();
/// assert!(err.message.contains("identical"));
/// ```
pub fn copy_cloud(name: &str, floats: &[f32]) -> Result<Vec<[f32; 3]>, Rejection> {
    let (points, rest) = floats.as_chunks::<FLOATS_PER_POINT>();
    if !rest.is_empty() {
        return Err(Rejection::invalid(format!("{name} payload is not a multiple of 3 floats")));
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for (i, p) in points.iter().enumerate() {
        for k in 0..3 {
            let v = p[k];
            if !v.is_finite() {
                return Err(Rejection::invalid(format!("{name} point {i} has a non-finite coordinate ({v})")));
            }
            lo[k] = lo[k].min(v);
            hi[k] = hi[k].max(v);
        }
    }
    if (0..3).all(|k| hi[k] <= lo[k]) {
        return Err(Rejection::invalid(format!("all {} {name} points are identical (zero extent)", points.len())));
    }
    Ok(points.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize) -> Vec<f32> {
        (0..n * 3).map(|i| i as f32).collect()
    }

    #[test]
    fn every_check_has_its_status() {
        let limits = Limits { max_points: 10, ..Limits::default() };
        let ok = RequestHeader::new(1, 4, 5);
        assert!(check_header(&ok, 27, &limits).is_ok());
        let cases = [
            (RequestHeader { version: 9, ..ok }, 27, StatusCode::VersionMismatch),
            (ok, 26, StatusCode::InvalidInput),
            (RequestHeader { n_src: 0, ..ok }, 15, StatusCode::InvalidInput),
            (RequestHeader { n_tgt: 2, ..ok }, 18, StatusCode::InvalidInput),
            (RequestHeader { n_src: 11, ..ok }, 48, StatusCode::TooLarge),
            (RequestHeader { preset: 77, ..ok }, 27, StatusCode::InvalidInput),
            (RequestHeader { voxel_size: f32::NAN, ..ok }, 27, StatusCode::InvalidInput),
        ];
        for (h, len, code) in cases {
            assert_eq!(check_header(&h, len, &limits).map_err(|r| r.code), Err(code), "{h:?}");
        }
    }

    #[test]
    fn counts_overflow_is_a_mismatch_not_a_panic() {
        let h = RequestHeader::new(1, u32::MAX, u32::MAX);
        assert_eq!(check_header(&h, 9, &Limits::default()).map_err(|r| r.code), Err(StatusCode::InvalidInput));
    }

    #[test]
    fn points_must_be_finite_and_spread() {
        assert_eq!(copy_cloud("src", &cloud(4)).map(|c| c.len()), Ok(4));
        let mut bad = cloud(4);
        bad[7] = f32::INFINITY;
        assert!(copy_cloud("src", &bad).is_err_and(|r| r.message.contains("point 2")));
        bad[7] = f32::NAN;
        assert!(copy_cloud("src", &bad).is_err());
        assert!(copy_cloud("src", &[0.5; 12]).is_err());
    }
}
