//! Ground-truth point correspondences: every (src, tgt) pair with |T src - tgt| < radius (kiddo radius search).

use crate::error::TrainError;
use cofinet_geometry::cloud::se3::apply_all;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Isometry3;
use rayon::prelude::*;

/// All pairs `[src, tgt]` within `radius` after mapping src by `gt` (tgt = gt * src), sorted by src then tgt.
pub fn ground_truth_correspondences(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    gt: &Isometry3<f64>,
    radius: f32,
) -> Result<Vec<[u32; 2]>, TrainError> {
    if src.is_empty() || tgt.is_empty() {
        return Ok(Vec::new());
    }
    // Step 1: tree over the target, src mapped into the target frame.
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(tgt).map_err(|e| TrainError::Tree(format!("{e:?}")))?;
    let moved = apply_all(gt, src);
    let r2 = radius * radius;
    // Step 2: strict radius search per src point.
    let lists: Vec<Vec<[u32; 2]>> = moved
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let mut hits: Vec<u32> = tree
                .query(p)
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .execute()
                .into_iter()
                .filter(|h| h.distance < r2)
                .map(|h| h.item)
                .collect();
            hits.sort_unstable();
            hits.into_iter().map(|j| [i as u32, j]).collect()
        })
        .collect();
    Ok(lists.concat())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_pairs_within_radius_under_the_motion() {
        let src = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let gt = Isometry3::translation(0.5, 0.0, 0.0); // tgt = src + 0.5 x
        let tgt = [[0.5, 0.0, 0.0], [1.52, 0.0, 0.0], [3.0, 0.0, 0.0]];
        let c = ground_truth_correspondences(&src, &tgt, &gt, 0.05).expect("tree");
        assert_eq!(c, vec![[0, 0], [1, 1]]);
    }
}
