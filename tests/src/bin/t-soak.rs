//! A soak producer: `t-soak SEED COUNT MAX_POINTS [model]` sends COUNT requests of random sizes, about one in
//! five malformed (counts that disagree with the payload, a NaN with KEEP_INVALID, an empty cloud, more
//! points than MAX_POINTS, another protocol version), and checks every answer: a well-formed request gets
//! Ok with the pose of its own clouds (the echo engine's centroid translation; with `model`, a finite rigid
//! transform), a malformed one its typed status. Prints one JSON summary line; exits non-zero on any
//! mismatch. The namespace comes from `COFINET_SERVICE_PREFIX` and `COFINET_IOX2_PREFIX`.

use cofinet_ipc_client::{Client, ClientOptions, StatusCode};
use cofinet_protocol::{PROTOCOL_VERSION, RequestFlags, RequestHeader};
use rand::{RngExt, SeedableRng};
use std::process::ExitCode;
use std::time::Duration;

/// What a request is made to be, and the status it must get.
#[derive(Debug, Clone, Copy)]
enum Kind {
    Good,
    WrongCounts,
    NonFinite,
    Empty,
    TooMany,
    OldVersion,
}

impl Kind {
    fn expected(self) -> StatusCode {
        match self {
            Kind::Good => StatusCode::Ok,
            Kind::WrongCounts | Kind::NonFinite | Kind::Empty => StatusCode::InvalidInput,
            Kind::TooMany => StatusCode::TooLarge,
            Kind::OldVersion => StatusCode::VersionMismatch,
        }
    }
}

fn random_cloud(rng: &mut impl rand::Rng, n: usize, offset: [f32; 3]) -> Vec<[f32; 3]> {
    (0..n).map(|_| std::array::from_fn(|k| offset[k] + rng.random_range(-1.0f32..1.0) * (1.0 + k as f32))).collect()
}

fn centroid(c: &[[f32; 3]]) -> [f64; 3] {
    let mut s = [0.0f64; 3];
    for p in c {
        for k in 0..3 {
            s[k] += f64::from(p[k]);
        }
    }
    s.map(|v| v / c.len() as f64)
}

fn run(seed: u64, count: usize, max_points: usize, model: bool) -> Result<serde_json::Value, String> {
    let options = ClientOptions {
        prefix: std::env::var("COFINET_SERVICE_PREFIX").ok(),
        iox_prefix: std::env::var("COFINET_IOX2_PREFIX").ok(),
        timeout: Duration::from_secs(if model { 300 } else { 30 }),
        ..ClientOptions::default()
    };
    let mut client = Client::connect(options).map_err(|e| format!("connecting: {e}"))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut ok, mut refused, mut wrong) = (0usize, 0usize, Vec::new());
    for i in 0..count {
        let kind = match rng.random_range(0..25u32) {
            0 => Kind::WrongCounts,
            1 => Kind::NonFinite,
            2 => Kind::Empty,
            3 => Kind::TooMany,
            4 => Kind::OldVersion,
            _ => Kind::Good,
        };
        // The model gets a room scan thinned to 2,000-6,000 points and a shifted copy (a cloud too small for its
        // nodes would be refused, rightly); the echo engine random boxes of 3..=MAX_POINTS points.
        let scan = model && matches!(kind, Kind::Good | Kind::WrongCounts | Kind::NonFinite);
        let (n_src, n_tgt) = match kind {
            Kind::TooMany => (max_points + 1, 3),
            Kind::Empty => (0, rng.random_range(3..100)),
            _ if scan => (rng.random_range(2000..=6000.min(max_points)), 0),
            _ => (rng.random_range(3..=max_points), rng.random_range(3..=max_points)),
        };
        let shift = [rng.random_range(-5.0f32..5.0), rng.random_range(-5.0f32..5.0), rng.random_range(-5.0f32..5.0)];
        let (src, tgt): (Vec<[f32; 3]>, Vec<[f32; 3]>) = if scan {
            let room = cofinet_tests::pair(seed * 1000 + i as u64).src;
            let src: Vec<[f32; 3]> = room.iter().step_by((room.len() / n_src).max(1)).take(n_src).copied().collect();
            let tgt = src.iter().map(|p| std::array::from_fn(|k| p[k] + shift[k] * 0.02)).collect();
            (src, tgt)
        } else {
            (random_cloud(&mut rng, n_src, [0.0; 3]), random_cloud(&mut rng, n_tgt, shift))
        };
        let mut payload: Vec<f32> = src.iter().chain(&tgt).flatten().copied().collect();
        let mut header = RequestHeader::new(i as u64 + 1, src.len() as u32, tgt.len() as u32);
        match kind {
            Kind::WrongCounts => header.n_tgt += 1,
            Kind::NonFinite => {
                header.flags |= RequestFlags::KEEP_INVALID;
                let at = rng.random_range(0..payload.len());
                payload[at] = f32::NAN;
            }
            Kind::OldVersion => header.version = PROTOCOL_VERSION - 1,
            _ => {}
        }
        let got = client.register_raw(header, &payload);
        let status = match &got {
            Ok(_) => StatusCode::Ok,
            Err(e) => e.status().ok_or_else(|| format!("request {i} ({kind:?}): {e}"))?,
        };
        if status != kind.expected() {
            wrong.push(format!("request {i} ({kind:?}): {status:?}, want {:?}", kind.expected()));
            continue;
        }
        let Ok(r) = got else {
            refused += 1;
            continue;
        };
        let t = r.transform;
        let right = if model {
            t.iter().flatten().all(|v| v.is_finite())
                && t[3].iter().zip([0.0, 0.0, 0.0, 1.0]).all(|(a, b)| (a - b).abs() < 1e-9)
        } else {
            let (cs, ct) = (centroid(&src), centroid(&tgt));
            (0..3).all(|k| (t[k][3] - (ct[k] - cs[k])).abs() < 1e-3)
        };
        if r.request_id != i as u64 + 1 || !right {
            wrong.push(format!("request {i}: answer of another request ({} / {:?})", r.request_id, t));
        } else {
            ok += 1;
        }
    }
    let v = serde_json::json!({ "seed": seed, "sent": count, "ok": ok, "refused": refused, "wrong": wrong });
    if v["wrong"].as_array().is_some_and(|w| !w.is_empty()) { Err(v.to_string()) } else { Ok(v) }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize| args.get(i).and_then(|a| a.parse::<u64>().ok());
    let (Some(seed), Some(count), Some(max_points)) = (num(0), num(1), num(2)) else {
        eprintln!("usage: t-soak SEED COUNT MAX_POINTS [model]");
        return ExitCode::FAILURE;
    };
    let model = args.get(3).is_some_and(|a| a == "model");
    match run(seed, count as usize, max_points as usize, model) {
        Ok(v) => {
            println!("{v}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            println!("{e}");
            ExitCode::FAILURE
        }
    }
}
