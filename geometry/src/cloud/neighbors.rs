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

/// Kd-trees over the support points of each cloud of a stacked batch, built once and shared by every
/// query set searched among those supports (a level's conv neighbours and pools, the finer level's upsamples).
pub struct SupportIndex {
    trees: Vec<Option<(ImmutableKdTree<f32, 3>, u32, usize)>>,
    shadow: u32,
}

impl SupportIndex {
    /// One tree per cloud of `supports` (split by `lengths`); an empty cloud gets none.
    pub fn new(supports: &[[f32; 3]], lengths: &[usize]) -> Self {
        let mut offsets = Vec::with_capacity(lengths.len());
        let mut offset = 0usize;
        for &len in lengths {
            offsets.push((offset, len));
            offset += len;
        }
        let trees = offsets
            .into_par_iter()
            .map(|(o, len)| {
                let slice = &supports[o..o + len];
                if slice.is_empty() {
                    None
                } else {
                    ImmutableKdTree::new_from_slice(slice).ok().map(|t| (t, o as u32, len))
                }
            })
            .collect();
        Self { trees, shadow: supports.len() as u32 }
    }

    /// The largest number of strict-radius neighbours of any query.
    fn count_widest(&self, queries: &[[f32; 3]], query_lengths: &[usize], r2: f32) -> usize {
        let cloud_of = cloud_of(query_lengths);
        queries
            .par_iter()
            .zip(cloud_of.par_iter())
            .map(|(q, &b)| match self.trees.get(b) {
                Some(Some((tree, _, _))) => tree
                    .query(q)
                    .within::<SquaredEuclidean<f32>>(r2)
                    .unsorted()
                    .execute()
                    .into_iter()
                    .filter(|h| h.distance < r2)
                    .count(),
                _ => 0,
            })
            .max()
            .unwrap_or(0)
    }

    /// Radius neighbours of stacked `queries` (split by `query_lengths`, cloud b searched among support
    /// cloud b only); see [`batch_radius_neighbors`].
    pub fn search(&self, queries: &[[f32; 3]], query_lengths: &[usize], radius: f32, limit: usize) -> Neighbors {
        let r2 = radius * radius;
        // Rows are written into a flat buffer of width `limit`; a huge (or absent) limit is bounded by the
        // largest support cloud, and past 256 columns by the widest row found (a first counting pass).
        let largest = self.trees.iter().flatten().map(|t| t.2).max().unwrap_or(0);
        let mut width = limit.min(largest).max(1);
        if width > 256 {
            width = self.count_widest(queries, query_lengths, r2).clamp(1, width);
        }
        let limit = width;
        // Step 1: which cloud each query belongs to.
        let cloud_of = cloud_of(query_lengths);
        // Step 2: the `limit` nearest within the strict radius, in (distance, index) order, written straight
        // into rows of width `limit`. Each hit becomes one (distance, index) key: the bits of a non-negative
        // f32 order as the value, so sorting the u64 keys sorts by distance, then index (ties at the
        // truncation boundary resolve by index; the reference's unstable sort resolves them either way).
        let mut data = vec![self.shadow; queries.len() * width];
        let counts: Vec<usize> = data
            .par_chunks_mut(width)
            .zip(queries.par_iter().zip(cloud_of.par_iter()))
            .map_init(Vec::new, |hits: &mut Vec<u64>, (row, (q, &b))| {
                let Some(Some((tree, offset, _))) = self.trees.get(b) else { return 0 };
                hits.clear();
                hits.extend(
                    tree.query(q)
                        .within::<SquaredEuclidean<f32>>(r2)
                        .unsorted()
                        .execute()
                        .into_iter()
                        .filter(|h| h.distance < r2)
                        .map(|h| ((h.distance.max(0.0).to_bits() as u64) << 32) | (h.item + offset) as u64),
                );
                if hits.len() > limit {
                    hits.select_nth_unstable(limit);
                    hits.truncate(limit);
                }
                hits.sort_unstable();
                for (slot, &h) in row.iter_mut().zip(hits.iter()) {
                    *slot = h as u32;
                }
                hits.len()
            })
            .collect();
        // Step 3: narrow to the widest row (as the reference pads to the widest row, then truncates).
        let cols = counts.iter().copied().max().unwrap_or(0).clamp(1, width);
        if cols < width {
            data = data.chunks(width).flat_map(|row| row[..cols].to_vec()).collect();
        }
        Neighbors { rows: queries.len(), cols, data, shadow: self.shadow }
    }

    /// The nearest support of each of the stacked `queries` (cloud b among support cloud b) if it lies
    /// strictly within `radius`, else the shadow index: a (queries, 1) matrix.
    pub fn nearest(&self, queries: &[[f32; 3]], query_lengths: &[usize], radius: f32) -> Neighbors {
        let r2 = radius * radius;
        let cloud_of = cloud_of(query_lengths);
        let data = queries
            .par_iter()
            .zip(cloud_of.par_iter())
            .map(|(q, &b)| match self.trees.get(b) {
                Some(Some((tree, offset, _))) => {
                    let hit = tree.query(q).nearest_one::<SquaredEuclidean<f32>>().execute();
                    if hit.distance < r2 { hit.item + offset } else { self.shadow }
                }
                _ => self.shadow,
            })
            .collect();
        Neighbors { rows: queries.len(), cols: 1, data, shadow: self.shadow }
    }
}

/// The cloud of each row of a stacked array split by `lengths`.
fn cloud_of(lengths: &[usize]) -> Vec<usize> {
    lengths.iter().enumerate().flat_map(|(b, &len)| std::iter::repeat_n(b, len)).collect()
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
    SupportIndex::new(supports, support_lengths).search(queries, query_lengths, radius, limit)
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
    fn nearest_is_the_first_column_within_the_radius() {
        // Two clouds of scattered points; queries of the second cloud find only its supports.
        let pts: Vec<[f32; 3]> =
            (0..60).map(|i| [(i * 37 % 11) as f32 * 0.3, (i * 13 % 7) as f32 * 0.2, 0.0]).collect();
        let queries: Vec<[f32; 3]> = (0..40).map(|i| [i as f32 * 0.09, (i % 5) as f32 * 0.25, 0.1]).collect();
        let index = SupportIndex::new(&pts, &[25, 35]);
        for radius in [0.15, 0.4, 10.0] {
            let nearest = index.nearest(&queries, &[15, 25], radius);
            let all = index.search(&queries, &[15, 25], radius, 60);
            assert_eq!((nearest.rows, nearest.cols, nearest.shadow), (40, 1, 60));
            // The same support or, at a tie, another at the same distance.
            let dist = |i: usize, j: u32| {
                (j != 60).then(|| (0..3).map(|k| (queries[i][k] - pts[j as usize][k]).powi(2)).sum::<f32>())
            };
            for i in 0..40 {
                assert_eq!(dist(i, nearest.row(i)[0]), dist(i, all.row(i)[0]), "query {i} at radius {radius}");
            }
        }
        assert!(index.nearest(&queries, &[15, 25], 0.15).data.contains(&60), "some query has none in 0.15");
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
