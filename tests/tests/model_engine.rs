//! The real network behind the service: 4 client processes register concurrently through the model engine
//! (the shipped weights), and each result equals the in-process `Registrar` result for the same input;
//! also when the processes use the same request ids at the same time.

use burn::prelude::Device;
use cofinet_daemon::engine::{EMBEDDED_NAME, EMBEDDED_WEIGHTS, SHIPPED_PRESET, SHIPPED_WEIGHTS};
use cofinet_registrar::{Registrar, RegistrarSettings};
use cofinet_tests::{Env, pair};
use std::time::Duration;

/// The shipped weights as a file in the repository.
fn shipped_weights() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(SHIPPED_WEIGHTS)
}

/// The service binary copied into a directory of its own, started without `--weights`: it runs on the
/// weights compiled into it, and four client processes get what the library computes with those weights.
#[test]
fn four_client_processes_match_the_in_process_registrar() {
    let env = Env::new("model");
    let alone = env.dir.join("installed");
    std::fs::create_dir_all(&alone).expect("dir");
    let copy = alone.join("t-service");
    std::fs::copy(cofinet_tests::bin("t-service"), &copy).expect("copy the service binary");
    let _service = env.start_service_at(&copy, &["--engine", "model"]);
    let status = env.client(Duration::from_secs(5)).and_then(|mut c| c.status()).expect("status");
    assert!(status.weights.contains(EMBEDDED_NAME), "{}", status.weights);
    let seeds = [11u64, 12, 13, 14];
    let clients = env.demo_clients(&seeds, 60);
    // The same pairs through the library, in this process.
    let settings = RegistrarSettings::preset(SHIPPED_PRESET);
    let registrar = Registrar::from_safetensors_bytes(settings, EMBEDDED_WEIGHTS, EMBEDDED_NAME, &Device::flex())
        .expect("the embedded weights load");
    for (mut proc, seed) in clients.into_iter().zip(seeds) {
        let p = pair(seed);
        let want = registrar.register(&p.src, &p.tgt).expect("in-process registration");
        let want_m = want.transform.to_homogeneous();
        assert!(proc.wait_exit(Duration::from_secs(90)).is_some(), "client {seed} hangs");
        let out = proc.output();
        let v: serde_json::Value = serde_json::from_str(&out.0).unwrap_or_else(|e| panic!("seed {seed}: {e}: {out:?}"));
        let got: [[f64; 4]; 4] = serde_json::from_value(v["transform"].clone()).expect("4x4 transform");
        // Equal up to float rounding: the service runs its pyramid, network and RANSAC threads concurrently on
        // one rayon pool, which can reorder floating-point reductions by an ulp; every discrete result (the
        // correspondences, the RANSAC inliers) is the same.
        let worst = (0..4)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| (got[i][j] - want_m[(i, j)]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "seed {seed}: service and library disagree by {worst}: {got:?} vs {}", want.transform);
        assert_eq!(v["service"]["engine"], "model");
        // The answer's inliers: the correspondences that agree with the returned pose, as the library counts
        // them; its overlap the verified overlap.
        assert_eq!(v["inliers"].as_u64(), Some(want.support.inliers as u64), "seed {seed}: inliers");
        let overlap = v["overlap"].as_f64().unwrap_or(f64::NAN);
        assert!((overlap - want.support.overlap).abs() < 1e-6, "seed {seed}: overlap {overlap}");
        assert!(v["timings_us"]["encoder"].as_u64().is_some_and(|t| t > 0), "{v}");
        // The pose-graph edge: the 6x6 information matrix (translation block: the overlapping points).
        let info: [[f64; 6]; 6] = serde_json::from_value(v["information"].clone()).expect("6x6 information matrix");
        let want_info = want.information;
        assert!(
            (0..36).all(|k| (info[k / 6][k % 6] - want_info[(k / 6, k % 6)]).abs()
                <= 1e-6 * (1.0 + want_info[(k / 6, k % 6)].abs())),
            "seed {seed}: {info:?}"
        );
        assert!(info[3][3] > 0.0, "seed {seed}: no overlap counted");
        assert_eq!((v["dropped"]["src"].as_u64(), v["dropped"]["tgt"].as_u64()), (Some(0), Some(0)));
    }
}

/// Four processes send their own clouds under the same request ids (1 and 2) at the same time: every answer
/// carries the pose of the clouds of its own request, never another process's.
#[test]
fn the_same_request_ids_from_several_processes_get_their_own_poses() {
    let weights = shipped_weights();
    let env = Env::new("sameid");
    let _service = env.start_service(&[
        "--engine",
        "model",
        "--weights",
        &weights.to_string_lossy(),
        "--preset",
        SHIPPED_PRESET.name(),
    ]);
    let seeds = [21u64, 22, 23, 24];
    let procs: Vec<_> = seeds
        .iter()
        .map(|s| {
            let child = env
                .command("t-raw-client")
                .args([s.to_string(), "2".into()])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("start t-raw-client");
            cofinet_tests::Proc::new(child)
        })
        .collect();
    let settings = RegistrarSettings::preset(SHIPPED_PRESET);
    let registrar = Registrar::new(settings, &weights, &Device::flex()).expect("weights load");
    for (mut proc, seed) in procs.into_iter().zip(seeds) {
        let p = pair(seed);
        let want = registrar.register(&p.src, &p.tgt).expect("in-process registration").transform.to_homogeneous();
        assert!(proc.wait_exit(Duration::from_secs(300)).is_some(), "client {seed} hangs");
        let (stdout, stderr) = proc.output();
        let lines: Vec<serde_json::Value> =
            stdout.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect();
        assert_eq!(lines.len(), 2, "seed {seed}: {stdout} {stderr}");
        for (v, id) in lines.iter().zip([1u64, 2]) {
            assert_eq!(v["request_id"].as_u64(), Some(id));
            let got: [[f64; 4]; 4] = serde_json::from_value(v["transform"].clone()).expect("4x4 transform");
            let worst = (0..4)
                .flat_map(|i| (0..4).map(move |j| (i, j)))
                .map(|(i, j)| (got[i][j] - want[(i, j)]).abs())
                .fold(0.0, f64::max);
            assert!(
                worst < 1e-9,
                "seed {seed}, request {id}: the answer is not the pose of its own clouds (off by {worst})"
            );
        }
    }
}
