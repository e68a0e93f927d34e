//! A scan sequence with ground truth: the simulated depth camera walking through a procedural room, one scan
//! per frame in its own sensor frame, and the pose of every frame in the frame of the first (what odometry
//! estimates).

use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::camera::DepthCamera;
use super::pair::{is_free, sample_viewpoint};
use super::room::RoomSettings;
use super::scene::Scene;
use super::{Result, SynthError, uniform};

/// Settings of [`make_sequence`].
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceSettings {
    /// Frames to generate.
    pub frames: usize,
    /// Camera travel per frame, metres.
    pub step: f64,
    /// Largest heading change per frame, degrees.
    pub turn_deg: f64,
    /// Room generator settings.
    pub room: RoomSettings,
    /// Depth sensor model.
    pub camera: DepthCamera,
}

impl Default for SequenceSettings {
    fn default() -> Self {
        Self { frames: 20, step: 0.12, turn_deg: 6.0, room: RoomSettings::default(), camera: DepthCamera::default() }
    }
}

/// Frames of one walk and their true poses.
#[derive(Clone, Debug, PartialEq)]
pub struct Sequence {
    /// The scans, each in its own sensor frame (metres).
    pub frames: Vec<Vec<[f32; 3]>>,
    /// Pose of each frame in the frame of frame 0 (`P_0 = I`): maps frame i's points into frame 0.
    pub poses: Vec<Isometry3<f64>>,
}

/// Fewest points a frame must have.
const MIN_POINTS: usize = 500;

/// Generates a deterministic sequence from `seed`: a random free start, then steps of `step` metres along
/// a heading that drifts by up to `turn_deg` a frame and turns away from walls and furniture.
pub fn make_sequence(seed: u64, settings: &SequenceSettings) -> Result<Sequence> {
    settings.room.validate()?;
    settings.camera.validate()?;
    if !(2..=10_000).contains(&settings.frames) || !(0.0..=2.0).contains(&settings.step) {
        return Err(SynthError::InvalidSettings("frames must be in 2..=10000 and step in 0..=2 m".into()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scene = Scene::room(rand::RngExt::random(&mut rng), &settings.room)?;
    let bounds = scene.bounds().ok_or(SynthError::NoViewpoint(0))?;
    let mut vp = sample_viewpoint(&scene, bounds, &mut rng)?;
    let turn = settings.turn_deg.to_radians();
    let mut frames = Vec::with_capacity(settings.frames);
    let mut world = Vec::with_capacity(settings.frames);
    while frames.len() < settings.frames {
        let pose = vp.pose();
        let scan = settings.camera.scan(&scene, &pose, &mut rng)?;
        if scan.len() < MIN_POINTS {
            return Err(SynthError::EmptyScan(frames.len()));
        }
        frames.push(scan);
        world.push(pose);
        // Step along the heading; where that is blocked, turn on the spot.
        vp.yaw += uniform(&mut rng, -turn, turn);
        let next = Point3::new(
            vp.pos.x + settings.step * vp.yaw.cos(),
            vp.pos.y + settings.step * vp.yaw.sin(),
            vp.pos.z + uniform(&mut rng, -0.01, 0.01),
        );
        if is_free(&scene, bounds, &next) {
            vp.pos = next;
        } else {
            vp.yaw += 3.0 * turn;
        }
    }
    let first = world[0].inverse();
    let mut poses: Vec<Isometry3<f64>> = world.iter().map(|w| first * w).collect();
    poses[0] = Isometry3::identity(); // exactly, not up to rounding
    Ok(Sequence { frames, poses })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::overlap_ratio;

    fn quick() -> SequenceSettings {
        let camera = DepthCamera { width: 48, height: 36, ..DepthCamera::default() }.noise_free();
        SequenceSettings { frames: 5, camera, ..SequenceSettings::default() }
    }

    #[test]
    fn sequences_are_deterministic_and_start_at_the_identity() {
        let (a, b) = (make_sequence(3, &quick()).expect("sequence"), make_sequence(3, &quick()).expect("sequence"));
        assert_eq!(a, b);
        assert_eq!(a.frames.len(), 5);
        assert_eq!(a.poses[0], Isometry3::identity());
        assert_ne!(a.poses[4], Isometry3::identity());
    }

    /// The true relative pose of consecutive frames maps one onto the other: they overlap strongly under
    /// it, and less when the motion is left out.
    #[test]
    fn consecutive_frames_overlap_under_the_true_motion() {
        let s = make_sequence(4, &quick()).expect("sequence");
        for i in 1..s.frames.len() {
            let motion = s.poses[i - 1].inverse() * s.poses[i]; // frame i -> frame i - 1
            let ov = overlap_ratio(&s.frames[i], &s.frames[i - 1], &motion, 0.05).expect("overlap");
            assert!(ov > 0.5, "frames {} -> {}: overlap {ov}", i, i - 1);
            let still = overlap_ratio(&s.frames[i], &s.frames[i - 1], &Isometry3::identity(), 0.01).expect("overlap");
            assert!(still < ov, "frames {} -> {}: the motion adds nothing ({still} vs {ov})", i, i - 1);
        }
    }
}
