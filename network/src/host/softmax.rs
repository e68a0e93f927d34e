//! Row softmax of the host attention: an exp written as plain lane-wise arithmetic, so the compiler
//! vectorises a whole row of it, and an AVX2 + FMA build of the row loop picked at run time.

use crate::host::wide_lanes;

/// Lanes of the row reductions (max and sum): eight partial results, one 256-bit register.
const LANES: usize = 8;

/// e^x in float32 for x in [-87, 88] (clamped there), within a few ulps of `f32::exp`.
///
/// x = n ln 2 + r with n = round(x log2 e) and |r| <= ln 2 / 2 (ln 2 split in two parts, so r is exact to
/// float32); e^r by its Taylor series to degree 7, whose truncation error r^8 / 8! is below 2e-9 of the
/// result; 2^n built from its exponent bits. Adding 1.5 * 2^23 rounds x log2 e to an integer held in the
/// low mantissa bits, so there is no branch and no library call.
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const SHIFTER: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let t = x * std::f32::consts::LOG2_E + SHIFTER;
    let n = t - SHIFTER;
    let r = x - n * LN2_HI - n * LN2_LO;
    let p = 1.0 / 720.0 + r * (1.0 / 5040.0);
    let p = 1.0 / 120.0 + r * p;
    let p = 1.0 / 24.0 + r * p;
    let p = 1.0 / 6.0 + r * p;
    let p = 0.5 + r * p;
    let p = 1.0 + r * p;
    let p = 1.0 + r * p;
    // Wrapping integer steps: n + 127 lies in [1, 254] for the clamped range, and no overflow check may
    // stand between the compiler and its vector lanes.
    let exponent = (t.to_bits() as i32).wrapping_sub(SHIFTER.to_bits() as i32).wrapping_add(127);
    p * f32::from_bits((exponent << 23) as u32)
}

/// Each row of `x` (rows of `width` values) becomes softmax(scale * row), in place.
pub(crate) fn softmax_rows(x: &mut [f32], width: usize, scale: f32) {
    if wide_lanes() {
        // SAFETY: `wide_lanes` is true only where the CPU has AVX2 and FMA.
        #[cfg(target_arch = "x86_64")]
        return unsafe { softmax_rows_avx2(x, width, scale) };
    }
    softmax_rows_lanes(x, width, scale);
}

/// [`softmax_rows_lanes`] compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn softmax_rows_avx2(x: &mut [f32], width: usize, scale: f32) {
    softmax_rows_lanes(x, width, scale);
}

#[inline(always)]
fn softmax_rows_lanes(x: &mut [f32], width: usize, scale: f32) {
    for row in x.chunks_exact_mut(width.max(1)) {
        // Step 1: scale and the row maximum, in LANES partial maxima.
        row.iter_mut().for_each(|v| *v *= scale);
        let mut max = [f32::NEG_INFINITY; LANES];
        let chunks = row.chunks_exact(LANES);
        let tail = chunks.remainder().iter().copied().fold(f32::NEG_INFINITY, f32::max);
        for chunk in chunks {
            max.iter_mut().zip(chunk).for_each(|(m, &v)| *m = m.max(v));
        }
        let max = max.into_iter().fold(tail, f32::max);
        // Step 2: e^(v - max) and the row sum, in LANES partial sums.
        row.iter_mut().for_each(|v| *v = exp(*v - max));
        let mut sum = [0.0f32; LANES];
        let chunks = row.chunks_exact(LANES);
        let tail: f32 = chunks.remainder().iter().sum();
        for chunk in chunks {
            sum.iter_mut().zip(chunk).for_each(|(s, &v)| *s += v);
        }
        // Step 3: normalise.
        let inv = 1.0 / (sum.into_iter().sum::<f32>() + tail);
        row.iter_mut().for_each(|v| *v *= inv);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ulps(a: f32, b: f32) -> u32 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs() as u32
    }

    #[test]
    fn exp_is_within_a_few_ulps_over_its_range() {
        let mut worst = 0;
        let mut x = -87.0f32;
        while x <= 88.0 {
            worst = worst.max(ulps(exp(x), x.exp()));
            x += 0.001_3;
        }
        assert!(worst <= 4, "largest error {worst} ulps");
        assert_eq!(exp(0.0), 1.0);
    }

    proptest! {
        /// Every row sums to 1, keeps its order, and equals the definition with `f32::exp`.
        #[test]
        fn softmax_is_the_definition(row in prop::collection::vec(-30.0f32..30.0, 1..80), scale in 0.05f32..2.0) {
            let mut ours = row.clone();
            softmax_rows(&mut ours, row.len(), scale);
            let max = row.iter().map(|v| v * scale).fold(f32::NEG_INFINITY, f32::max);
            let e: Vec<f64> = row.iter().map(|v| f64::from(v * scale - max).exp()).collect();
            let total: f64 = e.iter().sum();
            for (o, e) in ours.iter().zip(&e) {
                prop_assert!((f64::from(*o) - e / total).abs() <= 1e-6 * (e / total) + 1e-9);
            }
            prop_assert!((ours.iter().map(|&v| f64::from(v)).sum::<f64>() - 1.0).abs() < 1e-5);
            for (i, j) in (0..row.len()).flat_map(|i| (0..row.len()).map(move |j| (i, j))) {
                prop_assert!(row[i] >= row[j] || ours[i] <= ours[j], "order of {} and {}", row[i], row[j]);
            }
        }
    }
}
