//! Bad input is answered with the right status, and the service keeps serving.

use cofinet_ipc_client::{ClientError, RegisterOptions, StatusCode};
use cofinet_protocol::RequestHeader;
use cofinet_tests::{Env, cloud};
use std::time::Duration;

fn flat(src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Vec<f32> {
    src.iter().chain(tgt).flatten().copied().collect()
}

#[test]
fn every_bad_request_gets_its_status_and_the_service_keeps_serving() {
    let env = Env::new("badinput");
    let service = env.start_service(&["--max-points", "1000"]);
    let mut client = env.client(Duration::from_secs(5)).expect("connect");
    let good = cloud(50, 0.0);
    let opts = RegisterOptions::default();

    let mut nan = good.clone();
    nan[7][1] = f32::NAN;
    let mut inf = good.clone();
    inf[3][2] = f32::INFINITY;
    let identical = vec![[1.0, 2.0, 3.0]; 20];
    let big = cloud(1001, 0.0);
    let cases: Vec<(&str, Vec<[f32; 3]>, StatusCode, &str)> = vec![
        ("NaN", nan, StatusCode::InvalidInput, "non-finite"),
        ("inf", inf, StatusCode::InvalidInput, "non-finite"),
        ("empty", vec![], StatusCode::InvalidInput, "empty"),
        ("two points", good[..2].to_vec(), StatusCode::InvalidInput, "at least 3"),
        ("identical", identical, StatusCode::InvalidInput, "identical"),
        ("too many", big, StatusCode::TooLarge, "at most 1000"),
    ];
    // Non-finite points are refused when the request keeps invalid points (by default they are dropped).
    let keep = RegisterOptions { drop_invalid: false, ..RegisterOptions::default() };
    for (what, src, code, needle) in cases {
        let opts = if needle == "non-finite" { &keep } else { &opts };
        match client.register(&src, &good, opts) {
            Err(ClientError::Rejected { code: got, message, .. }) => {
                assert_eq!(got, code, "{what}: {message}");
                assert!(message.contains(needle), "{what}: {message:?} lacks {needle:?}");
            }
            other => panic!("{what}: expected {code:?}, got {other:?}"),
        }
    }

    // Counts that do not match the payload, and another protocol version, need the raw path.
    let payload = flat(&good, &good);
    let mismatched = RequestHeader::new(1, 50, 49);
    let err = client.register_raw(mismatched, &payload).expect_err("count mismatch");
    assert_eq!(err.status(), Some(StatusCode::InvalidInput), "{err}");
    assert!(err.to_string().contains("payload has 300"), "{err}");
    let old = RequestHeader { version: 0, ..RequestHeader::new(2, 50, 50) };
    let err = client.register_raw(old, &payload).expect_err("version");
    assert_eq!(err.status(), Some(StatusCode::VersionMismatch), "{err}");
    // A payload longer than the service accepts is refused on its length alone, whatever the counts say.
    let long = vec![0.5f32; 2 * 1000 * 3 + 3];
    let err = client.register_raw(RequestHeader::new(3, 50, 50), &long).expect_err("too long");
    assert_eq!(err.status(), Some(StatusCode::TooLarge), "{err}");
    assert!(err.to_string().contains("at most 6000"), "{err}");

    // Still serving, and counting; by default a NaN point is dropped and counted, not refused.
    let ok = client.register(&good, &cloud(50, 1.0), &opts).unwrap_or_else(|e| panic!("{e}\n{}", service.log()));
    assert!((ok.transform[0][3] - 1.0).abs() < 1e-6, "{:?}", ok.transform);
    let mut holes = good.clone();
    holes[4] = [f32::NAN; 3];
    holes[9][0] = f32::INFINITY;
    let dropped = client.register(&holes, &cloud(50, 1.0), &opts).unwrap_or_else(|e| panic!("{e}\n{}", service.log()));
    assert_eq!(dropped.dropped, [2, 0], "{dropped:?}");
    assert!((dropped.transform[0][3] - 1.0).abs() < 0.1, "the centroid of the finite points: {:?}", dropped.transform);
    let status = client.status().expect("status");
    assert!(status.ready);
    assert_eq!(status.requests_ok, 2);
    assert_eq!(status.requests_failed, 9);
    assert!(service.log().contains("rejected"), "logs name the rejection");
}

/// A `register_with` fill that writes too few points sends nothing; the next complete one is answered.
#[test]
fn register_with_sends_only_complete_requests() {
    let env = Env::new("writer");
    let _service = env.start_service(&[]);
    let mut client = env.client(Duration::from_secs(5)).expect("connect");
    let (src, tgt) = (cloud(30, 0.0), cloud(30, 0.25));
    let opts = RegisterOptions::default();
    let short = client.register_with(30, 30, &opts, |w| {
        w.extend_from_slice(&src);
    });
    assert!(matches!(&short, Err(ClientError::Input(m)) if m.contains("wrote 30 points")), "{short:?}");
    let r = client
        .register_with(30, 30, &opts, |w| {
            w.extend_from_slice(&src);
            for p in &tgt {
                assert!(w.push(*p));
            }
            assert!(!w.push([0.0; 3]), "no room past n_src + n_tgt");
        })
        .expect("complete request");
    assert!((r.transform[0][3] - 0.25).abs() < 1e-6, "{:?}", r.transform);
    let s = client.status().expect("status");
    assert_eq!((s.requests_ok, s.requests_failed), (1, 0), "the short fill never reached the service");
}
