//! Voxel-grid subsampling: the barycentre grid of KPConv's `grid_subsampling` and the one-point-per-cell
//! filter used to pre-voxelise raw scans.

use std::collections::HashMap;

/// Axis-aligned bounding box `(min, max)` of a cloud (infinite bounds for an empty one).
pub fn bounds(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            min[a] = min[a].min(p[a]);
            max[a] = max[a].max(p[a]);
        }
    }
    (min, max)
}

/// Length of the bounding-box diagonal of a cloud (infinite for an empty one).
pub fn diagonal(points: &[[f32; 3]]) -> f32 {
    let (min, max) = bounds(points);
    (0..3).map(|a| (max[a] - min[a]).powi(2)).sum::<f32>().sqrt()
}

/// Integer cell coordinates of every point for a grid of cell size `dl` anchored at `floor(min / dl) * dl`,
/// computed in float32 exactly as the reference's C++ does.
fn cell_keys(points: &[[f32; 3]], dl: f32) -> Vec<u64> {
    // Step 1: bounding box of the cloud.
    let (min, max) = bounds(points);
    // Step 2: grid origin and extent in cells (float32 arithmetic, as the reference). The origin can land a
    // hair above the minimum (min * (1/dl) rounding up); such points get cell -1, which the reference's
    // size_t arithmetic wraps into a key of its own, so keys are computed with the same wrapping.
    let inv = 1.0f32 / dl;
    let origin = min.map(|m| (m * inv).floor() * dl);
    let n_cells: [u64; 3] =
        std::array::from_fn(|a| (((max[a] - origin[a]) / dl).floor() as i64 as u64).wrapping_add(1));
    // Step 3: one linear key per point.
    points
        .iter()
        .map(|p| {
            let c: [u64; 3] = std::array::from_fn(|a| ((p[a] - origin[a]) / dl).floor() as i64 as u64);
            c[0].wrapping_add(n_cells[0].wrapping_mul(c[1]))
                .wrapping_add(n_cells[0].wrapping_mul(n_cells[1]).wrapping_mul(c[2]))
        })
        .collect()
}

/// Barycentre grid subsampling with cell size `dl` (metres): one output point per occupied cell, the mean of
/// its points (float32 sum in input order, times `1/count`). Output order is the order in which cells are
/// first met in the input (deterministic; the reference uses a hash-map order instead, so compare as sets).
pub fn grid_subsample(points: &[[f32; 3]], dl: f32) -> Vec<[f32; 3]> {
    if points.is_empty() {
        return Vec::new();
    }
    let keys = cell_keys(points, dl);
    // Step 1: accumulate sums and counts per cell, cells numbered by first appearance.
    let mut slot_of: HashMap<u64, usize> = HashMap::with_capacity(points.len() / 4 + 1);
    let mut sums: Vec<[f32; 3]> = Vec::new();
    let mut counts: Vec<u32> = Vec::new();
    for (p, k) in points.iter().zip(&keys) {
        let slot = *slot_of.entry(*k).or_insert_with(|| {
            sums.push([0.0; 3]);
            counts.push(0);
            sums.len() - 1
        });
        for a in 0..3 {
            sums[slot][a] += p[a];
        }
        counts[slot] += 1;
    }
    // Step 2: barycentres.
    sums.iter()
        .zip(&counts)
        .map(|(s, &c)| {
            let w = (1.0f64 / c as f64) as f32;
            s.map(|v| v * w)
        })
        .collect()
}

/// [`grid_subsample`] and [`voxel_filter_indices`] in one pass: the barycentre of every occupied cell and the
/// index of the first input point in it, cells in the order first met.
pub fn grid_subsample_with_first(points: &[[f32; 3]], dl: f32) -> (Vec<[f32; 3]>, Vec<usize>) {
    if points.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let keys = cell_keys(points, dl);
    let mut slot_of: HashMap<u64, usize> = HashMap::with_capacity(points.len() / 4 + 1);
    let (mut sums, mut counts, mut first): (Vec<[f32; 3]>, Vec<u32>, Vec<usize>) = (Vec::new(), Vec::new(), Vec::new());
    for (i, (p, k)) in points.iter().zip(&keys).enumerate() {
        let slot = *slot_of.entry(*k).or_insert_with(|| {
            sums.push([0.0; 3]);
            counts.push(0);
            first.push(i);
            sums.len() - 1
        });
        for a in 0..3 {
            sums[slot][a] += p[a];
        }
        counts[slot] += 1;
    }
    let centres = sums
        .iter()
        .zip(&counts)
        .map(|(s, &c)| {
            let w = (1.0f64 / c as f64) as f32;
            s.map(|v| v * w)
        })
        .collect();
    (centres, first)
}

/// One-point-per-cell voxel filter with cell size `voxel` (metres): keeps, for every occupied cell, the first
/// input point that falls in it, so output points are real measurements. Returns the kept indices in input
/// order.
pub fn voxel_filter_indices(points: &[[f32; 3]], voxel: f32) -> Vec<usize> {
    if points.is_empty() {
        return Vec::new();
    }
    let keys = cell_keys(points, voxel);
    let mut seen: HashMap<u64, ()> = HashMap::with_capacity(points.len() / 4 + 1);
    keys.iter().enumerate().filter_map(|(i, k)| seen.insert(*k, ()).is_none().then_some(i)).collect()
}

/// One-point-per-cell voxel filter (see [`voxel_filter_indices`]) returning the kept points.
pub fn voxel_filter(points: &[[f32; 3]], voxel: f32) -> Vec<[f32; 3]> {
    voxel_filter_indices(points, voxel).into_iter().map(|i| points[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pass_equals_the_two() {
        let pts: Vec<[f32; 3]> =
            (0..2000).map(|i| [(i as f32 * 0.37).sin(), (i as f32 * 0.13).cos(), (i % 17) as f32 * 0.05]).collect();
        let (centres, first) = grid_subsample_with_first(&pts, 0.1);
        assert_eq!(centres, grid_subsample(&pts, 0.1));
        assert_eq!(first, voxel_filter_indices(&pts, 0.1));
    }

    #[test]
    fn barycentre_of_each_cell() {
        // Two cells of size 1: {0.1, 0.3} and {1.5}.
        let pts = [[0.1, 0.1, 0.1], [0.3, 0.3, 0.3], [1.5, 0.2, 0.2]];
        let out = grid_subsample(&pts, 1.0);
        assert_eq!(out.len(), 2);
        assert!((out[0][0] - 0.2).abs() < 1e-6);
        assert!((out[1][0] - 1.5).abs() < 1e-6);
    }

    #[test]
    fn identical_points_collapse_to_one() {
        let pts = vec![[0.5f32, 0.5, 0.5]; 1000];
        assert_eq!(grid_subsample(&pts, 0.05), vec![[0.5, 0.5, 0.5]]);
        assert_eq!(voxel_filter(&pts, 0.05).len(), 1);
    }

    #[test]
    fn empty_input_gives_empty_output() {
        assert!(grid_subsample(&[], 0.1).is_empty());
        assert!(voxel_filter(&[], 0.1).is_empty());
    }

    #[test]
    fn filter_keeps_first_point_per_cell_and_spacing() {
        // A dense line: a 0.1 m filter keeps points at least one cell apart and at most two cells apart.
        let pts: Vec<[f32; 3]> = (0..1000).map(|i| [i as f32 * 0.001, 0.0, 0.0]).collect();
        let kept = voxel_filter(&pts, 0.1);
        assert_eq!(kept.len(), 10);
        assert_eq!(kept[0], [0.0, 0.0, 0.0]);
        for w in kept.windows(2) {
            assert!(w[1][0] - w[0][0] > 0.09 && w[1][0] - w[0][0] < 0.11);
        }
    }
}
