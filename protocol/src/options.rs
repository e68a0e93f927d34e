//! Registration options, decoded from and encoded into a [`RequestHeader`].

use crate::{Estimator, MatchSource, Preset, RequestFlags, RequestHeader};
use std::time::Duration;

/// The most learned correspondences a request may ask the estimator to sample (the paper samples 5,000).
pub const MAX_SAMPLES: u32 = 20_000;

/// What a client may ask for per request. Zero / `None` fields keep the service's defaults.
///
/// ```
/// use cofinet_protocol::{RegisterOptions, RequestHeader, Preset};
/// use cofinet_protocol::{Estimator, MatchSource};
/// let opts = RegisterOptions {
///     icp: Some(true),
///     samples: Some(2000),
///     preset: Some(Preset::OutdoorKitti),
///     matches: Some(MatchSource::Geometric),
///     estimator: Some(Estimator::Ransac),
///     ..Default::default()
/// };
/// let mut h = RequestHeader::new(1, 10, 10);
/// opts.encode(&mut h);
/// assert_eq!(RegisterOptions::decode(&h), Ok(opts));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegisterOptions {
    /// Parameter set; `None`: the service's.
    pub preset: Option<Preset>,
    /// Input voxel size in metres.
    pub voxel_size: Option<f32>,
    /// Learned correspondences sampled for the estimator.
    pub samples: Option<u32>,
    /// Which correspondences feed the estimator; `None`: the preset's.
    pub matches: Option<MatchSource>,
    /// The pose estimator; `None`: the preset's.
    pub estimator: Option<Estimator>,
    /// ICP refinement after RANSAC: `Some(true)` always, `Some(false)` never, `None` as the service's preset
    /// does (the shipped `indoor_light` refines; the reference presets `indoor_3dmatch`/`outdoor_kitti` do not).
    pub icp: Option<bool>,
    /// Return the correspondences.
    pub return_correspondences: bool,
    /// Drop points with a non-finite coordinate (NaN, infinity) and report how many (the default); `false`
    /// refuses such a cloud instead.
    pub drop_invalid: bool,
    /// Budget from receipt by the service (millisecond resolution).
    pub deadline: Option<Duration>,
    /// An initial estimate of the transform, 4x4 row-major (source into target, metres): refined by ICP
    /// beside the estimated poses, and the better fit is returned. Must be rigid.
    pub guess: Option<[f64; 16]>,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        Self {
            preset: None,
            voxel_size: None,
            samples: None,
            matches: None,
            estimator: None,
            icp: None,
            return_correspondences: false,
            drop_invalid: true,
            deadline: None,
            guess: None,
        }
    }
}

impl RegisterOptions {
    /// Writes the options into `header` (flags, preset, voxel, samples, deadline).
    pub fn encode(&self, header: &mut RequestHeader) {
        header.flags = 0;
        match self.icp {
            Some(true) => header.flags |= RequestFlags::ICP,
            Some(false) => header.flags |= RequestFlags::NO_ICP,
            None => {}
        }
        if self.return_correspondences {
            header.flags |= RequestFlags::CORRESPONDENCES;
        }
        if !self.drop_invalid {
            header.flags |= RequestFlags::KEEP_INVALID;
        }
        header.preset = encode(self.preset);
        header.voxel_size = self.voxel_size.unwrap_or(0.0);
        header.samples = self.samples.unwrap_or(0);
        header.matches = encode(self.matches);
        header.estimator = encode(self.estimator);
        header.deadline_ms =
            self.deadline.map(|d| u32::try_from(d.as_millis().max(1)).unwrap_or(u32::MAX)).unwrap_or(0);
        if let Some(g) = self.guess {
            header.flags |= RequestFlags::GUESS;
            header.guess = g;
        }
    }

    /// Reads the options of `header`; `Err` names the field that is out of range.
    pub fn decode(header: &RequestHeader) -> Result<Self, String> {
        let known = RequestFlags::ICP
            | RequestFlags::CORRESPONDENCES
            | RequestFlags::NO_ICP
            | RequestFlags::KEEP_INVALID
            | RequestFlags::GUESS;
        if header.flags & !known != 0 {
            return Err(format!("unknown flag bits {:#x}", header.flags & !known));
        }
        let icp = match (header.has(RequestFlags::ICP), header.has(RequestFlags::NO_ICP)) {
            (true, true) => return Err("flags ICP and NO_ICP both set".into()),
            (true, false) => Some(true),
            (false, true) => Some(false),
            (false, false) => None,
        };
        let preset = decode(header.preset, Preset::from_wire, "preset")?;
        let matches = decode(header.matches, MatchSource::from_wire, "match source")?;
        let estimator = decode(header.estimator, Estimator::from_wire, "estimator")?;
        if header.samples > MAX_SAMPLES {
            return Err(format!("samples = {} is more than the {MAX_SAMPLES} a request may ask for", header.samples));
        }
        let voxel_size = match header.voxel_size {
            0.0 => None,
            v if v.is_finite() && v > 0.0 => Some(v),
            v => return Err(format!("voxel size {v} must be a positive finite number of metres")),
        };
        Ok(Self {
            preset,
            voxel_size,
            samples: (header.samples != 0).then_some(header.samples),
            matches,
            estimator,
            icp,
            return_correspondences: header.has(RequestFlags::CORRESPONDENCES),
            drop_invalid: !header.has(RequestFlags::KEEP_INVALID),
            deadline: (header.deadline_ms != 0).then(|| Duration::from_millis(header.deadline_ms.into())),
            guess: match header.has(RequestFlags::GUESS) {
                true => Some(check_rigid(&header.guess).map_err(|e| format!("guess: {e}"))?),
                false => None,
            },
        })
    }
}

/// An optional choice from its header field: 0 is `None`, an unknown value an error naming `what`.
fn decode<T>(value: u32, from_wire: fn(u32) -> Option<T>, what: &str) -> Result<Option<T>, String> {
    match value {
        0 => Ok(None),
        v => from_wire(v).map(Some).ok_or_else(|| format!("unknown {what} {v}")),
    }
}

/// `t` (4x4 row-major) if it is a rigid transform: finite, last row (0, 0, 0, 1), a rotation block whose
/// columns are orthonormal within 1e-3 and whose determinant is +1.
pub fn check_rigid(t: &[f64; 16]) -> Result<[f64; 16], String> {
    if let Some(v) = t.iter().find(|v| !v.is_finite()) {
        return Err(format!("non-finite entry {v}"));
    }
    if t[12..] != [0.0, 0.0, 0.0, 1.0] {
        return Err(format!("last row is {:?}, not [0, 0, 0, 1]", &t[12..]));
    }
    let r = |i: usize, j: usize| t[4 * i + j];
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|k| r(k, a) * r(k, b)).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            if (dot - want).abs() > 1e-3 {
                return Err(format!("the rotation block is not orthonormal (columns {a}, {b}: {dot:.4})"));
            }
        }
    }
    let det = r(0, 0) * (r(1, 1) * r(2, 2) - r(1, 2) * r(2, 1)) - r(0, 1) * (r(1, 0) * r(2, 2) - r(1, 2) * r(2, 0))
        + r(0, 2) * (r(1, 0) * r(2, 1) - r(1, 1) * r(2, 0));
    if det < 0.0 {
        return Err("the rotation block is a reflection (determinant -1)".into());
    }
    Ok(*t)
}

/// Encodes an optional choice: 0 for `None`.
fn encode<T: Into<u32>>(value: Option<T>) -> u32 {
    value.map_or(0, Into::into)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The three ICP choices survive the wire; the contradictory pair of bits and unknown bits are refused.
    #[test]
    fn samples_are_bounded() {
        let mut h = RequestHeader::new(1, 3, 3);
        h.samples = MAX_SAMPLES;
        assert_eq!(RegisterOptions::decode(&h).map(|o| o.samples), Ok(Some(MAX_SAMPLES)));
        h.samples = MAX_SAMPLES + 1;
        assert!(RegisterOptions::decode(&h).is_err_and(|e| e.contains("samples")));
    }

    #[test]
    fn icp_choice_round_trips_and_contradictions_are_refused() {
        for icp in [None, Some(true), Some(false)] {
            let mut h = RequestHeader::new(1, 3, 3);
            RegisterOptions { icp, ..Default::default() }.encode(&mut h);
            assert_eq!(RegisterOptions::decode(&h).map(|o| o.icp), Ok(icp));
        }
        let mut h = RequestHeader::new(1, 3, 3);
        h.flags = RequestFlags::ICP | RequestFlags::NO_ICP;
        assert!(RegisterOptions::decode(&h).is_err_and(|e| e.contains("ICP and NO_ICP")));
        h.flags = 1 << 9;
        assert!(RegisterOptions::decode(&h).is_err_and(|e| e.contains("unknown flag bits")));
    }

    /// A rigid guess survives the wire; a scaled, reflected or non-finite one is refused with the reason.
    #[test]
    fn a_guess_round_trips_and_only_a_rigid_one_is_accepted() {
        let (c, s) = (0.6f64, 0.8f64);
        let rigid = [c, -s, 0.0, 1.5, s, c, 0.0, -2.0, 0.0, 0.0, 1.0, 0.25, 0.0, 0.0, 0.0, 1.0];
        let mut h = RequestHeader::new(1, 3, 3);
        RegisterOptions { guess: Some(rigid), ..Default::default() }.encode(&mut h);
        assert!(h.has(RequestFlags::GUESS));
        assert_eq!(RegisterOptions::decode(&h).map(|o| o.guess), Ok(Some(rigid)));
        let mut scaled = rigid;
        scaled[0] *= 1.1;
        let mut mirrored = rigid;
        mirrored[10] = -1.0;
        let mut nan = rigid;
        nan[3] = f64::NAN;
        let mut projective = rigid;
        projective[12] = 0.1;
        for (bad, why) in
            [(scaled, "orthonormal"), (mirrored, "reflection"), (nan, "non-finite"), (projective, "last row")]
        {
            h.guess = bad;
            let e = RegisterOptions::decode(&h).expect_err(why);
            assert!(e.starts_with("guess: ") && e.contains(why), "{e}");
        }
        // Without the flag the field is not read.
        h.flags = 0;
        assert_eq!(RegisterOptions::decode(&h).map(|o| o.guess), Ok(None));
    }
}
