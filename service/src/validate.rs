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
/// use cofinet_daemon::{Limits, validate::check_header};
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

/// Checks one cloud (the service's own copy of it): every coordinate finite, not all points
/// identical.
///
/// ```
/// use cofinet_daemon::validate::check_cloud;
/// let err = check_cloud("tgt", &[1.0, 2.0, 3.0, 1.0, 2.0, 3.0, 1.0, 2.0, 3.0]).unwrap_err();
/// assert!(err.message.contains("identical"));
/// ```
pub fn check_cloud(name: &str, floats: &[f32]) -> Result<(), Rejection> {
    if !floats.len().is_multiple_of(FLOATS_PER_POINT) {
        return Err(Rejection::invalid(format!("{name} payload is not a multiple of 3 floats")));
    }
    // Step 1: one branch-free pass over blocks of 4 points (12 lanes, so the compiler vectorises it):
    // per-lane bounds, and a poison sum that stays 0 unless a lane saw NaN or an infinity (x * 0 = NaN).
    const LANES: usize = 4 * FLOATS_PER_POINT;
    let (blocks, _) = floats.as_chunks::<LANES>();
    let mut lo = [f32::INFINITY; LANES];
    let mut hi = [f32::NEG_INFINITY; LANES];
    let mut poison = [0.0f32; LANES];
    for block in blocks {
        for j in 0..LANES {
            let v = block[j];
            poison[j] += v * 0.0;
            lo[j] = lo[j].min(v);
            hi[j] = hi[j].max(v);
        }
    }
    // Step 2: the points after the last whole block, one at a time.
    let mut finite = poison.iter().all(|p| *p == 0.0);
    for (j, v) in floats.iter().enumerate().skip(blocks.len() * LANES) {
        finite &= v.is_finite();
        lo[j % FLOATS_PER_POINT] = lo[j % FLOATS_PER_POINT].min(*v);
        hi[j % FLOATS_PER_POINT] = hi[j % FLOATS_PER_POINT].max(*v);
    }
    // Step 3: on poison, find the first bad point for the message (the slow path runs only on bad input).
    if !finite && let Some(j) = floats.iter().position(|v| !v.is_finite()) {
        return Err(Rejection::invalid(format!(
            "{name} point {} has a non-finite coordinate ({})",
            j / FLOATS_PER_POINT,
            floats[j]
        )));
    }
    // Step 4: the extent per axis (lanes j, j + 3, j + 6, j + 9 hold axis j).
    let spread = (0..FLOATS_PER_POINT).any(|k| {
        let axis =
            |a: &[f32; LANES], f: fn(f32, f32) -> f32| (k..LANES).step_by(FLOATS_PER_POINT).map(|j| a[j]).reduce(f);
        matches!((axis(&hi, f32::max), axis(&lo, f32::min)), (Some(h), Some(l)) if h > l)
    });
    if !spread {
        return Err(Rejection::invalid(format!(
            "all {} {name} points are identical (zero extent)",
            floats.len() / FLOATS_PER_POINT
        )));
    }
    Ok(())
}

/// [`check_cloud`] for a request that lets the engine drop non-finite points (the default): such points do
/// not count, and the finite ones must pass the checks. Returns how many points will be dropped.
///
/// ```
/// use cofinet_daemon::validate::check_cloud_dropping_invalid;
/// let floats = [0.0, 0.0, 0.0, f32::NAN, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
/// assert_eq!(check_cloud_dropping_invalid("src", &floats), Ok(1));
/// ```
pub fn check_cloud_dropping_invalid(name: &str, floats: &[f32]) -> Result<usize, Rejection> {
    match check_cloud(name, floats) {
        Ok(()) => Ok(0),
        Err(r) if floats.iter().all(|v| v.is_finite()) => Err(r),
        Err(_) => {
            let (finite, _) = cofinet_geometry::cloud::finite_points(floats.as_chunks::<FLOATS_PER_POINT>().0);
            let (n, kept) = (floats.len() / FLOATS_PER_POINT, finite.len());
            if kept < 3 {
                return Err(Rejection::invalid(format!(
                    "{name} has {kept} finite points (of {n}), at least 3 are needed"
                )));
            }
            check_cloud(name, finite.as_flattened()).map(|()| n - kept)
        }
    }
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
        assert_eq!(check_cloud("src", &cloud(4)), Ok(()));
        let mut bad = cloud(4);
        bad[7] = f32::INFINITY;
        assert!(check_cloud("src", &bad).is_err_and(|r| r.message.contains("point 2")));
        bad[7] = f32::NAN;
        assert!(check_cloud("src", &bad).is_err());
        assert!(check_cloud("src", &[0.5; 12]).is_err());
    }

    #[test]
    fn dropping_counts_the_invalid_points_and_checks_the_rest() {
        let mut c = cloud(5);
        c[4] = f32::NAN;
        c[12] = f32::INFINITY;
        assert_eq!(check_cloud_dropping_invalid("src", &c), Ok(2));
        assert_eq!(check_cloud_dropping_invalid("src", &cloud(5)), Ok(0));
        c[0] = f32::NAN;
        assert!(check_cloud_dropping_invalid("src", &c).is_err_and(|r| r.message.contains("2 finite points (of 5)")));
        let mut same = vec![0.5f32; 12];
        same[3] = f32::NAN;
        assert!(check_cloud_dropping_invalid("src", &same).is_err_and(|r| r.message.contains("identical")));
    }

    #[test]
    fn the_block_pass_and_the_tail_agree_with_a_plain_scan() {
        // Every length around the 4-point blocks, a bad value at every position of a 7-point cloud.
        for n in 3..14 {
            let good = cloud(n);
            assert_eq!(check_cloud("src", &good), Ok(()), "{n} points");
            let flat: Vec<f32> = (0..n * 3).map(|i| [1.0, 2.0, 3.0][i % 3]).collect();
            assert!(check_cloud("src", &flat).is_err_and(|r| r.message.contains("identical")), "{n} points");
            // Spread on one axis only, in the last point (the tail or the last block).
            let mut one = flat.clone();
            one[n * 3 - 2] = 2.5;
            assert_eq!(check_cloud("src", &one), Ok(()), "{n} points");
        }
        for j in 0..21 {
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let mut c = cloud(7);
                c[j] = bad;
                let r = check_cloud("tgt", &c).expect_err("non-finite");
                assert!(r.message.contains(&format!("point {} ", j / 3)), "{j}: {}", r.message);
            }
        }
        assert!(check_cloud("src", &cloud(4)[..11]).is_err_and(|r| r.message.contains("multiple of 3")));
    }
}
