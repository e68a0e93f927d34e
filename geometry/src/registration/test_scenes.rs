//! Synthetic correspondences for the estimators' tests.

use crate::cloud::se3::{apply, random_rigid};
use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `n` correspondences of which the first `inliers` map through a random pose with `noise(rng)` added to
/// each coordinate; the rest are uniform in a 3 m box. Returns `(src, tgt, pose)`.
pub fn scene(
    n: usize,
    inliers: usize,
    seed: u64,
    mut noise: impl FnMut(&mut ChaCha8Rng) -> f32,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Isometry3<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gt = random_rigid(&mut rng, 1.0);
    let point = |rng: &mut ChaCha8Rng| -> [f32; 3] { std::array::from_fn(|_| rng.random_range(0.0f32..3.0)) };
    let (mut src, mut tgt) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let s = point(&mut rng);
        let q = if i < inliers {
            let p = apply(&gt, s);
            std::array::from_fn(|k| p[k] + noise(&mut rng))
        } else {
            point(&mut rng)
        };
        src.push(s);
        tgt.push(q);
    }
    (src, tgt, gt)
}
