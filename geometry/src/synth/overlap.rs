//! Overlap ratio between two clouds under a known motion (kd-tree nearest neighbours).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Isometry3;
use rayon::prelude::*;

use super::{Result, SynthError};
use crate::cloud::se3::apply_all;

/// Fraction of `src` points whose nearest `tgt` point, after mapping by `gt`
/// (`tgt = gt * src`), lies within `radius` metres. Empty clouds give 0.
pub fn overlap_ratio(src: &[[f32; 3]], tgt: &[[f32; 3]], gt: &Isometry3<f64>, radius: f64) -> Result<f64> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(SynthError::InvalidSettings(format!("overlap radius {radius} must be finite and > 0")));
    }
    if src.is_empty() || tgt.is_empty() {
        return Ok(0.0);
    }
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(tgt).map_err(|e| SynthError::KdTree(e.to_string()))?;
    let r2 = (radius * radius) as f32;
    // count mapped source points with a target neighbour inside the radius
    let moved = apply_all(gt, src);
    let hits = moved
        .par_iter()
        .filter(|q| tree.query(q).nearest_one::<SquaredEuclidean<f32>>().execute().distance <= r2)
        .count();
    Ok(hits as f64 / src.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_of_shifted_lines() {
        // 10 points on a line, target shifted by 1 m: gt undoes the shift
        let src: Vec<[f32; 3]> = (0..10).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect();
        let tgt: Vec<[f32; 3]> = src[..6].iter().map(|p| [p[0] + 1.0, p[1], p[2]]).collect();
        let gt = Isometry3::translation(1.0, 0.0, 0.0);
        let ov = overlap_ratio(&src, &tgt, &gt, 0.05).expect("overlap");
        assert!((ov - 0.6).abs() < 1e-12);
        assert_eq!(overlap_ratio(&src, &tgt, &Isometry3::identity(), 0.05), Ok(0.0));
        assert_eq!(overlap_ratio(&[], &tgt, &gt, 0.05), Ok(0.0));
        assert!(overlap_ratio(&src, &tgt, &gt, -1.0).is_err());
        // many identical target points are fine for the immutable tree
        let same = vec![[0.0f32; 3]; 1000];
        assert_eq!(overlap_ratio(&same, &same, &Isometry3::identity(), 0.01), Ok(1.0));
    }
}
