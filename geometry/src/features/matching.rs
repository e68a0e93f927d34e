//! Correspondences in feature space: mutual nearest neighbours, found exactly by blocks of dot products
//! (`|a - b|^2 = |a|^2 + |b|^2 - 2 a.b`, one matrix product per block of source descriptors): a k-d tree
//! does little in 33 dimensions.

use super::fpfh::{FPFH_BINS, Fpfh};
use nalgebra::DMatrix;
use rayon::prelude::*;

/// A putative correspondence from descriptors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureMatch {
    /// Index into the source cloud.
    pub src: usize,
    /// Index into the target cloud.
    pub tgt: usize,
    /// Euclidean distance of the two descriptors.
    pub distance: f32,
}

/// Source descriptors per block: a (BLOCK, targets) f32 block of distances at a time.
const BLOCK: usize = 256;

/// Pairs whose descriptors are each other's nearest neighbour (descriptors of all zeros take no part), in
/// source order. Ties go to the lower index.
pub fn mutual_matches(src: &[Fpfh], tgt: &[Fpfh]) -> Vec<FeatureMatch> {
    let valid = |f: &[Fpfh]| -> Vec<usize> { (0..f.len()).filter(|&i| f[i].iter().any(|&x| x != 0.0)).collect() };
    let (s_idx, t_idx) = (valid(src), valid(tgt));
    if s_idx.is_empty() || t_idx.is_empty() {
        return Vec::new();
    }
    // The targets as rows, and their squared norms.  // (T, 33), (T,)
    let t_mat = DMatrix::<f32>::from_fn(t_idx.len(), FPFH_BINS, |r, c| tgt[t_idx[r]][c]);
    let t_norm: Vec<f32> = t_idx.iter().map(|&j| tgt[j].iter().map(|x| x * x).sum()).collect();
    // Per block of sources: each row's nearest target, and each target's nearest source within the block.
    type Best = (f32, u32);
    let blocks: Vec<(Vec<Best>, Vec<Best>)> = s_idx
        .par_chunks(BLOCK)
        .enumerate()
        .map(|(b, rows)| {
            // Column-major: column r of the product holds source r's dots with every target, contiguous.
            let a = DMatrix::<f32>::from_fn(FPFH_BINS, rows.len(), |c, r| src[rows[r]][c]); // (33, B)
            let dots = &t_mat * &a; // (T, B)
            let mut row_best = vec![(f32::INFINITY, 0u32); rows.len()];
            // Each target's nearest source in this block, as two arrays (the updates vectorise).
            let (mut col_d, mut col_i) = (vec![f32::INFINITY; t_idx.len()], vec![0u32; t_idx.len()]);
            let mut d2 = vec![0.0f32; t_idx.len()];
            let nt = t_idx.len();
            let dots = dots.as_slice();
            for (r, &i) in rows.iter().enumerate() {
                let a_norm: f32 = src[i].iter().map(|x| x * x).sum();
                let global = (b * BLOCK + r) as u32;
                for ((d, &dot), &tn) in d2.iter_mut().zip(&dots[r * nt..(r + 1) * nt]).zip(&t_norm) {
                    *d = a_norm + tn - 2.0 * dot;
                }
                let mut best = (f32::INFINITY, 0u32);
                for (c, &d) in d2.iter().enumerate() {
                    if d < best.0 {
                        best = (d, c as u32);
                    }
                }
                row_best[r] = best;
                for ((cd, ci), &d) in col_d.iter_mut().zip(col_i.iter_mut()).zip(&d2) {
                    let better = d < *cd;
                    *cd = if better { d } else { *cd };
                    *ci = if better { global } else { *ci };
                }
            }
            let col_best: Vec<Best> = col_d.into_iter().zip(col_i).collect();
            (row_best, col_best)
        })
        .collect();
    // Each target's nearest source over all blocks (the earlier block wins ties: lower index).
    let mut col_best = vec![(f32::INFINITY, 0u32); t_idx.len()];
    for (_, cols) in &blocks {
        for (best, &c) in col_best.iter_mut().zip(cols) {
            if c.0 < best.0 {
                *best = c;
            }
        }
    }
    blocks
        .iter()
        .flat_map(|(rows, _)| rows.iter())
        .enumerate()
        .filter(|&(a, &(_, c))| col_best[c as usize].1 as usize == a)
        .map(|(a, &(d2, c))| FeatureMatch { src: s_idx[a], tgt: t_idx[c as usize], distance: d2.max(0.0).sqrt() })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(v: f32, w: f32) -> Fpfh {
        let mut f = [0.0; FPFH_BINS];
        f[0] = v;
        f[1] = w;
        f
    }

    #[test]
    fn only_mutual_nearest_pairs_match() {
        // src 0 and 1 both nearest to tgt 0; tgt 0 picks src 0; src 2 pairs with tgt 1; the zero descriptor
        // matches nothing.
        let src = [d(1.0, 0.0), d(1.5, 0.0), d(10.0, 10.0), [0.0; FPFH_BINS]];
        let tgt = [d(1.1, 0.0), d(10.0, 9.0)];
        let m = mutual_matches(&src, &tgt);
        let pairs: Vec<(usize, usize)> = m.iter().map(|x| (x.src, x.tgt)).collect();
        assert_eq!(pairs, vec![(0, 0), (2, 1)]);
        assert!((m[1].distance - 1.0).abs() < 1e-4);
        assert!(mutual_matches(&src, &[[0.0; FPFH_BINS]]).is_empty());
    }

    /// Across many blocks, the matches are exactly those of a direct search.
    #[test]
    fn blocks_agree_with_a_direct_search() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut random = |n: usize| -> Vec<Fpfh> {
            (0..n).map(|_| std::array::from_fn(|_| rng.random_range(0.0f32..10.0))).collect()
        };
        let (src, tgt) = (random(700), random(600));
        let nearest = |q: &Fpfh, set: &[Fpfh]| -> usize {
            let d2 = |a: &Fpfh, b: &Fpfh| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
            (0..set.len()).min_by(|&a, &b| d2(q, &set[a]).total_cmp(&d2(q, &set[b]))).unwrap_or(0)
        };
        let want: Vec<(usize, usize)> = (0..src.len())
            .filter_map(|i| {
                let j = nearest(&src[i], &tgt);
                (nearest(&tgt[j], &src) == i).then_some((i, j))
            })
            .collect();
        let got: Vec<(usize, usize)> = mutual_matches(&src, &tgt).iter().map(|m| (m.src, m.tgt)).collect();
        assert!(want.len() > 20);
        assert_eq!(got, want);
    }
}
