//! Radius neighbours in the layout KPConv expects: a dense (rows, cols) index matrix, each row sorted by
//! distance, truncated to a limit and padded with a shadow index.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

/// A dense neighbour matrix: row `i` lists support indices (stacked, global) of query `i` sorted by ascending
/// distance, padded with `shadow` (the number of support rows: a virtual "no neighbour").
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighbors {
    /// Number of query rows.
    pub rows: usize,
    /// Row width: min(widest row, limit).
    pub cols: usize,
    /// Row-major indices, `rows * cols` entries.
    pub data: Vec<u32>,
    /// The padding index (number of support points).
    pub shadow: u32,
}

impl Neighbors {
    /// Row `i` including padding.
    pub fn row(&self, i: usize) -> &[u32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Row `i` without the shadow padding.
    pub fn real(&self, i: usize) -> impl Iterator<Item = u32> + '_ {
        let shadow = self.shadow;
        self.row(i).iter().copied().filter(move |&j| j != shadow)
    }

    /// An empty matrix (no rows), as the last pyramid level's pools and upsamples.
    pub fn empty(shadow: u32) -> Self {
        Self { rows: 0, cols: 1, data: Vec::new(), shadow }
    }
}

/// A kd-tree over one cloud's support points, remembering where they start in the stacked array.
struct Support {
    tree: ImmutableKdTree<f32, 3>,
    offset: u32,
}

/// Radius neighbours for stacked batches: queries of cloud `b` are searched among supports of cloud `b` only
/// (`query_lengths` and `support_lengths` split the stacked arrays). The test is strict (`d^2 < r^2`). Rows are
/// sorted by (distance, index), written as stacked indices, padded to the widest row with the shadow index
/// (total support count) and truncated to `limit` columns.
pub fn batch_radius_neighbors(
    queries: &[[f32; 3]],
    supports: &[[f32; 3]],
    query_lengths: &[usize],
    support_lengths: &[usize],
    radius: f32,
    limit: usize,
) -> Neighbors {
    let shadow = supports.len() as u32;
    let r2 = radius * radius;
    // Step 1: one tree per cloud of the batch (an empty cloud gets none).
    let mut trees: Vec<Option<Support>> = Vec::with_capacity(support_lengths.len());
    let mut offset = 0usize;
    for &len in support_lengths {
        let slice = &supports[offset..offset + len];
        let tree = if slice.is_empty() { None } else { ImmutableKdTree::new_from_slice(slice).ok() };
        trees.push(tree.map(|tree| Support { tree, offset: offset as u32 }));
        offset += len;
    }
    // Step 2: which cloud each query belongs to.
    let mut cloud_of = Vec::with_capacity(queries.len());
    for (b, &len) in query_lengths.iter().enumerate() {
        cloud_of.extend(std::iter::repeat_n(b, len));
    }
    // Step 3: sorted, truncated neighbour lists in parallel.
    let lists: Vec<Vec<u32>> = queries
        .par_iter()
        .zip(cloud_of.par_iter())
        .map(|(q, &b)| {
            let Some(Some(s)) = trees.get(b) else { return Vec::new() };
            let mut hits: Vec<(f32, u32)> = s
                .tree
                .query(q)
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .execute()
                .into_iter()
                .filter(|h| h.distance < r2)
                .map(|h| (h.distance, h.item + s.offset))
                .collect();
            hits.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            hits.truncate(limit);
            hits.into_iter().map(|h| h.1).collect()
        })
        .collect();
    // Step 4: pad to a dense matrix.
    let cols = lists.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let mut data = vec![shadow; lists.len() * cols];
    for (row, list) in data.chunks_mut(cols).zip(&lists) {
        row[..list.len()].copy_from_slice(list);
    }
    Neighbors { rows: lists.len(), cols, data, shadow }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sorted_strict_and_padded() {
        // Points on a line at 0, 1, 2, 3; radius 2 is strict so distance exactly 2 is excluded.
        let pts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]];
        let n = batch_radius_neighbors(&pts, &pts, &[4], &[4], 2.0, 10);
        assert_eq!(n.cols, 3);
        assert_eq!(n.row(0), &[0, 1, 4]);
        assert_eq!(n.row(1), &[1, 0, 2]);
        assert_eq!(n.real(3).collect::<Vec<_>>(), vec![3, 2]);
    }

    #[test]
    fn batches_do_not_mix_and_indices_are_stacked() {
        // Two clouds at the same place: neighbours come only from the own cloud, with stacked indices.
        let pts = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.1, 0.0, 0.0]];
        let n = batch_radius_neighbors(&pts, &pts, &[2, 2], &[2, 2], 0.5, 10);
        assert_eq!(n.row(0), &[0, 1]);
        assert_eq!(n.row(2), &[2, 3]);
        assert_eq!(n.shadow, 4);
    }

    #[test]
    fn truncation_to_limit() {
        let pts: Vec<[f32; 3]> = (0..50).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
        let n = batch_radius_neighbors(&pts, &pts, &[50], &[50], 10.0, 7);
        assert_eq!(n.cols, 7);
        assert_eq!(n.row(0), &[0, 1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn many_identical_points_are_all_found() {
        // The kd-tree bucket pitfall: 500 copies of one point must all be neighbours of each other.
        let pts = vec![[1.0f32, 2.0, 3.0]; 500];
        let n = batch_radius_neighbors(&pts, &pts, &[500], &[500], 0.01, 1000);
        assert_eq!(n.cols, 500);
        assert!(n.row(17).iter().all(|&j| j < 500));
    }
}
