//! Registration pairs: two fused fragments of one room with known motion and overlap.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::camera::DepthCamera;
use super::overlap::overlap_ratio;
use super::pose::camera_pose;
use super::room::RoomSettings;
use super::scene::Scene;
use super::{Result, SynthError, check_range, uniform};

/// Fragments with fewer points than this are rejected as degenerate views.
const MIN_POINTS: usize = 100;
/// Attempts at finding a free viewpoint / a non-empty source fragment.
const VIEWPOINT_TRIES: usize = 200;
/// Free space required around a camera centre (metres).
const CLEARANCE: f64 = 0.25;

/// Settings of [`make_pair`].
#[derive(Clone, Debug, PartialEq)]
pub struct PairSettings {
    /// Accepted overlap ratio range `(min, max)` of src onto tgt.
    pub overlap_range: (f64, f64),
    /// Radius (metres) for counting a src point as overlapping.
    pub overlap_radius: f64,
    /// Room generator settings.
    pub room: RoomSettings,
    /// Depth sensor model.
    pub camera: DepthCamera,
    /// Views fused into each fragment (3DMatch fuses ~50 frames; 3-5 is plenty here).
    pub views_per_fragment: usize,
    /// Camera travel between consecutive views of a fragment (metres).
    pub view_step: f64,
    /// Maximal heading/tilt change between consecutive views of a fragment (degrees).
    pub view_turn_deg: f64,
    /// Maximal heading change from the src to the tgt fragment (degrees).
    pub max_yaw_deg: f64,
    /// Maximal horizontal camera displacement from src to tgt (metres).
    pub max_translation: f64,
    /// Maximal extra pitch/roll of the tgt camera (degrees).
    pub max_tilt_deg: f64,
    /// Number of tgt poses tried before giving up with [`SynthError::OverlapUnreachable`].
    pub max_tries: usize,
}

impl Default for PairSettings {
    fn default() -> Self {
        Self {
            overlap_range: (0.3, 0.8),
            overlap_radius: 0.05,
            room: RoomSettings::default(),
            camera: DepthCamera::default(),
            views_per_fragment: 3,
            view_step: 0.08,
            view_turn_deg: 6.0,
            max_yaw_deg: 75.0,
            max_translation: 1.5,
            max_tilt_deg: 10.0,
            max_tries: 50,
        }
    }
}

impl PairSettings {
    /// Checks every field, including the nested room and camera settings.
    pub fn validate(&self) -> Result<()> {
        self.room.validate()?;
        self.camera.validate()?;
        check_range("overlap_range", self.overlap_range, 0.0, 1.0)?;
        let positive = |name: &str, v: f64, max: f64| check_range(name, (v, v), 0.0, max);
        positive("overlap_radius", self.overlap_radius, 10.0)?;
        positive("view_step", self.view_step, 5.0)?;
        positive("view_turn_deg", self.view_turn_deg, 90.0)?;
        positive("max_yaw_deg", self.max_yaw_deg, 180.0)?;
        positive("max_translation", self.max_translation, 100.0)?;
        positive("max_tilt_deg", self.max_tilt_deg, 45.0)?;
        let bad = |m: &str| Err(SynthError::InvalidSettings(m.into()));
        if self.overlap_radius <= 0.0 {
            return bad("overlap_radius must be > 0");
        }
        if !(1..=64).contains(&self.views_per_fragment) {
            return bad("views_per_fragment must be in 1..=64");
        }
        if self.max_tries == 0 {
            return bad("max_tries must be >= 1");
        }
        Ok(())
    }
}

/// Two fragments of one synthetic room, each in its own sensor frame.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticPair {
    /// Source fragment (frame of its first view).
    pub src: Vec<[f32; 3]>,
    /// Target fragment (frame of its first view).
    pub tgt: Vec<[f32; 3]>,
    /// Ground-truth motion: `tgt = gt * src`.
    pub gt: Isometry3<f64>,
    /// Fraction of src points within the overlap radius of tgt under `gt`.
    pub overlap: f64,
    /// Seed the pair was generated from.
    pub seed: u64,
    /// Sensor-to-world pose of the src reference view.
    pub src_pose: Isometry3<f64>,
    /// Sensor-to-world pose of the tgt reference view.
    pub tgt_pose: Isometry3<f64>,
}

/// A camera position with heading, pitch and roll (radians).
#[derive(Clone, Copy, Debug)]
pub(super) struct Viewpoint {
    pub(super) pos: Point3<f64>,
    pub(super) yaw: f64,
    pub(super) pitch: f64,
    pub(super) roll: f64,
}

impl Viewpoint {
    /// Sensor-to-world pose.
    pub(super) fn pose(&self) -> Isometry3<f64> {
        camera_pose(self.pos, self.yaw, self.pitch, self.roll)
    }
}

/// Whether a camera may stand at `p`: inside the room, off the floor and ceiling, away from objects.
pub(super) fn is_free(scene: &Scene, (lo, hi): (Point3<f64>, Point3<f64>), p: &Point3<f64>) -> bool {
    let inside = (0..3).all(|i| p[i] > lo[i] + CLEARANCE && p[i] < hi[i] - CLEARANCE);
    inside && p.z > lo.z + 0.5 && !scene.contains(p) && scene.surface_distance(p) >= CLEARANCE
}

/// Random free viewpoint looking roughly towards the room centre, slightly down.
pub(super) fn sample_viewpoint(
    scene: &Scene,
    bounds: (Point3<f64>, Point3<f64>),
    rng: &mut ChaCha8Rng,
) -> Result<Viewpoint> {
    let (lo, hi) = bounds;
    let mid = nalgebra::center(&lo, &hi);
    for _ in 0..VIEWPOINT_TRIES {
        let pos = Point3::new(uniform(rng, lo.x, hi.x), uniform(rng, lo.y, hi.y), lo.z + uniform(rng, 1.0, 1.8));
        let (yaw_c, jitter) = ((mid.y - pos.y).atan2(mid.x - pos.x), uniform(rng, -PI / 3.0, PI / 3.0));
        let (pitch, roll) = (uniform(rng, -35f64, -10.0).to_radians(), uniform(rng, -3f64, 3.0).to_radians());
        if is_free(scene, bounds, &pos) {
            return Ok(Viewpoint { pos, yaw: yaw_c + jitter, pitch, roll });
        }
    }
    Err(SynthError::NoViewpoint(VIEWPOINT_TRIES))
}

/// Poses of the views fused into one fragment: a short random walk from `start`.
fn fragment_poses(
    scene: &Scene,
    bounds: (Point3<f64>, Point3<f64>),
    start: Viewpoint,
    s: &PairSettings,
    rng: &mut ChaCha8Rng,
) -> Vec<Isometry3<f64>> {
    let turn = s.view_turn_deg.to_radians();
    let heading = uniform(rng, -PI, PI);
    let mut vp = start;
    let mut poses = vec![vp.pose()];
    for _ in 1..s.views_per_fragment {
        // step along a wobbly heading, turn a little; stay put if blocked
        let dir = heading + uniform(rng, -0.5, 0.5);
        let next = Point3::new(
            vp.pos.x + s.view_step * dir.cos(),
            vp.pos.y + s.view_step * dir.sin(),
            vp.pos.z + uniform(rng, -0.02, 0.02),
        );
        if is_free(scene, bounds, &next) {
            vp.pos = next;
        }
        vp.yaw += uniform(rng, -turn, turn);
        vp.pitch = (vp.pitch + uniform(rng, -turn, turn) / 2.0).clamp(-1.2, 0.3);
        poses.push(vp.pose());
    }
    poses
}

/// Target viewpoint: the source one moved and turned by a random strength.
fn perturb(src: &Viewpoint, s: &PairSettings, rng: &mut ChaCha8Rng) -> Viewpoint {
    let strength = rng.random::<f64>();
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let (dir, tilt) = (uniform(rng, -PI, PI), s.max_tilt_deg.to_radians());
    let dist = strength * s.max_translation;
    let pos = src.pos + nalgebra::Vector3::new(dist * dir.cos(), dist * dir.sin(), uniform(rng, -0.15, 0.15));
    Viewpoint {
        pos,
        yaw: src.yaw + sign * strength * s.max_yaw_deg.to_radians(),
        pitch: (src.pitch + uniform(rng, -tilt, tilt)).clamp(-1.2, 0.3),
        roll: uniform(rng, -tilt, tilt),
    }
}

/// Generates a deterministic registration pair from `seed`.
///
/// Builds a room, fuses `views_per_fragment` scans around a random viewpoint
/// into `src`, then tries up to `max_tries` nearby viewpoints for `tgt` until
/// the overlap lands in `overlap_range`.
///
/// ```
/// use cofinet_geometry::synth::{make_pair, overlap_ratio, DepthCamera, PairSettings};
///
/// let settings = PairSettings {
///     camera: DepthCamera { width: 64, height: 48, ..DepthCamera::default() },
///     ..PairSettings::default()
/// };
/// let pair = make_pair(7, &settings).unwrap();
/// assert!(pair.overlap >= 0.3 && pair.overlap <= 0.8);
/// // tgt = gt * src: the overlap can be recomputed from the clouds
/// let ov = overlap_ratio(&pair.src, &pair.tgt, &pair.gt, 0.05).unwrap();
/// assert!((ov - pair.overlap).abs() < 1e-9);
/// // impossible targets are reported, not panicked on
/// let strict = PairSettings { overlap_range: (0.999, 1.0), max_tries: 2, ..settings };
/// assert!(make_pair(7, &strict).is_err());
/// ```
pub fn make_pair(seed: u64, settings: &PairSettings) -> Result<SyntheticPair> {
    settings.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scene = Scene::room(rng.random(), &settings.room)?;
    let bounds = scene.bounds().ok_or(SynthError::NoViewpoint(0))?;
    let cam = &settings.camera;
    // source fragment from a viewpoint that sees enough
    let mut found = None;
    for _ in 0..VIEWPOINT_TRIES {
        let vp = sample_viewpoint(&scene, bounds, &mut rng)?;
        let poses = fragment_poses(&scene, bounds, vp, settings, &mut rng);
        let src = cam.scan_fragment(&scene, &poses, &mut rng)?;
        if src.len() >= MIN_POINTS {
            found = Some((vp, poses[0], src));
            break;
        }
    }
    let (src_vp, src_pose, src) = found.ok_or(SynthError::EmptyScan(0))?;
    // target fragments from perturbed viewpoints until the overlap fits
    let (min, max) = settings.overlap_range;
    let mut best = (f64::INFINITY, f64::NAN);
    for _ in 0..settings.max_tries {
        let vp = perturb(&src_vp, settings, &mut rng);
        if !is_free(&scene, bounds, &vp.pos) {
            continue;
        }
        let poses = fragment_poses(&scene, bounds, vp, settings, &mut rng);
        let tgt = cam.scan_fragment(&scene, &poses, &mut rng)?;
        let gt = poses[0].inverse() * src_pose;
        let overlap = overlap_ratio(&src, &tgt, &gt, settings.overlap_radius)?;
        if (min..=max).contains(&overlap) && tgt.len() >= MIN_POINTS {
            return Ok(SyntheticPair { src, tgt, gt, overlap, seed, src_pose, tgt_pose: poses[0] });
        }
        let miss = (min - overlap).max(overlap - max);
        if miss < best.0 {
            best = (miss, overlap);
        }
    }
    Err(SynthError::OverlapUnreachable { min, max, tries: settings.max_tries, best: best.1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::apply_all;
    use nalgebra::Matrix4;

    /// Fast settings: small sensor, two views per fragment.
    fn quick() -> PairSettings {
        let camera = DepthCamera { width: 48, height: 36, ..DepthCamera::default() };
        PairSettings { camera, views_per_fragment: 2, ..PairSettings::default() }
    }

    #[test]
    fn pairs_are_deterministic() {
        let s = quick();
        let (a, b, c) = (make_pair(11, &s), make_pair(11, &s), make_pair(12, &s));
        let (a, b, c) = (a.expect("pair"), b.expect("pair"), c.expect("pair"));
        assert_eq!(a, b);
        assert_ne!(a.src, c.src);
        assert_ne!(a.gt, c.gt);
        assert_eq!(a.seed, 11);
    }

    #[test]
    fn overlap_is_in_range_and_gt_is_nontrivial() {
        let s = quick();
        for seed in 0..4 {
            let p = make_pair(seed, &s).expect("pair");
            assert!((0.3..=0.8).contains(&p.overlap), "seed {seed}: {}", p.overlap);
            let again = overlap_ratio(&p.src, &p.tgt, &p.gt, 0.05).expect("overlap");
            assert!((again - p.overlap).abs() < 1e-12);
            assert!((p.gt.to_homogeneous() - Matrix4::identity()).norm() > 0.05, "gt is identity");
            assert!(((p.tgt_pose * p.gt).to_homogeneous() - p.src_pose.to_homogeneous()).norm() < 1e-9);
        }
    }

    #[test]
    fn gt_maps_src_onto_tgt_surfaces() {
        let mut s = quick();
        s.camera = s.camera.noise_free();
        let p = make_pair(5, &s).expect("pair");
        let moved = apply_all(&p.gt, &p.src);
        // kd-tree check: tight radius still finds most of the overlap, a 0.3 m error destroys it
        let tight = overlap_ratio(&p.src, &p.tgt, &p.gt, 0.03).expect("overlap");
        let mut off = p.gt;
        off.translation.x += 0.3;
        let wrong = overlap_ratio(&p.src, &p.tgt, &off, 0.03).expect("overlap");
        assert!(tight > 0.2 && wrong < tight / 2.0, "tight {tight}, wrong {wrong}");
        // moved src points, seen from the tgt camera, are on the scene surfaces
        let scene = Scene::room(ChaCha8Rng::seed_from_u64(5).random(), &s.room).expect("room");
        let world = apply_all(&p.tgt_pose, &moved);
        let worst = world
            .iter()
            .map(|q| scene.surface_distance(&Point3::new(q[0] as f64, q[1] as f64, q[2] as f64)))
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "worst surface distance {worst}");
    }

    #[test]
    fn impossible_settings_are_errors() {
        let strict = PairSettings { overlap_range: (0.99, 1.0), max_tries: 3, ..quick() };
        assert!(matches!(make_pair(1, &strict), Err(SynthError::OverlapUnreachable { tries: 3, .. })));
        let bad = [
            PairSettings { camera: DepthCamera { width: 0, height: 0, ..DepthCamera::default() }, ..quick() },
            PairSettings { overlap_range: (0.8, 0.3), ..quick() },
            PairSettings { overlap_range: (0.3, 1.5), ..quick() },
            PairSettings { views_per_fragment: 0, ..quick() },
            PairSettings { max_tries: 0, ..quick() },
            PairSettings { overlap_radius: 0.0, ..quick() },
            PairSettings { max_yaw_deg: f64::NAN, ..quick() },
        ];
        for s in bad {
            assert!(matches!(make_pair(1, &s), Err(SynthError::InvalidSettings(_))), "{s:?}");
        }
    }
}
