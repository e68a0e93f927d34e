//! `cofinet-client odometry --register-every-scan` through the model service on a generated depth-camera
//! sequence with ground truth: the trajectory file has one KITTI pose per scan, every scan is registered by
//! the service, and the ATE stays bounded. (Tracking is checked on real LiDAR scans, `odometry_kitti.rs`.)

use cofinet_geometry::synth::{SequenceSettings, make_sequence};
use cofinet_tests::Env;

#[test]
fn odometry_on_a_generated_sequence_writes_kitti_poses_with_a_bounded_ate() {
    let env = Env::new("odometry");
    let frames = 6;
    let seq = make_sequence(5, &SequenceSettings { frames, ..SequenceSettings::default() }).expect("sequence");
    let dir = env.dir.join("sequence");
    std::fs::create_dir_all(&dir).expect("dir");
    // Names that sort wrongly as text (frame_9 after frame_10) check the natural order.
    for (i, f) in seq.frames.iter().enumerate() {
        cofinet_io::write_ply(dir.join(format!("frame_{i}.ply")), f, cofinet_io::PlyFormat::BinaryLittleEndian)
            .expect("write frame");
    }
    let gt = env.dir.join("poses_gt.txt");
    let poses: Vec<_> = seq.poses.iter().map(|p| p.to_homogeneous()).collect();
    cofinet_io::write_kitti_poses(&gt, &poses).expect("write gt");
    let _service = env.start_service(&["--engine", "model"]);
    let out = env.dir.join("poses.txt");
    let flags = ["odometry", "--register-every-scan", "--json", "--quiet", "--out"];
    let gt_flag = ["--gt".as_ref(), gt.as_os_str(), dir.as_os_str()];
    let v = env.client_json(flags.iter().map(std::ffi::OsStr::new).chain([out.as_os_str()]).chain(gt_flag));
    eprintln!("odometry: {v:#}");
    assert_eq!(v["scans"], frames);
    assert_eq!(v["registered"], frames - 1, "every scan after the first registered by the service");
    let poses = cofinet_io::read_kitti_poses(&out).expect("the pose file reads back");
    assert_eq!(poses.len(), frames);
    assert_eq!(poses[0], nalgebra::Matrix4::identity());
    let csv = std::fs::read_to_string(env.dir.join("poses.txt.steps.csv")).expect("steps file");
    assert_eq!(csv.lines().count(), frames + 1, "a header and one line per scan: {csv}");
    let ate = v["ate_m"].as_f64().expect("ATE");
    assert!(ate < 0.05, "ATE {ate} m over a {:.2} m walk", 0.12 * (frames - 1) as f64);
}
