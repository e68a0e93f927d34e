//! `cofinet-client odometry` on real LiDAR scans where tracking must give way to the service: 22 consecutive
//! KITTI raw scans (`tests/data/kitti-raw-sequence`, its README says whence). With scans dropped (a jump of
//! about 5 m) and with the scans turned by 90 degrees from one on, the step at the event is lost by the
//! tracker and registered by the service from no prior, the next step is tracked again, and every pose
//! agrees with the undisturbed run's.

use cofinet_tests::Env;
use nalgebra::{Isometry3, Vector3};
use std::path::PathBuf;

/// Runs `odometry` on the scans listed in a file; returns the poses and each scan's action.
fn odometry(env: &Env, name: &str, scans: &[PathBuf]) -> (Vec<Isometry3<f64>>, Vec<String>) {
    let list = env.dir.join(format!("{name}.txt"));
    let text: String = scans.iter().map(|p| format!("{}\n", p.display())).collect();
    std::fs::write(&list, text).expect("list");
    let out = env.dir.join(format!("{name}.poses"));
    let flags = ["odometry", "--preset", "outdoor_kitti", "--json", "--quiet", "--out"];
    env.client_json(flags.iter().map(std::ffi::OsStr::new).chain([out.as_os_str(), list.as_os_str()]));
    let poses = cofinet_io::read_kitti_poses(&out)
        .expect("poses")
        .iter()
        .map(cofinet_geometry::cloud::se3::from_matrix)
        .collect();
    let csv = std::fs::read_to_string(env.dir.join(format!("{name}.poses.steps.csv"))).expect("steps");
    let actions = csv.lines().skip(1).map(|l| l.split(',').nth(2).expect("action").to_owned()).collect();
    (poses, actions)
}

/// Translation (m) and rotation (deg) between two poses.
fn gap(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.translation.vector.norm(), d.rotation.angle().to_degrees())
}

fn assert_near(what: &str, a: &Isometry3<f64>, b: &Isometry3<f64>) {
    let (t, r) = gap(a, b);
    eprintln!("{what}: {:.0} mm, {r:.2} deg", t * 1e3);
    assert!(t < 0.1 && r < 0.5, "{what}: {t:.3} m, {r:.2} deg from the undisturbed run");
}

#[test]
fn dropped_scans_and_a_turned_sensor_are_registered_by_the_service_and_tracking_resumes() {
    let env = Env::new("odometry-recovery");
    let _service = env.start_service(&["--engine", "model"]);
    let scans = cofinet_tests::kitti_sequence();
    let (reference, actions) = odometry(&env, "reference", &scans);
    assert!(actions[1..].iter().all(|a| a == "tracked"), "the undisturbed sequence is tracked throughout: {actions:?}");

    // Scans 8 to 13 dropped: scan 14 follows scan 7.
    let kept: Vec<usize> = (0..8).chain(14..22).collect();
    let dropped: Vec<PathBuf> = kept.iter().map(|&i| scans[i].clone()).collect();
    let (poses, actions) = odometry(&env, "dropped", &dropped);
    let (jump, _) = gap(&reference[7], &reference[14]);
    assert!(jump > 4.0, "a jump of {jump:.1} m");
    assert_eq!(actions[8], "registered", "the jump is lost by the tracker and registered: {actions:?}");
    assert_eq!(actions[9], "tracked", "tracking resumes the step after: {actions:?}");
    for (k, &i) in kept.iter().enumerate() {
        assert_near(&format!("dropped, scan {i}"), &poses[k], &reference[i]);
    }

    // From scan 12 on, the scans turned by 90 degrees about the sensor's vertical: their true poses are
    // the reference's turned back.
    let turn = Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_2);
    let dir = env.dir.join("turned");
    std::fs::create_dir_all(&dir).expect("dir");
    let turned: Vec<PathBuf> = scans
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if i < 12 {
                return p.clone();
            }
            let points = cofinet_io::read_points(p).expect("scan");
            let out = dir.join(format!("{i:02}.pcd"));
            let moved = cofinet_geometry::cloud::se3::apply_all(&turn, &points);
            cofinet_io::write_pcd(&out, &moved, cofinet_io::PcdEncoding::Binary).expect("write");
            out
        })
        .collect();
    let (poses, actions) = odometry(&env, "turned", &turned);
    assert_eq!(actions[12], "registered", "the turn is lost by the tracker and registered: {actions:?}");
    assert_eq!(actions[13], "tracked", "tracking resumes the step after: {actions:?}");
    for i in 0..22 {
        let truth = if i < 12 { reference[i] } else { reference[i] * turn.inverse() };
        assert_near(&format!("turned, scan {i}"), &poses[i], &truth);
    }
}
