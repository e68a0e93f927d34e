//! The coarse weight matrix W' (paper eq. "detailedW"): overlap ratios of the point-to-node groups.
//!
//! r(i') = share of the points of G_i' that have a GT correspondence anywhere in the other cloud;
//! r(i', j') = share of the points of G_i' that have a GT correspondence inside G_j'. As in the reference
//! (`point2node_correspondences`) the groups are the **full** point-to-node groups, not the truncated patches,
//! and an empty group counts as size 1 (r = 0). The ratio r(i', j') is the paper's definition: distinct points
//! of G_i' with a partner in G_j' (the reference approximates it by normalised pair counts).

/// W' as a row-major (n+1, m+1) matrix, slack row / column last.
#[derive(Debug, Clone, PartialEq)]
pub struct CoarseWeights {
    /// Src nodes n'.
    pub n: usize,
    /// Tgt nodes m'.
    pub m: usize,
    /// Values, (n+1) * (m+1).
    pub w: Vec<f32>,
}

impl CoarseWeights {
    /// W'(i, j).
    pub fn at(&self, i: usize, j: usize) -> f32 {
        self.w[i * (self.m + 1) + j]
    }

    /// Sum of all entries (the loss normaliser).
    pub fn sum(&self) -> f32 {
        self.w.iter().sum()
    }

    /// Real node pairs with W'(i, j) > 0, row-major.
    pub fn positive_pairs(&self) -> Vec<(usize, usize)> {
        (0..self.n).flat_map(|i| (0..self.m).map(move |j| (i, j))).filter(|&(i, j)| self.at(i, j) > 0.0).collect()
    }
}

/// For each group of correspondences sharing their first index, the distinct node ids of their second index:
/// returns counts[first_node * other_nodes + second_node] of distinct first points and the visible count.
fn distinct_counts(
    pairs: &[[u32; 2]],
    first_node: &[usize],
    second_node: &[usize],
    n_first: usize,
    n_second: usize,
) -> (Vec<u32>, Vec<u32>) {
    let mut counts = vec![0u32; n_first * n_second];
    let mut visible = vec![0u32; n_first];
    let mut nodes: Vec<usize> = Vec::new();
    let mut start = 0;
    while start < pairs.len() {
        // Step 1: the run of pairs of one first point.
        let p = pairs[start][0];
        let mut end = start;
        nodes.clear();
        while end < pairs.len() && pairs[end][0] == p {
            nodes.push(second_node[pairs[end][1] as usize]);
            end += 1;
        }
        // Step 2: one count per distinct partner node.
        nodes.sort_unstable();
        nodes.dedup();
        let i = first_node[p as usize];
        visible[i] += 1;
        for &j in &nodes {
            counts[i * n_second + j] += 1;
        }
        start = end;
    }
    (counts, visible)
}

/// W' from the point-to-node assignments of both clouds and the GT correspondences `[src, tgt]` (any order).
pub fn coarse_weights(src_p2n: &[usize], tgt_p2n: &[usize], n: usize, m: usize, corr: &[[u32; 2]]) -> CoarseWeights {
    // Step 1: group sizes (an empty group counts as 1, as the reference).
    let size = |p2n: &[usize], k: usize| {
        let mut s = vec![0u32; k];
        p2n.iter().for_each(|&i| s[i] += 1);
        s.into_iter().map(|c| c.max(1) as f32).collect::<Vec<f32>>()
    };
    let (size_s, size_t) = (size(src_p2n, n), size(tgt_p2n, m));
    // Step 2: distinct counts from both sides.
    let mut by_src = corr.to_vec();
    by_src.sort_unstable();
    let (st, vis_s) = distinct_counts(&by_src, src_p2n, tgt_p2n, n, m);
    let mut by_tgt: Vec<[u32; 2]> = corr.iter().map(|c| [c[1], c[0]]).collect();
    by_tgt.sort_unstable();
    let (ts, vis_t) = distinct_counts(&by_tgt, tgt_p2n, src_p2n, m, n);
    // Step 3: W' = min(r(i,j), r(j,i)), slack = 1 - r, corner 0.
    let mut w = vec![0f32; (n + 1) * (m + 1)];
    for i in 0..n {
        for j in 0..m {
            let r_ij = st[i * m + j] as f32 / size_s[i];
            let r_ji = ts[j * n + i] as f32 / size_t[j];
            w[i * (m + 1) + j] = r_ij.min(r_ji);
        }
        w[i * (m + 1) + m] = 1.0 - vis_s[i] as f32 / size_s[i];
    }
    for j in 0..m {
        w[n * (m + 1) + j] = 1.0 - vis_t[j] as f32 / size_t[j];
    }
    CoarseWeights { n, m, w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_built_ratios() {
        // Src: node 0 holds points 0,1,2,3; node 1 holds 4,5. Tgt: node 0 holds 0,1; node 1 holds 2,3,4.
        let src_p2n = [0, 0, 0, 0, 1, 1];
        let tgt_p2n = [0, 0, 1, 1, 1];
        // src 0 -> tgt 0 and tgt 1 (same node: counts once); src 1 -> tgt 2; src 4 -> tgt 3 and tgt 4.
        let corr = [[0, 0], [0, 1], [1, 2], [4, 3], [4, 4]];
        let w = coarse_weights(&src_p2n, &tgt_p2n, 2, 2, &corr);
        // r_src(0,0) = 1/4, r_tgt(0,0) = 2/2 -> 0.25; r_src(0,1) = 1/4, r_tgt(1,0) = 1/3 -> 0.25.
        assert!((w.at(0, 0) - 0.25).abs() < 1e-6);
        assert!((w.at(0, 1) - 0.25).abs() < 1e-6);
        assert_eq!(w.at(1, 0), 0.0);
        // r_src(1,1) = 1/2, r_tgt(1,1) = 2/3 -> 0.5.
        assert!((w.at(1, 1) - 0.5).abs() < 1e-6);
        // Slack: 1 - r(i): src node 0 has 2 of 4 visible, node 1 has 1 of 2; tgt node 0: 2 of 2, node 1: 3 of 3.
        assert!((w.at(0, 2) - 0.5).abs() < 1e-6);
        assert!((w.at(1, 2) - 0.5).abs() < 1e-6);
        assert!(w.at(2, 0).abs() < 1e-6 && w.at(2, 1).abs() < 1e-6);
        assert_eq!(w.at(2, 2), 0.0);
        assert_eq!(w.positive_pairs(), vec![(0, 0), (0, 1), (1, 1)]);
    }
}
