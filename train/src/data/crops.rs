//! Pairs cut from single real scans: two overlapping ball crops around nearby centres of one cloud, the
//! target moved by a random rigid motion (the ground truth). Noise is added later by the augmentation.

use super::{PairSource, TrainPair};
use crate::error::DataError;
use cofinet_geometry::cloud::se3::{apply_all, random_rigid};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Crop geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct CropSettings {
    /// Ball radius of each crop in metres.
    pub radius: f32,
    /// Distance between the two crop centres, as a fraction of the radius (smaller = more overlap).
    pub offset: (f32, f32),
    /// Translation bound of the random motion in metres.
    pub max_translation: f64,
    /// Crops with fewer points are re-drawn.
    pub min_points: usize,
}

impl Default for CropSettings {
    fn default() -> Self {
        Self { radius: 1.5, offset: (0.3, 0.8), max_translation: 0.5, min_points: 500 }
    }
}

/// Pairs cut from single scans, deterministic by index.
#[derive(Debug, Clone)]
pub struct CropSource {
    clouds: Vec<(String, Vec<[f32; 3]>)>,
    settings: CropSettings,
    seed: u64,
}

impl CropSource {
    /// From named, already voxelised clouds.
    pub fn new(clouds: Vec<(String, Vec<[f32; 3]>)>, settings: CropSettings, seed: u64) -> Result<Self, DataError> {
        if clouds.iter().all(|c| c.1.len() < settings.min_points) {
            return Err(DataError::Empty(format!("no cloud has {} points to crop from", settings.min_points)));
        }
        Ok(Self { clouds, settings, seed })
    }
}

fn ball(points: &[[f32; 3]], c: [f32; 3], r: f32) -> Vec<[f32; 3]> {
    let r2 = r * r;
    points.iter().copied().filter(|p| (0..3).map(|a| (p[a] - c[a]).powi(2)).sum::<f32>() < r2).collect()
}

impl PairSource for CropSource {
    fn len(&self) -> Option<usize> {
        None
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let s = &self.settings;
        for _ in 0..50 {
            // Step 1: a cloud and a centre on it, a second centre nearby.
            let (name, cloud) = &self.clouds[rng.random_range(0..self.clouds.len())];
            if cloud.len() < s.min_points {
                continue;
            }
            let c1 = cloud[rng.random_range(0..cloud.len())];
            let d = s.radius * rng.random_range(s.offset.0..=s.offset.1);
            let dir: [f32; 3] = std::array::from_fn(|_| rng.random_range(-1.0f32..1.0));
            let norm = dir.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-6);
            let c2 = std::array::from_fn(|a| c1[a] + d * dir[a] / norm);
            // Step 2: the two crops; the target moved by a random rigid motion.
            let src = ball(cloud, c1, s.radius);
            let tgt = ball(cloud, c2, s.radius);
            if src.len() < s.min_points || tgt.len() < s.min_points {
                continue;
            }
            let gt = random_rigid(&mut rng, s.max_translation);
            return Ok(TrainPair { name: format!("{name}-crop{index}"), src, tgt: apply_all(&gt, &tgt), gt });
        }
        Err(DataError::Empty(format!("no crop with {} points found for index {index}", s.min_points)))
    }

    fn describe(&self) -> String {
        format!(
            "crops of {} scans (endless, radius {} m, centres {}-{} radii apart)",
            self.clouds.len(),
            self.settings.radius,
            self.settings.offset.0,
            self.settings.offset.1
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::correspondences::ground_truth_correspondences;

    #[test]
    fn crops_overlap_under_their_ground_truth() {
        let cloud: Vec<[f32; 3]> =
            (0..40_000).map(|i| [(i % 200) as f32 * 0.02, (i / 200) as f32 * 0.02, 0.0]).collect();
        let src =
            CropSource::new(vec![("plane".into(), cloud)], CropSettings { radius: 1.0, ..CropSettings::default() }, 3)
                .expect("source");
        let a = src.pair(5).expect("pair");
        assert_eq!(a, src.pair(5).expect("pair"));
        let corr = ground_truth_correspondences(&a.src, &a.tgt, &a.gt, 0.005).expect("tree");
        assert!(corr.len() > a.src.len() / 10, "{} of {}", corr.len(), a.src.len());
    }

    #[test]
    fn farther_centres_give_lower_overlap() {
        // On a plane, discs of radius 1 with centres d apart overlap by about 1 - 0.64 d (area) for small d.
        let cloud: Vec<[f32; 3]> =
            (0..40_000).map(|i| [(i % 200) as f32 * 0.02, (i / 200) as f32 * 0.02, 0.0]).collect();
        let overlap = |offset: (f32, f32)| {
            let src = CropSource::new(
                vec![("plane".into(), cloud.clone())],
                CropSettings { radius: 1.0, offset, min_points: 100, ..CropSettings::default() },
                3,
            )
            .expect("source");
            let (mut hit, mut all) = (0, 0);
            for i in 0..10 {
                let p = src.pair(i).expect("pair");
                hit += ground_truth_correspondences(&p.src, &p.tgt, &p.gt, 0.005).expect("tree").len();
                all += p.src.len();
            }
            hit as f64 / all as f64
        };
        let (near, far) = (overlap((0.3, 0.4)), overlap((1.2, 1.3)));
        assert!(near > 0.6 && far < 0.35 && far > 0.05, "near {near}, far {far}");
    }
}
