//! Weighted least-squares rigid fit (Kabsch / Umeyama without scale), in f64.

use nalgebra::{Isometry3, Matrix3, Vector3};

use super::RegistrationError;
use crate::cloud::se3::from_rotation_translation;

/// Relative threshold on the second singular value of the cross-covariance
/// below which the configuration counts as collinear.
const COLLINEAR_RATIO: f64 = 1e-6;

/// Fits the rigid transform `T` minimising `sum_i w_i |T src_i - tgt_i|^2`.
///
/// `src[i] <-> tgt[i]`; `weights` (non-negative, not all zero) default to 1.
/// Reflections are avoided by flipping the direction of the smallest singular value.
///
/// # Errors
/// [`RegistrationError::LengthMismatch`], [`RegistrationError::TooFewCorrespondences`] (< 3),
/// [`RegistrationError::NonFinite`], [`RegistrationError::NegativeWeight`],
/// [`RegistrationError::ZeroWeights`], [`RegistrationError::Degenerate`] (collinear or coincident).
pub fn kabsch(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    weights: Option<&[f32]>,
) -> Result<Isometry3<f64>, RegistrationError> {
    // Validate shapes and values.
    if src.len() != tgt.len() {
        return Err(RegistrationError::LengthMismatch { left: src.len(), right: tgt.len() });
    }
    if src.len() < 3 {
        return Err(RegistrationError::TooFewCorrespondences { found: src.len(), required: 3 });
    }
    let finite = |p: &[f32; 3]| p.iter().all(|v| v.is_finite());
    if !src.iter().all(finite) || !tgt.iter().all(finite) {
        return Err(RegistrationError::NonFinite);
    }
    if let Some(w) = weights {
        if w.len() != src.len() {
            return Err(RegistrationError::LengthMismatch { left: src.len(), right: w.len() });
        }
        if !w.iter().all(|v| v.is_finite()) {
            return Err(RegistrationError::NonFinite);
        }
        if w.iter().any(|&v| v < 0.0) {
            return Err(RegistrationError::NegativeWeight);
        }
        if w.iter().all(|&v| v == 0.0) {
            return Err(RegistrationError::ZeroWeights);
        }
    }
    // Fit on validated f64 pairs.
    let weight = |i: usize| weights.map_or(1.0, |w| w[i] as f64);
    fit_pairs((0..src.len()).map(|i| (to_f64(src[i]), to_f64(tgt[i]), weight(i))))
}

/// Converts an f32 point into an f64 vector.
pub(crate) fn to_f64(p: [f32; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Core fit over `(src, tgt, weight)` triples of already validated data.
///
/// The iterator is walked twice (centroids, then cross-covariance).
pub(crate) fn fit_pairs<I>(pairs: I) -> Result<Isometry3<f64>, RegistrationError>
where
    I: Iterator<Item = (Vector3<f64>, Vector3<f64>, f64)> + Clone,
{
    // Weighted centroids.
    let (mut wsum, mut cs, mut ct) = (0.0, Vector3::zeros(), Vector3::zeros());
    for (p, q, w) in pairs.clone() {
        wsum += w;
        cs += p * w;
        ct += q * w;
    }
    if wsum.is_nan() || wsum <= 0.0 {
        return Err(RegistrationError::ZeroWeights);
    }
    cs /= wsum;
    ct /= wsum;
    // Cross-covariance H = sum w (p - cs)(q - ct)^T.
    let mut h = Matrix3::zeros();
    for (p, q, w) in pairs {
        h += (p - cs) * ((q - ct) * w).transpose();
    }
    let rot = rotation_from_covariance(&h)?;
    Ok(from_rotation_translation(&rot, &(ct - rot * cs)))
}

/// Proper rotation `R = V D U^T` maximising `tr(R H)` for `H = U S V^T`.
fn rotation_from_covariance(h: &Matrix3<f64>) -> Result<Matrix3<f64>, RegistrationError> {
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(RegistrationError::Degenerate);
    };
    // Order singular values explicitly instead of trusting the SVD's sorting.
    let s = svd.singular_values;
    if !s.iter().all(|v| v.is_finite()) {
        return Err(RegistrationError::Degenerate);
    }
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    let (largest, middle, smallest) = (s[order[0]], s[order[1]], order[2]);
    // Rank < 2 (coincident or collinear) leaves a free rotation axis.
    if middle <= COLLINEAR_RATIO * largest {
        return Err(RegistrationError::Degenerate);
    }
    let mut v = v_t.transpose();
    // Reflection fix: flip the smallest singular direction when det(V U^T) < 0.
    if (v * u.transpose()).determinant() < 0.0 {
        v.column_mut(smallest).neg_mut();
    }
    Ok(v * u.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::{apply_all, random_rigid, rotation_matrix};
    use nalgebra::Matrix4;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn cloud(rng: &mut ChaCha8Rng, n: usize) -> Vec<[f32; 3]> {
        (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.0f32..1.0))).collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn recovers_random_rigid_transforms(seed in any::<u64>(), n in 3usize..200, weighted in any::<bool>()) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let t = random_rigid(&mut rng, 2.0);
            let src = cloud(&mut rng, n);
            let tgt = apply_all(&t, &src);
            let w: Vec<f32> = (0..n).map(|_| rng.random_range(0.1f32..2.0)).collect();
            let est = match kabsch(&src, &tgt, weighted.then_some(w.as_slice())) {
                Ok(est) => est,
                // Random 3-point sets can be almost collinear; that is a valid refusal.
                Err(RegistrationError::Degenerate) if n < 6 => return Ok(()),
                Err(e) => return Err(TestCaseError::fail(e.to_string())),
            };
            let err = (est.to_homogeneous() - t.to_homogeneous()).amax();
            prop_assert!(err < 1e-4, "error {}", err);
        }
    }

    #[test]
    fn mirrored_planar_set_gives_proper_rotation() {
        // Planar square mirrored through the z=0 plane is itself: fits identity, det +1.
        let src = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let t = kabsch(&src, &src, None).expect("planar fit");
        assert!((t.to_homogeneous() - Matrix4::identity()).amax() < 1e-9);
        // Rotated planar sets: the free third singular direction must not yield a reflection.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..32 {
            let gt = random_rigid(&mut rng, 1.0);
            let est = kabsch(&src, &apply_all(&gt, &src), None).expect("planar fit");
            assert!((est.to_homogeneous() - gt.to_homogeneous()).amax() < 1e-5);
        }
        // A true mirror (x -> -x) of a 3-D set cannot be matched by a rotation; det must stay +1.
        let src3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.3, 0.2, 0.9]];
        let mirrored: Vec<[f32; 3]> = src3.iter().map(|p| [-p[0], p[1], p[2]]).collect();
        let t = kabsch(&src3, &mirrored, None).expect("mirror fit");
        assert!((rotation_matrix(&t).determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_input() {
        let a = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let line = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        let nan = [[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        use RegistrationError as E;
        assert!(matches!(kabsch(&a[..2], &a[..2], None), Err(E::TooFewCorrespondences { .. })));
        assert!(matches!(kabsch(&a, &a[..2], None), Err(E::LengthMismatch { .. })));
        assert!(matches!(kabsch(&nan, &a, None), Err(E::NonFinite)));
        assert!(matches!(kabsch(&a, &a, Some(&[0.0; 3])), Err(E::ZeroWeights)));
        assert!(matches!(kabsch(&a, &a, Some(&[1.0, -1.0, 1.0])), Err(E::NegativeWeight)));
        assert!(matches!(kabsch(&a, &a, Some(&[1.0, f32::NAN, 1.0])), Err(E::NonFinite)));
        assert!(matches!(kabsch(&a, &a, Some(&[1.0])), Err(E::LengthMismatch { .. })));
        assert!(matches!(kabsch(&line, &line, None), Err(E::Degenerate)));
        assert!(matches!(kabsch(&[[1.0; 3]; 4], &[[2.0; 3]; 4], None), Err(E::Degenerate)));
        // Zero weights leaving only two points active are degenerate too.
        assert!(matches!(kabsch(&a, &a, Some(&[1.0, 1.0, 0.0])), Err(E::Degenerate)));
    }
}
