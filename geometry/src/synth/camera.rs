//! Simulated depth camera: pinhole ray casting with depth noise and dropout.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use rayon::prelude::*;

use super::scene::Scene;
use super::{Result, SynthError};
use crate::cloud::se3::{apply_all, rotation_matrix};

/// Largest accepted image side, in pixels.
const MAX_SIDE: usize = 8192;

/// A pinhole depth sensor casting one ray per pixel (square pixels).
///
/// Sensor frame: x right, y down, z forward (metres).
#[derive(Clone, Debug, PartialEq)]
pub struct DepthCamera {
    /// Image width in pixels (rays per row).
    pub width: usize,
    /// Image height in pixels (rays per column).
    pub height: usize,
    /// Horizontal field of view in degrees.
    pub fov_x_deg: f64,
    /// Hits nearer than this along the ray are dropped (metres).
    pub min_range: f64,
    /// Hits farther than this along the ray are dropped (metres).
    pub max_range: f64,
    /// Standard deviation of the range noise along the ray (metres; metres per metre if proportional).
    pub noise_sigma: f64,
    /// When true the noise sigma is `noise_sigma * range` instead of constant.
    pub noise_proportional: bool,
    /// Probability that a valid pixel is dropped (missing depth).
    pub dropout: f64,
}

impl Default for DepthCamera {
    /// A low-resolution RGB-D sensor like the ones behind 3DMatch fragments.
    fn default() -> Self {
        Self {
            width: 128,
            height: 96,
            fov_x_deg: 65.0,
            min_range: 0.3,
            max_range: 4.5,
            noise_sigma: 0.005,
            noise_proportional: false,
            dropout: 0.1,
        }
    }
}

impl DepthCamera {
    /// Checks the image size, field of view, ranges, noise and dropout.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(SynthError::InvalidSettings(format!("camera: {m}")));
        if self.width == 0 || self.height == 0 || self.width > MAX_SIDE || self.height > MAX_SIDE {
            return bad(&format!("image size {}x{} must be within 1..={MAX_SIDE}", self.width, self.height));
        }
        if !(self.fov_x_deg > 0.0 && self.fov_x_deg < 179.0) {
            return bad("fov_x_deg must be in (0, 179)");
        }
        if !(self.min_range >= 0.0 && self.max_range.is_finite() && self.max_range > self.min_range) {
            return bad("ranges must satisfy 0 <= min_range < max_range < inf");
        }
        if !(self.noise_sigma >= 0.0 && self.noise_sigma.is_finite()) {
            return bad("noise_sigma must be finite and >= 0");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout must be in [0, 1)");
        }
        Ok(())
    }

    /// Same camera without noise or dropout (for exact geometry).
    pub fn noise_free(&self) -> Self {
        Self { noise_sigma: 0.0, dropout: 0.0, ..self.clone() }
    }

    /// Unit ray directions in the sensor frame, row-major.
    pub fn ray_directions(&self) -> Vec<Vector3<f64>> {
        let f = (self.width as f64 / 2.0) / (self.fov_x_deg.to_radians() / 2.0).tan();
        let (cx, cy) = (self.width as f64 / 2.0, self.height as f64 / 2.0);
        (0..self.height)
            .flat_map(|v| {
                (0..self.width)
                    .map(move |u| Vector3::new((u as f64 + 0.5 - cx) / f, (v as f64 + 0.5 - cy) / f, 1.0).normalize())
            })
            .collect()
    }

    /// Scans `scene` from `pose` (sensor to world); returns hit points in the sensor frame.
    ///
    /// Rays are cast in parallel; noise and dropout are then drawn from `rng` in
    /// pixel order (two draws per pixel), so the result is deterministic.
    pub fn scan<R: Rng + ?Sized>(&self, scene: &Scene, pose: &Isometry3<f64>, rng: &mut R) -> Result<Vec<[f32; 3]>> {
        self.validate()?;
        if !pose.to_homogeneous().iter().all(|x| x.is_finite()) {
            return Err(SynthError::InvalidSettings("camera pose must be finite".into()));
        }
        let dirs = self.ray_directions();
        let origin = Point3::from(pose.translation.vector);
        let rot = rotation_matrix(pose);
        // parallel noise-free casting, order preserved
        let hits: Vec<Option<f64>> = dirs.par_iter().map(|d| scene.cast(&origin, &(rot * d), self.max_range)).collect();
        // sequential noise and dropout
        let mut out = Vec::with_capacity(hits.len());
        for (d, hit) in dirs.iter().zip(hits) {
            let keep = rng.random::<f64>() >= self.dropout;
            let n: f64 = rng.sample(StandardNormal);
            let Some(t) = hit.filter(|&t| keep && t >= self.min_range) else {
                continue;
            };
            let sigma = if self.noise_proportional { self.noise_sigma * t } else { self.noise_sigma };
            let r = t + sigma * n;
            if r > 0.0 {
                out.push([(d.x * r) as f32, (d.y * r) as f32, (d.z * r) as f32]);
            }
        }
        Ok(out)
    }

    /// Fuses scans from several `poses` into one fragment expressed in the frame of `poses[0]`.
    ///
    /// Points are concatenated, not voxelised; downsample afterwards if needed.
    pub fn scan_fragment<R: Rng + ?Sized>(
        &self,
        scene: &Scene,
        poses: &[Isometry3<f64>],
        rng: &mut R,
    ) -> Result<Vec<[f32; 3]>> {
        let Some(reference) = poses.first() else {
            return Err(SynthError::InvalidSettings("fragment needs at least one view".into()));
        };
        let to_ref = reference.inverse();
        let mut out = Vec::new();
        for pose in poses {
            // scan, then move the points from this view into the reference view
            let rel = to_ref * pose;
            out.extend(apply_all(&rel, &self.scan(scene, pose, rng)?));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::RoomSettings;
    use crate::synth::pose::camera_pose;
    use crate::synth::primitives::{OrientedBox, Rect};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn small() -> DepthCamera {
        DepthCamera { width: 40, height: 30, ..DepthCamera::default() }
    }

    #[test]
    fn box_occludes_wall() {
        // wall at x = 3, box in front of it at x = 1.5..2 in the central field of view
        let mut s = Scene::new();
        s.push(Rect::new(Point3::new(3.0, 0.0, 0.0), Vector3::y(), Vector3::z(), 5.0, 5.0));
        s.push(OrientedBox::axis_aligned(Point3::new(1.5, -0.3, -0.3), Point3::new(2.0, 0.3, 0.3)));
        let cam = small().noise_free();
        let pose = camera_pose(Point3::origin(), 0.0, 0.0, 0.0);
        let pts = cam.scan(&s, &pose, &mut ChaCha8Rng::seed_from_u64(0)).expect("scan");
        assert_eq!(pts.len(), cam.width * cam.height);
        let world = apply_all(&pose, &pts);
        let on_box = world.iter().filter(|p| (p[0] - 1.5).abs() < 1e-4).count();
        assert!(on_box > 20, "box hit by {on_box} rays");
        // nothing behind the box (|y|, |z| < 0.3 * 3 / 1.5 on the wall is shadowed)
        let shadowed =
            world.iter().filter(|p| (p[0] - 3.0).abs() < 1e-4 && p[1].abs() < 0.55 && p[2].abs() < 0.55).count();
        assert_eq!(shadowed, 0);
    }

    #[test]
    fn scan_points_lie_on_surfaces() {
        let scene = Scene::room(3, &RoomSettings::default()).expect("room");
        let cam = small();
        let pose = camera_pose(Point3::new(1.2, 1.3, 1.5), 0.8, -0.3, 0.0);
        let pts = cam.scan(&scene, &pose, &mut ChaCha8Rng::seed_from_u64(1)).expect("scan");
        assert!(pts.len() > 800, "{} points", pts.len());
        // back in world, within a few sigma of some surface
        let far = apply_all(&pose, &pts)
            .iter()
            .filter(|p| {
                scene.surface_distance(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)) > 4.0 * cam.noise_sigma
            })
            .count();
        assert!(far * 100 < pts.len(), "{far} of {} points off-surface", pts.len());
    }

    #[test]
    fn fragment_is_in_first_view_frame() {
        let scene = Scene::room(4, &RoomSettings::default()).expect("room");
        let cam = small().noise_free();
        let poses = [
            camera_pose(Point3::new(1.5, 1.5, 1.4), 0.5, -0.2, 0.0),
            camera_pose(Point3::new(1.6, 1.5, 1.4), 0.6, -0.25, 0.0),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let frag = cam.scan_fragment(&scene, &poses, &mut rng).expect("fragment");
        assert!(frag.len() > cam.width * cam.height);
        let worst = apply_all(&poses[0], &frag)
            .iter()
            .map(|p| scene.surface_distance(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "worst {worst}");
        assert!(cam.scan_fragment(&scene, &[], &mut rng).is_err());
    }

    #[test]
    fn bad_camera_is_rejected() {
        let s = Scene::new();
        let pose = Isometry3::identity();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let bad = [
            DepthCamera { width: 0, ..small() },
            DepthCamera { height: 0, ..small() },
            DepthCamera { fov_x_deg: 180.0, ..small() },
            DepthCamera { max_range: f64::INFINITY, ..small() },
            DepthCamera { dropout: 1.0, ..small() },
            DepthCamera { noise_sigma: -1.0, ..small() },
        ];
        for cam in bad {
            assert!(matches!(cam.scan(&s, &pose, &mut rng), Err(SynthError::InvalidSettings(_))), "{cam:?}");
        }
        let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
        assert!(small().scan(&s, &nan, &mut rng).is_err());
    }
}
