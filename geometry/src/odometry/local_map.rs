//! The local map (KISS-ICP, Sec. III-E): a hash of voxels of edge `voxel`, each holding at most
//! `max_points` points in the world frame. Points are added as they come until a voxel is full, and only
//! where no point of the voxel is nearer than the spacing `sqrt(voxel^2 / max_points)` (so that a voxel's
//! points spread over it rather than pile up where the sensor passed first); voxels farther than
//! `max_range` from the sensor are dropped, and a query's nearest neighbour is searched in the 27 voxels
//! around it.

use rustc_hash::FxHashMap;

/// A voxel's integer coordinates.
type Key = [i32; 3];

/// Voxel-hash map of world points.
#[derive(Debug, Clone)]
pub struct LocalMap {
    voxel: f32,
    max_points: usize,
    /// Squared least distance between two points of a voxel.
    spacing2: f32,
    cells: FxHashMap<Key, Vec<[f32; 3]>>,
}

impl LocalMap {
    /// An empty map of voxels of edge `voxel` (metres), at most `max_points` points each.
    pub fn new(voxel: f32, max_points: usize) -> Self {
        let max_points = max_points.max(1);
        Self { voxel, max_points, spacing2: voxel * voxel / max_points as f32, cells: FxHashMap::default() }
    }

    fn key(&self, p: &[f32; 3]) -> Key {
        p.map(|c| (c / self.voxel).floor() as i32)
    }

    /// Whether the map holds no point.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Points held.
    pub fn len(&self) -> usize {
        self.cells.values().map(Vec::len).sum()
    }

    /// Adds world points, each to its voxel unless that voxel is full or holds a point nearer than the
    /// spacing.
    pub fn add(&mut self, points: &[[f32; 3]]) {
        for p in points {
            let key = self.key(p);
            let cell = self.cells.entry(key).or_insert_with(|| Vec::with_capacity(self.max_points));
            if cell.len() < self.max_points && cell.iter().all(|q| distance2(p, q) >= self.spacing2) {
                cell.push(*p);
            }
        }
    }

    /// Drops the voxels whose first point lies farther than `max_range` from `origin`.
    pub fn remove_far(&mut self, origin: [f32; 3], max_range: f32) {
        let r2 = max_range * max_range;
        self.cells.retain(|_, cell| cell.first().is_some_and(|p| distance2(p, &origin) <= r2));
    }

    /// The nearest map point to `q` in the 27 voxels around it, and its squared distance.
    pub fn nearest(&self, q: &[f32; 3]) -> Option<([f32; 3], f32)> {
        let k = self.key(q);
        let mut best: Option<([f32; 3], f32)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cell) = self.cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else { continue };
                    for p in cell {
                        let d2 = distance2(p, q);
                        if best.is_none_or(|(_, b)| d2 < b) {
                            best = Some((*p, d2));
                        }
                    }
                }
            }
        }
        best
    }

    /// Every point held (in no particular order).
    pub fn points(&self) -> Vec<[f32; 3]> {
        self.cells.values().flatten().copied().collect()
    }
}

fn distance2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_voxel_takes_no_more_points_nor_one_too_near() {
        // Spacing sqrt(1 / 4) = 0.5.
        let mut map = LocalMap::new(1.0, 4);
        map.add(&[[0.1, 0.1, 0.1], [0.2, 0.2, 0.2], [0.9, 0.1, 0.1], [0.1, 0.9, 0.1], [0.1, 0.1, 0.9]]);
        assert_eq!(map.len(), 4, "the second point is too near the first, the fifth finds the voxel full");
        map.add(&[[1.5, 0.5, 0.5]]);
        assert_eq!(map.len(), 5);
    }

    #[test]
    fn the_nearest_point_is_found_across_a_voxel_face() {
        let mut map = LocalMap::new(1.0, 20);
        map.add(&[[0.95, 0.5, 0.5], [0.1, 0.5, 0.5]]);
        let (p, d2) = map.nearest(&[1.05, 0.5, 0.5]).expect("a neighbour");
        assert_eq!(p, [0.95, 0.5, 0.5]);
        assert!((d2 - 0.01).abs() < 1e-6);
        assert!(map.nearest(&[5.0, 5.0, 5.0]).is_none(), "nothing within the 27 voxels");
    }

    #[test]
    fn far_voxels_are_dropped() {
        let mut map = LocalMap::new(1.0, 20);
        map.add(&[[0.5, 0.5, 0.5], [50.5, 0.5, 0.5]]);
        map.remove_far([0.0; 3], 10.0);
        assert_eq!(map.points(), vec![[0.5, 0.5, 0.5]]);
    }
}
