//! The service in its own process, 4 client processes registering concurrently: each result equals the
//! in-process engine's result for the same input.

use cofinet_daemon::engine::{EchoEngine, Engine, RegisterInput};
use cofinet_tests::{Env, pair};
use std::time::Duration;

#[test]
fn four_client_processes_get_the_in_process_result() {
    let env = Env::new("concurrent");
    let _service = env.start_service(&["--engine", "echo"]);
    let seeds = [1u64, 2, 3, 4];
    let clients = env.demo_clients(&seeds, 20);
    // Compute the in-process reference while the clients run.
    let expected: Vec<[[f64; 4]; 4]> = seeds
        .iter()
        .map(|&s| {
            let p = pair(s);
            let input = RegisterInput {
                job_id: 0,
                request_id: 0,
                src: &p.src,
                tgt: &p.tgt,
                options: Default::default(),
                prepared: None,
            };
            EchoEngine::new().register(&input).expect("echo").output.header.transform_rows()
        })
        .collect();
    for (mut proc, (seed, want)) in clients.into_iter().zip(seeds.iter().zip(expected)) {
        assert!(proc.wait_exit(Duration::from_secs(30)).is_some(), "client {seed} hangs");
        let out = proc.output();
        let v: serde_json::Value = serde_json::from_str(&out.0).unwrap_or_else(|e| panic!("seed {seed}: {e}: {out:?}"));
        let got: [[f64; 4]; 4] = serde_json::from_value(v["transform"].clone()).expect("4x4 transform");
        assert_eq!(got, want, "seed {seed}");
        assert_eq!(v["service"]["engine"], "echo");
        assert_eq!(v["service"]["spawned"], false);
        assert!(v["timings_us"]["total"].is_u64());
    }
}

/// The zero-copy path gives the same answer as the copying one.
#[test]
fn zero_copy_paths_match_the_copying_path() {
    let env = Env::new("zerocopy");
    let _service = env.start_service(&[]);
    let p = pair(5);
    let mut client = env.client(Duration::from_secs(10)).expect("connect");
    let opts = Default::default();
    let copied = client.register(&p.src, &p.tgt, &opts).expect("register");
    let in_place = client
        .register_in_place(p.src.len(), p.tgt.len(), &opts, |s, t| {
            s.copy_from_slice(&p.src);
            t.copy_from_slice(&p.tgt);
        })
        .expect("register_in_place");
    let flat: Vec<f32> = p.src.iter().chain(&p.tgt).flatten().copied().collect();
    let from_fn = client.register_from_fn(p.src.len(), p.tgt.len(), &opts, |i| flat[i]).expect("register_from_fn");
    assert_eq!(copied.transform, in_place.transform);
    assert_eq!(copied.transform, from_fn.transform);
    assert!(copied.request_id != in_place.request_id);
}
