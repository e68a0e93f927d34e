//! Training-time coarse selection: node pairs drawn from the GT overlapping pairs (W' > 0), as the reference
//! does instead of thresholding the predicted confidences.

use crate::overlap::CoarseWeights;
use cofinet_network::coarse::CoarsePairs;
use rand::RngExt;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// `corr_sel` pairs with replacement (numpy's `choice`, the reference) or up to `corr_sel` without.
/// The confidence of each pair is its weight W'(i, j).
pub fn sample_pairs(weights: &CoarseWeights, corr_sel: usize, replace: bool, rng: &mut ChaCha8Rng) -> CoarsePairs {
    let pos = weights.positive_pairs();
    // Step 1: draw indices into the positive pairs.
    let picks: Vec<usize> = if pos.is_empty() {
        Vec::new()
    } else if replace {
        (0..corr_sel).map(|_| rng.random_range(0..pos.len())).collect()
    } else {
        let mut idx: Vec<usize> = (0..pos.len()).collect();
        idx.shuffle(rng);
        idx.truncate(corr_sel);
        idx
    };
    // Step 2: the pairs.
    let mut out = CoarsePairs { src: Vec::new(), tgt: Vec::new(), conf: Vec::new(), tau: 0.0, evaluations: 0 };
    for p in picks {
        let (i, j) = pos[p];
        out.src.push(i);
        out.tgt.push(j);
        out.conf.push(weights.at(i, j));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn only_positive_pairs_are_drawn() {
        let w = CoarseWeights { n: 2, m: 2, w: vec![0.0, 0.5, 1.0, 0.2, 0.0, 0.0, 0.0, 1.0, 0.0] };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = sample_pairs(&w, 16, true, &mut rng);
        assert_eq!(s.len(), 16);
        assert!(s.src.iter().zip(&s.tgt).all(|(&i, &j)| (i, j) == (0, 1) || (i, j) == (1, 0)));
        let s = sample_pairs(&w, 16, false, &mut rng);
        assert_eq!(s.len(), 2);
    }
}
