//! The pairwise-consistency graph of a set of correspondences: one node per correspondence, an edge where two
//! correspondences keep their distance under a rigid motion (TEASER++, Yang et al., T-RO 2020, Sec. IV):
//!
//! `| |s_i - s_j| - |t_i - t_j| | <= pair_bound`
//!
//! Inliers of one rigid motion are pairwise consistent (within twice their noise), so they form a clique;
//! outliers rarely are. Stored as a dense bit matrix: `n * ceil(n / 64)` words, 12.5 MB for 10,000
//! correspondences.

use rayon::prelude::*;

/// Rows of bits, row `i` bit `j` set when correspondences `i` and `j` are consistent (no self-loops).
#[derive(Debug, Clone)]
pub struct ConsistencyGraph {
    n: usize,
    words: usize,
    bits: Vec<u64>,
}

/// Row `i` of the graph: the invariant against every correspondence, 64 at a time (with AVX2 where the CPU
/// has it: twice the lanes of the default target's SSE2).
fn fill_row(row: &mut [u64], i: usize, c: &[&[f32]; 6], pair_bound: f32) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { fill_row_avx2(row, i, c, pair_bound) };
    }
    fill_row_plain(row, i, c, pair_bound)
}

/// [`fill_row_plain`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn fill_row_avx2(row: &mut [u64], i: usize, c: &[&[f32]; 6], pair_bound: f32) {
    fill_row_plain(row, i, c, pair_bound)
}

#[inline(always)]
fn fill_row_plain(row: &mut [u64], i: usize, c: &[&[f32]; 6], pair_bound: f32) {
    let [sx, sy, sz, tx, ty, tz] = *c;
    let (pi, qi) = ([sx[i], sy[i], sz[i]], [tx[i], ty[i], tz[i]]);
    let mut ok = [0u8; 64];
    for (w, word) in row.iter_mut().enumerate() {
        let o = w * 64;
        let (a, b, cz) = (&sx[o..o + 64], &sy[o..o + 64], &sz[o..o + 64]);
        let (d, e, f) = (&tx[o..o + 64], &ty[o..o + 64], &tz[o..o + 64]);
        // The comparisons as bytes (the loop vectorises), then packed.
        for k in 0..64 {
            let (dx, dy, dz) = (a[k] - pi[0], b[k] - pi[1], cz[k] - pi[2]);
            let (ex, ey, ez) = (d[k] - qi[0], e[k] - qi[1], f[k] - qi[2]);
            let ds = (dx * dx + dy * dy + dz * dz).sqrt();
            let dt = (ex * ex + ey * ey + ez * ez).sqrt();
            ok[k] = ((ds - dt).abs() <= pair_bound) as u8;
        }
        *word = pack(&ok);
    }
}

/// 64 flags (0 or 1) as the bits of a word, flag `k` in bit `k`: eight at a time by one multiplication, each
/// byte's low bit moved to its place in the top byte.
fn pack(flags: &[u8; 64]) -> u64 {
    let mut word = 0u64;
    for (c, chunk) in flags.chunks_exact(8).enumerate() {
        let x = u64::from_le_bytes(chunk.try_into().unwrap_or([0; 8]));
        word |= (x.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * c);
    }
    word
}

impl ConsistencyGraph {
    /// The graph of `src[i] <-> tgt[i]` (equal lengths) with the invariant's `pair_bound`.
    pub fn new(src: &[[f32; 3]], tgt: &[[f32; 3]], pair_bound: f32) -> Self {
        let n = src.len().min(tgt.len());
        let words = n.div_ceil(64);
        let mut bits = vec![0u64; n * words];
        // Coordinates as structure of arrays, padded to whole words (padding never consistent: NaN).
        let soa = |p: &[[f32; 3]], a: usize| -> Vec<f32> {
            let mut v: Vec<f32> = p[..n].iter().map(|q| q[a]).collect();
            v.resize(words * 64, f32::NAN);
            v
        };
        let (sx, sy, sz) = (soa(src, 0), soa(src, 1), soa(src, 2));
        let (tx, ty, tz) = (soa(tgt, 0), soa(tgt, 1), soa(tgt, 2));
        if words > 0 {
            let coords = [&sx[..], &sy[..], &sz[..], &tx[..], &ty[..], &tz[..]];
            bits.par_chunks_mut(words).enumerate().for_each(|(i, row)| {
                fill_row(row, i, &coords, pair_bound);
                row[i / 64] &= !(1u64 << (i % 64));
            });
        }
        Self { n, words, bits }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the graph has no node.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The neighbours of `i` as bits.
    pub fn row(&self, i: usize) -> &[u64] {
        &self.bits[i * self.words..(i + 1) * self.words]
    }

    /// Whether `i` and `j` are consistent.
    pub fn has_edge(&self, i: usize, j: usize) -> bool {
        self.row(i)[j / 64] >> (j % 64) & 1 == 1
    }

    /// Number of neighbours of `i`.
    pub fn degree(&self, i: usize) -> usize {
        popcount::and_count(self.row(i), self.row(i))
    }

    /// Common neighbours of `i` and `j` (for a neighbour `j` of `i`: the triangles on the edge `ij`, the
    /// second-order consistency of SC2-PCR, Chen et al., CVPR 2022, eq. 6).
    pub fn common(&self, i: usize, j: usize) -> usize {
        popcount::and_count(self.row(i), self.row(j))
    }

    /// The common neighbours of `i` with each of `js`.
    pub fn common_with(&self, i: usize, js: &[usize]) -> Vec<usize> {
        popcount::and_counts(self.row(i), js.iter().map(|&j| self.row(j)))
    }

    /// For every node, its triangles estimated from at most `neighbours` of its neighbours (evenly spaced),
    /// counted among 512 columns spread evenly over all nodes (all columns when there are no more), gathered
    /// first into a compact copy that stays in cache; scaled to all neighbours and all columns. Zero for
    /// nodes of degree under 2.
    pub fn sampled_triangles(&self, neighbours: usize, degree: &[usize]) -> Vec<f64> {
        const WORDS: usize = 8;
        let count = self.n.min(64 * WORDS);
        let columns: Vec<usize> = (0..count).map(|k| k * self.n / count.max(1)).collect();
        let compact: Vec<[u64; WORDS]> = (0..self.n)
            .into_par_iter()
            .map(|i| {
                let row = self.row(i);
                let mut c = [0u64; WORDS];
                for (k, &col) in columns.iter().enumerate() {
                    c[k / 64] |= (row[col / 64] >> (col % 64) & 1) << (k % 64);
                }
                c
            })
            .collect();
        let scale = self.n as f64 / count.max(1) as f64;
        (0..self.n)
            .into_par_iter()
            .map(|i| {
                let d = degree[i];
                if d < 2 || neighbours == 0 {
                    return 0.0;
                }
                let step = d.div_ceil(neighbours);
                let js: Vec<&[u64; WORDS]> = self.neighbours(i).step_by(step).map(|j| &compact[j]).collect();
                let sum: usize = popcount::and_counts(&compact[i], js.iter()).iter().sum();
                sum as f64 * scale * d as f64 / js.len() as f64
            })
            .collect()
    }

    /// The triangles through `i`, `sum_{j ~ i} |N(i) & N(j)|`, estimated from at most `neighbours` of its
    /// neighbours (evenly spaced) and, with `words`, over those words of the rows only (64 nodes a word);
    /// scaled to all neighbours. Exact with `neighbours >= degree` and no `words`.
    pub fn triangles(&self, i: usize, neighbours: usize, words: Option<&[usize]>) -> f64 {
        let all: Vec<usize> = self.neighbours(i).collect();
        if all.is_empty() || neighbours == 0 {
            return 0.0;
        }
        let step = all.len().div_ceil(neighbours).max(1);
        let picked: Vec<usize> = all.iter().step_by(step).copied().collect();
        let row = self.row(i);
        let sum: usize = match words {
            None => popcount::and_counts(row, picked.iter().map(|&j| self.row(j))).iter().sum(),
            Some(w) => popcount::and_counts_at(row, picked.iter().map(|&j| self.row(j)), w).iter().sum(),
        };
        sum as f64 * all.len() as f64 / picked.len() as f64
    }

    /// The neighbours of `i`, ascending.
    pub fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.row(i).iter().enumerate().flat_map(|(w, &word)| {
            let mut bits = word;
            std::iter::from_fn(move || {
                (bits != 0).then(|| {
                    let b = bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    w * 64 + b
                })
            })
        })
    }

    /// Bytes held by the bit matrix.
    pub fn bytes(&self) -> usize {
        self.bits.len() * 8
    }
}

/// Bit counts of the AND of rows, with the CPU's POPCNT instruction where it has one (the default x86-64
/// target does not assume it, and the portable count takes several instructions a word). Plain loops: a
/// closure would not inherit the target feature.
mod popcount {
    /// Bits set in `a & b`.
    pub fn and_count(a: &[u64], b: &[u64]) -> usize {
        and_counts(a, std::iter::once(b))[0]
    }

    /// Bits set in `a & b` for each `b`.
    pub fn and_counts<R: AsRef<[u64]>>(a: &[u64], bs: impl Iterator<Item = R>) -> Vec<usize> {
        let bs: Vec<R> = bs.collect();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: the CPU supports POPCNT, checked just above.
            return unsafe { counts_popcnt(a, &bs, None) };
        }
        counts(a, &bs, None)
    }

    /// Bits set in `a & b` within the listed words, for each `b`.
    pub fn and_counts_at<R: AsRef<[u64]>>(a: &[u64], bs: impl Iterator<Item = R>, words: &[usize]) -> Vec<usize> {
        let bs: Vec<R> = bs.collect();
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: the CPU supports POPCNT, checked just above.
            return unsafe { counts_popcnt(a, &bs, Some(words)) };
        }
        counts(a, &bs, Some(words))
    }

    #[inline(always)]
    fn counts<R: AsRef<[u64]>>(a: &[u64], bs: &[R], words: Option<&[usize]>) -> Vec<usize> {
        let mut out = Vec::with_capacity(bs.len());
        for b in bs {
            let b = b.as_ref();
            let mut n = 0u32;
            match words {
                None => {
                    for k in 0..a.len().min(b.len()) {
                        n += (a[k] & b[k]).count_ones();
                    }
                }
                Some(w) => {
                    for &k in w {
                        n += (a[k] & b[k]).count_ones();
                    }
                }
            }
            out.push(n as usize);
        }
        out
    }

    /// [`counts`] compiled with POPCNT.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "popcnt")]
    fn counts_popcnt<R: AsRef<[u64]>>(a: &[u64], bs: &[R], words: Option<&[usize]>) -> Vec<usize> {
        counts(a, bs, words)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_follow_the_distance_invariant() {
        // 0, 1, 2 keep their distances (a translation); 3 maps a source point 1 m off.
        let src = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [3.0, 0.0, 0.0]];
        let tgt = [[5.0, 0.0, 0.0], [6.0, 0.0, 0.0], [5.0, 2.0, 0.0], [9.0, 1.0, 0.0]];
        let g = ConsistencyGraph::new(&src, &tgt, 0.05);
        assert!(g.has_edge(0, 1) && g.has_edge(1, 2) && g.has_edge(0, 2) && g.has_edge(2, 0));
        assert!(!g.has_edge(0, 3) && !g.has_edge(3, 1) && !g.has_edge(0, 0));
        assert_eq!((g.degree(0), g.degree(3)), (2, 0));
        assert_eq!(g.common(0, 1), 1);
        assert_eq!(g.common_with(0, &[1, 2, 3]), vec![1, 1, 0]);
        // Triangles through 0: the edges 0-1 and 0-2 each close one (with 2 and 1).
        assert_eq!(g.triangles(0, 10, None), 2.0);
        assert_eq!(g.triangles(0, 10, Some(&[0])), 2.0);
        assert_eq!(g.triangles(3, 10, None), 0.0);
        assert_eq!(g.neighbours(1).collect::<Vec<_>>(), vec![0, 2]);
        // A looser bound admits 3 where the distances differ by less.
        assert!(ConsistencyGraph::new(&src, &tgt, 10.0).has_edge(0, 3));
    }

    #[test]
    fn flags_pack_into_bits_in_order() {
        let mut flags = [0u8; 64];
        for k in [0, 1, 3, 7, 8, 33, 63] {
            flags[k] = 1;
        }
        assert_eq!(pack(&flags), (1 << 0) | (1 << 1) | (1 << 3) | (1 << 7) | (1 << 8) | (1 << 33) | (1 << 63));
        assert_eq!(pack(&[1; 64]), u64::MAX);
    }

    #[test]
    fn symmetric_across_word_boundaries() {
        let src: Vec<[f32; 3]> =
            (0..150).map(|i| [(i as f32 * 0.37).sin(), (i as f32 * 0.11).cos(), i as f32 * 0.01]).collect();
        let tgt: Vec<[f32; 3]> =
            src.iter().enumerate().map(|(i, p)| if i % 3 == 0 { [p[1], p[0], 0.5] } else { *p }).collect();
        let g = ConsistencyGraph::new(&src, &tgt, 0.01);
        for i in 0..150 {
            for j in 0..150 {
                assert_eq!(g.has_edge(i, j), g.has_edge(j, i), "{i} {j}");
            }
        }
        assert!(g.has_edge(1, 149) && g.degree(1) >= 99);
        assert_eq!(g.bytes(), 150 * 3 * 8);
    }
}
