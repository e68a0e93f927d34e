//! The KPConv pyramid of a stacked src/tgt pair: points, neighbours, pools and upsamples per level
//! (the point encoding of Sec. 3.1: KPConv's grid subsampling and radius neighbourhoods, Thomas et al. 2019).

use super::neighbors::{Neighbors, SupportIndex};
use super::voxel::grid_subsample;
use rayon::prelude::*;

/// Pyramid geometry: cell sizes, radii and neighbour limits.
#[derive(Debug, Clone, PartialEq)]
pub struct PyramidSettings {
    /// Number of levels (level 0 = input points, the last level = coarse nodes).
    pub num_levels: usize,
    /// Base cell size in metres; level l+1 is grid-subsampled with cell `2 * first_subsampling_dl * 2^l`.
    pub first_subsampling_dl: f32,
    /// Neighbour radius in cell units: `r_l = conv_radius * first_subsampling_dl * 2^l`.
    pub conv_radius: f32,
    /// Maximum neighbours kept per level (conv, pool and upsample arrays of that level).
    pub neighbor_limits: Vec<usize>,
}

impl Default for PyramidSettings {
    /// The 3DMatch configuration: 4 levels, 2.5 cm base cell, radius 2.5 cells, limits [38, 36, 36, 38].
    fn default() -> Self {
        Self { num_levels: 4, first_subsampling_dl: 0.025, conv_radius: 2.5, neighbor_limits: vec![38, 36, 36, 38] }
    }
}

impl PyramidSettings {
    /// An outdoor (KITTI-scale) configuration: the same 4 levels with a 30 cm base cell and a radius of 4.25
    /// cells (the KITTI yaml's values). The neighbour limits are an assumption (the official code calibrates
    /// them on training data that is not available here).
    pub fn kitti() -> Self {
        Self { num_levels: 4, first_subsampling_dl: 0.3, conv_radius: 4.25, neighbor_limits: vec![40, 40, 40, 40] }
    }

    /// Neighbour radius of level `l` in metres.
    pub fn radius(&self, l: usize) -> f32 {
        self.conv_radius * self.first_subsampling_dl * (1u32 << l) as f32
    }

    /// Cell size used to build level `l + 1` from level `l`.
    pub fn cell(&self, l: usize) -> f32 {
        2.0 * self.first_subsampling_dl * (1u32 << l) as f32
    }
}

/// One pyramid level, src rows first then tgt rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    /// Stacked points, (N_l, 3).
    pub points: Vec<[f32; 3]>,
    /// `[n_src, n_tgt]` at this level.
    pub lengths: [usize; 2],
    /// Radius-r_l neighbours among this level's points, (N_l, limit_l), shadow N_l.
    pub neighbors: Neighbors,
    /// For each next-level point, radius-r_l neighbours among this level's points, (N_{l+1}, limit_l),
    /// shadow N_l. Empty at the last level.
    pub pools: Neighbors,
    /// For each point of this level, the nearest next-level point within radius 2r_l, (N_l, 1), shadow
    /// N_{l+1} where there is none: column 0 of the reference's radius-2r_l neighbours, the only column
    /// the decoder reads. Empty at the last level.
    pub upsamples: Neighbors,
}

impl Level {
    /// The src rows of `points`.
    pub fn src_points(&self) -> &[[f32; 3]] {
        &self.points[..self.lengths[0]]
    }

    /// The tgt rows of `points`.
    pub fn tgt_points(&self) -> &[[f32; 3]] {
        &self.points[self.lengths[0]..]
    }
}

/// The full pyramid of a src/tgt pair.
#[derive(Debug, Clone, PartialEq)]
pub struct Pyramid {
    /// Levels from fine (input points) to coarse (nodes).
    pub levels: Vec<Level>,
}

impl Pyramid {
    /// Builds the pyramid from raw src and tgt points (level 0 = the points as given; no subsampling).
    pub fn build(src: &[[f32; 3]], tgt: &[[f32; 3]], settings: &PyramidSettings) -> Self {
        // Step 1: level points by per-cloud grid subsampling.
        let mut clouds = vec![(src.to_vec(), tgt.to_vec())];
        for l in 0..settings.num_levels.saturating_sub(1) {
            let (s, t) = &clouds[l];
            let dl = settings.cell(l);
            let (s, t) = rayon::join(|| grid_subsample(s, dl), || grid_subsample(t, dl));
            clouds.push((s, t));
        }
        // Step 2: stack and connect.
        let stacked = clouds
            .into_iter()
            .map(|(s, t)| {
                let lengths = [s.len(), t.len()];
                let mut p = s;
                p.extend(t);
                (p, lengths)
            })
            .collect();
        Self::connect(stacked, settings)
    }

    /// Computes neighbours, pools and upsamples for given stacked level points (for example the reference's
    /// own subsampled points, to test later stages in isolation).
    pub fn connect(level_points: Vec<(Vec<[f32; 3]>, [usize; 2])>, settings: &PyramidSettings) -> Self {
        let n = level_points.len();
        // Step 1: one tree set per level, shared by its neighbours and pools and the finer level's upsamples.
        let index: Vec<SupportIndex> = level_points.par_iter().map(|(p, len)| SupportIndex::new(p, len)).collect();
        let levels = (0..n)
            .into_par_iter()
            .map(|l| {
                let (points, lengths) = &level_points[l];
                let limit = settings.neighbor_limits.get(l).copied().unwrap_or(usize::MAX);
                let r = settings.radius(l);
                // Step 2: conv neighbours within the level.
                let neighbors = index[l].search(points, lengths, r, limit);
                // Step 3: pools and upsamples against the next level.
                let (pools, upsamples) = match level_points.get(l + 1) {
                    Some((next, next_lengths)) => rayon::join(
                        || index[l].search(next, next_lengths, r, limit),
                        || index[l + 1].nearest(points, lengths, 2.0 * r),
                    ),
                    None => (Neighbors::empty(points.len() as u32), Neighbors::empty(0)),
                };
                Level { points: points.clone(), lengths: *lengths, neighbors, pools, upsamples }
            })
            .collect();
        Self { levels }
    }

    /// The coarse level (nodes).
    pub fn nodes(&self) -> &Level {
        &self.levels[self.levels.len() - 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(n: usize, step: f32, offset: f32) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    v.push([offset + i as f32 * step, j as f32 * step, k as f32 * step]);
                }
            }
        }
        v
    }

    #[test]
    fn shapes_and_shadows_are_consistent() {
        let src = cube(20, 0.025, 0.0);
        let tgt = cube(16, 0.025, 0.3);
        let p = Pyramid::build(&src, &tgt, &PyramidSettings::default());
        assert_eq!(p.levels.len(), 4);
        assert_eq!(p.levels[0].lengths, [8000, 4096]);
        for (l, level) in p.levels.iter().enumerate() {
            let n = level.points.len();
            assert_eq!(level.lengths[0] + level.lengths[1], n);
            assert_eq!(level.neighbors.rows, n);
            assert_eq!(level.neighbors.shadow as usize, n);
            assert!(level.neighbors.data.iter().all(|&j| j as usize <= n));
            if l + 1 < p.levels.len() {
                let next = p.levels[l + 1].points.len();
                assert!(next < n, "level {l} must shrink");
                assert_eq!(level.pools.rows, next);
                assert_eq!(level.upsamples.rows, n);
                assert_eq!(level.upsamples.shadow as usize, next);
                // Every point has its upsample node in its own cloud.
                for i in 0..n {
                    let j = level.upsamples.row(i)[0] as usize;
                    assert!(j < next);
                    assert_eq!(i < level.lengths[0], j < p.levels[l + 1].lengths[0]);
                }
            } else {
                assert_eq!(level.pools.rows, 0);
            }
        }
    }

    #[test]
    fn radii_follow_the_reference() {
        let s = PyramidSettings::default();
        assert!((s.radius(0) - 0.0625).abs() < 1e-7);
        assert!((s.radius(3) - 0.5).abs() < 1e-7);
        assert!((s.cell(0) - 0.05).abs() < 1e-7);
        assert!((s.cell(2) - 0.2).abs() < 1e-7);
    }
}
