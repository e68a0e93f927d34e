//! The fine binary matrices B~ (paper eq. "fine1"): per patch pair, 1 where |T p_a - q_b| < tau_p over real
//! slots, slack column / row = max(0, 1 - row / column sum), rows and columns of padded (repeated) slots 0,
//! corner 0. The sums run over real slots only: padded slots are zeroed before the slack is computed (the
//! reference zeroes them after, so a real point whose only partner is the padding point 0 gets slack 0 there).

use cofinet_geometry::cloud::se3::apply;
use cofinet_network::fine::PatchPairs;
use nalgebra::Isometry3;

/// B~ of every patch pair, row-major (K, k+1, k+1).
pub fn fine_targets(
    patches: &PatchPairs,
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    gt: &Isometry3<f64>,
    radius: f32,
) -> Vec<f32> {
    let k = patches.k;
    let w = k + 1;
    let r2 = radius * radius;
    let mut out = vec![0f32; patches.len() * w * w];
    for (p, b) in out.chunks_mut(w * w).enumerate() {
        // Step 1: slot coordinates, src mapped into the tgt frame.
        let s: Vec<[f32; 3]> = (0..k).map(|a| apply(gt, src[patches.src_ids[p * k + a] as usize])).collect();
        let t: Vec<[f32; 3]> = (0..k).map(|c| tgt[patches.tgt_ids[p * k + c] as usize]).collect();
        let real_s = |a: usize| !patches.src_mask[p * k + a];
        let real_t = |c: usize| !patches.tgt_mask[p * k + c];
        // Step 2: binary block over real slots.
        for a in (0..k).filter(|&a| real_s(a)) {
            for c in (0..k).filter(|&c| real_t(c)) {
                let d2: f32 = (0..3).map(|x| (s[a][x] - t[c][x]).powi(2)).sum();
                if d2 < r2 {
                    b[a * w + c] = 1.0;
                }
            }
        }
        // Step 3: slack column for real rows, slack row for real columns; padded rows / columns and corner stay 0.
        for a in (0..k).filter(|&a| real_s(a)) {
            let sum: f32 = (0..k).map(|c| b[a * w + c]).sum();
            b[a * w + k] = (1.0 - sum).max(0.0);
        }
        for c in (0..k).filter(|&c| real_t(c)) {
            let sum: f32 = (0..k).map(|a| b[a * w + c]).sum();
            b[k * w + c] = (1.0 - sum).max(0.0);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_block_slack_and_padding() {
        // One patch pair, k = 3. Src slots: points 0, 1, padding. Tgt slots: points 0, 1, 2.
        let patches = PatchPairs {
            k: 3,
            src_ids: vec![0, 1, 0],
            tgt_ids: vec![0, 1, 2],
            src_mask: vec![false, false, true],
            tgt_mask: vec![false; 3],
        };
        let src = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]];
        let tgt = [[0.01, 0.0, 0.0], [0.02, 0.0, 0.0], [9.0, 0.0, 0.0]];
        let b = fine_targets(&patches, &src, &tgt, &Isometry3::identity(), 0.05);
        #[rustfmt::skip]
        let want = [
            1.0, 1.0, 0.0, 0.0, // src 0 matches tgt 0 and 1: slack max(0, 1 - 2) = 0
            0.0, 0.0, 0.0, 1.0, // src 1 matches nothing: slack 1
            0.0, 0.0, 0.0, 0.0, // padded row
            0.0, 0.0, 1.0, 0.0, // slack row: tgt 2 unmatched; corner 0
        ];
        assert_eq!(b, want);
    }
}
