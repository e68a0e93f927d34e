//! The fine stage around the local network: patch pairs from coarse pairs, the muting mask, and the
//! non-mutual extraction of point correspondences with c_global = c_fine * c_coarse (sections 8-10).

use crate::coarse::CoarsePairs;

/// Patches of the selected coarse pairs, flattened (K, k).
#[derive(Debug, Clone, PartialEq)]
pub struct PatchPairs {
    /// Slots per patch.
    pub k: usize,
    /// Src level-0 point index per slot, local to the src cloud; empty slots point to point 0.
    pub src_ids: Vec<i64>,
    /// Tgt level-0 point index per slot, local to the tgt cloud; empty slots point to point 0.
    pub tgt_ids: Vec<i64>,
    /// True where a src slot is padding (muted in the fine OT only).
    pub src_mask: Vec<bool>,
    /// True where a tgt slot is padding.
    pub tgt_mask: Vec<bool>,
}

impl PatchPairs {
    /// Number of patch pairs K.
    pub fn len(&self) -> usize {
        self.src_ids.len() / self.k.max(1)
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.src_ids.is_empty()
    }

    /// Gathers the patches of each coarse pair; `-1` slots become point 0 and are flagged in the masks.
    pub fn gather(pairs: &CoarsePairs, src_patches: &[Vec<i64>], tgt_patches: &[Vec<i64>], k: usize) -> Self {
        let mut out = Self { k, src_ids: Vec::new(), tgt_ids: Vec::new(), src_mask: Vec::new(), tgt_mask: Vec::new() };
        for (&i, &j) in pairs.src.iter().zip(&pairs.tgt) {
            for &s in &src_patches[i] {
                out.src_ids.push(s.max(0));
                out.src_mask.push(s < 0);
            }
            for &t in &tgt_patches[j] {
                out.tgt_ids.push(t.max(0));
                out.tgt_mask.push(t < 0);
            }
        }
        out
    }

    /// The (K, k, k) muting mask: true where the src slot or the tgt slot is padding.
    pub fn score_mask(&self) -> Vec<bool> {
        let k = self.k;
        let mut mask = Vec::with_capacity(self.len() * k * k);
        for p in 0..self.len() {
            for a in 0..k {
                for b in 0..k {
                    mask.push(self.src_mask[p * k + a] || self.tgt_mask[p * k + b]);
                }
            }
        }
        mask
    }
}

/// Point correspondences, in patch order then row-major within the patch.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FineMatches {
    /// Src level-0 point index (local).
    pub src: Vec<usize>,
    /// Tgt level-0 point index (local).
    pub tgt: Vec<usize>,
    /// c_global = P_ab * C_coarse.
    pub conf: Vec<f32>,
    /// Flattened slot indices (p * k + a, p * k + b).
    pub slots: Vec<[usize; 2]>,
}

impl FineMatches {
    /// Number of correspondences.
    pub fn len(&self) -> usize {
        self.src.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.src.is_empty()
    }
}

/// First index of the maximum (ties go to the lower index).
fn argmax(values: impl Iterator<Item = f32>) -> usize {
    let mut best = (f32::NEG_INFINITY, 0);
    for (i, v) in values.enumerate() {
        if v > best.0 {
            best = (v, i);
        }
    }
    best.1
}

/// Non-mutual extraction from the fine log matrices (K, k+1, k+1): a cell is kept when it is its row's argmax
/// over all k+1 columns or its column's argmax over all k+1 rows (slack included, so a row or column whose
/// maximum is the slack yields nothing).
pub fn extract(log_ot: &[f32], patches: &PatchPairs, coarse_conf: &[f32]) -> FineMatches {
    let k = patches.k;
    let w = k + 1;
    let mut out = FineMatches::default();
    for p in 0..patches.len() {
        // Step 1: probabilities of this patch pair.
        let prob: Vec<f32> = log_ot[p * w * w..(p + 1) * w * w].iter().map(|v| v.exp()).collect();
        // Step 2: row-wise and column-wise argmax.
        let mut keep = vec![false; k * k];
        for a in 0..k {
            let b = argmax((0..w).map(|b| prob[a * w + b]));
            if b < k {
                keep[a * k + b] = true;
            }
        }
        for b in 0..k {
            let a = argmax((0..w).map(|a| prob[a * w + b]));
            if a < k {
                keep[a * k + b] = true;
            }
        }
        // Step 3: emit in row-major order.
        for a in 0..k {
            for b in 0..k {
                if keep[a * k + b] {
                    out.src.push(patches.src_ids[p * k + a] as usize);
                    out.tgt.push(patches.tgt_ids[p * k + b] as usize);
                    out.conf.push(prob[a * w + b] * coarse_conf[p]);
                    out.slots.push([p * k + a, p * k + b]);
                }
            }
        }
    }
    out
}
