//! Fast hypothesis scoring: correspondences packed in f32 blocks of `LANES`
//! (array-of-structure-of-arrays) so that the inlier count vectorises.

use nalgebra::Isometry3;

/// Points per block; the tail block is padded with never-inlier entries.
const LANES: usize = 8;

/// One block of `LANES` correspondences: `src[axis][lane]`, `tgt[axis][lane]`.
#[derive(Clone)]
struct Block {
    src: [[f32; LANES]; 3],
    tgt: [[f32; LANES]; 3],
}

/// Correspondences prepared for repeated scoring under many transforms.
pub(crate) struct Scorer {
    blocks: Vec<Block>,
    len: usize,
}

/// Rotation (row-major) and translation of a transform, in f32.
#[derive(Clone, Copy)]
struct Rt([f32; 12]);

impl Rt {
    fn new(t: &Isometry3<f64>) -> Self {
        let m = t.to_homogeneous();
        Rt(std::array::from_fn(|k| m[(k / 4, k % 4)] as f32))
    }

    /// Squared residual `|R s + t - q|^2`; the single formula used everywhere.
    #[inline(always)]
    fn d2(&self, s: [f32; 3], q: [f32; 3]) -> f32 {
        let m = &self.0;
        let dx = m[0] * s[0] + m[1] * s[1] + m[2] * s[2] + m[3] - q[0];
        let dy = m[4] * s[0] + m[5] * s[1] + m[6] * s[2] + m[7] - q[1];
        let dz = m[8] * s[0] + m[9] * s[1] + m[10] * s[2] + m[11] - q[2];
        dx * dx + dy * dy + dz * dz
    }
}

impl Scorer {
    /// Packs `src[i] <-> tgt[i]` (equal lengths, finite values).
    pub(crate) fn new(src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Self {
        // Padding: target NaN makes the residual NaN, which never compares as inlier.
        let pad = Block { src: [[0.0; LANES]; 3], tgt: [[f32::NAN; LANES]; 3] };
        let mut blocks = vec![pad; src.len().div_ceil(LANES)];
        for (i, (s, q)) in src.iter().zip(tgt).enumerate() {
            let b = &mut blocks[i / LANES];
            for a in 0..3 {
                b.src[a][i % LANES] = s[a];
                b.tgt[a][i % LANES] = q[a];
            }
        }
        Scorer { blocks, len: src.len() }
    }

    /// Number of correspondences.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Inlier count (`d^2 < thr2`) and sum of inlier squared residuals under `t`.
    pub(crate) fn score(&self, t: &Isometry3<f64>, thr2: f32) -> (usize, f64) {
        let rt = Rt::new(t);
        let mut count = [0u32; LANES];
        let mut sse = [0f32; LANES];
        for b in &self.blocks {
            for k in 0..LANES {
                let s = [b.src[0][k], b.src[1][k], b.src[2][k]];
                let q = [b.tgt[0][k], b.tgt[1][k], b.tgt[2][k]];
                let d2 = rt.d2(s, q);
                let inlier = d2 < thr2;
                count[k] += inlier as u32;
                sse[k] += if inlier { d2 } else { 0.0 };
            }
        }
        let n: u32 = count.iter().sum();
        (n as usize, sse.iter().map(|&v| v as f64).sum())
    }

    /// Inlier indices under `t` (same criterion as [`Scorer::score`]) and their RMSE.
    pub(crate) fn inliers(&self, t: &Isometry3<f64>, thr2: f32) -> (Vec<usize>, f64) {
        let rt = Rt::new(t);
        let (mut idx, mut sse) = (Vec::new(), 0.0f64);
        for i in 0..self.len {
            let (b, k) = (&self.blocks[i / LANES], i % LANES);
            let s = [b.src[0][k], b.src[1][k], b.src[2][k]];
            let q = [b.tgt[0][k], b.tgt[1][k], b.tgt[2][k]];
            let d2 = rt.d2(s, q);
            if d2 < thr2 {
                idx.push(i);
                sse += d2 as f64;
            }
        }
        let rmse = if idx.is_empty() { 0.0 } else { (sse / idx.len() as f64).sqrt() };
        (idx, rmse)
    }
}
