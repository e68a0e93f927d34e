//! Every option that `cofinet-client --help` lists, run through the built binary: each invocation below
//! must exit 0 without a panic, and every option of every subcommand's `--help` must appear in one of them
//! (an option added without a run here fails the test). The echo engine serves where the network is not
//! the point; the pose-stage options run against the model engine (the shipped weights).

use cofinet_io::{PlyFormat, write_ply};
use cofinet_tests::{Env, Proc};
use std::collections::BTreeSet;
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

/// Runs `t-client ARGS` to its end: exit status, stdout, stderr.
fn client(env: &Env, args: &[String]) -> (std::process::ExitStatus, String, String) {
    let mut p = Proc::new(
        env.command("t-client").args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("t-client"),
    );
    let status = p.wait_exit(Duration::from_secs(120)).unwrap_or_else(|| panic!("t-client {args:?} hangs"));
    let (out, err) = p.output();
    (status, out, err)
}

/// The long options `--help` of `subcommand` (none: the top level) lists.
fn options_in_help(env: &Env, subcommand: Option<&str>) -> BTreeSet<String> {
    let args: Vec<String> = subcommand.into_iter().map(String::from).chain(["--help".to_string()]).collect();
    let (status, out, err) = client(env, &args);
    assert!(status.success(), "{args:?}: {err}");
    out.split(|c: char| c.is_whitespace() || c == ',' || c == '[' || c == ']')
        .filter(|w| w.starts_with("--") && w.len() > 2)
        .map(|w| w.split(['=', '<']).next().unwrap_or(w).trim_end_matches([':', '.', ';', ')']).to_owned())
        .collect()
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn path(p: &Path) -> String {
    p.to_str().expect("utf-8 path").to_owned()
}

#[test]
fn every_documented_option_runs_through_the_binary() {
    let env = Env::new("cli-flags");
    let dir = &env.dir;
    // Input files: the demo pair as PLY, a sequence of three scans with KITTI poses, a pair list.
    let pair = cofinet_tests::pair(1);
    let (src, tgt) = (dir.join("src.ply"), dir.join("tgt.ply"));
    write_ply(&src, &pair.src, PlyFormat::BinaryLittleEndian).expect("write src");
    write_ply(&tgt, &pair.tgt, PlyFormat::BinaryLittleEndian).expect("write tgt");
    let seq = dir.join("seq");
    std::fs::create_dir_all(&seq).expect("dir");
    for i in 0..3 {
        let shifted: Vec<[f32; 3]> = pair.src.iter().map(|p| [p[0] + 0.05 * i as f32, p[1], p[2]]).collect();
        write_ply(seq.join(format!("{i:06}.ply")), &shifted, PlyFormat::BinaryLittleEndian).expect("write scan");
    }
    let gt = dir.join("gt.txt");
    let gt_lines: Vec<String> = (0..3).map(|i| format!("1 0 0 {} 0 1 0 0 0 0 1 0", -0.05 * i as f64)).collect();
    std::fs::write(&gt, gt_lines.join("\n") + "\n").expect("write gt");
    let times = dir.join("times.txt");
    std::fs::write(&times, "0.0\n0.1\n1.5\n").expect("write times");
    let list = dir.join("pairs.txt");
    std::fs::write(&list, format!("{} {}\n{} {}\n", path(&src), path(&tgt), path(&tgt), path(&src))).expect("list");
    let init = "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1";
    let (src, tgt) = (path(&src), path(&tgt));
    let out = |name: &str| path(&dir.join(name));

    let echo = env.start_service(&["--engine", "echo"]);
    let register = |extra: &[&str]| {
        let mut v = s(&["--no-spawn", "register"]);
        v.extend(s(extra));
        v
    };
    let mut runs: Vec<Vec<String>> = vec![
        register(&[&src, &tgt]),
        register(&[&src, &tgt, "--json", "--preset", "indoor_3dmatch", "--voxel", "0.05", "--samples", "500"]),
        register(&[&src, &tgt, "--icp", "--keep-invalid", "--init", init]),
        register(&["--demo", "--seed", "3", "--no-icp", "--save-aligned", &out("a.ply"), "--png", &out("a.png")]),
        register(&["--demo", "--correspondences", &out("c.csv"), "--preset", "3dmatch"]),
        {
            let mut v = s(&["--prefix", &env.prefix, "--timeout", "30", "--no-spawn", "register", "--demo"]);
            v.push("--json".into());
            v
        },
        s(&["--no-spawn", "odometry", &path(&seq), "--out", &out("poses.txt"), "--quiet"]),
        s(&["--no-spawn", "odometry", &path(&seq), "--out", &out("poses.tum"), "--format", "tum", "--gt", &path(&gt)]),
        s(&[
            "--no-spawn",
            "odometry",
            &path(&seq),
            "--out",
            &out("p2.txt"),
            "--json",
            "--g2o",
            &out("p2.g2o"),
            "--max-range",
            "8",
            "--keyframe-spacing",
            "0.1",
            "--loop-radius",
            "2",
            "--loop-min-gap",
            "2",
        ]),
        s(&["--no-spawn", "odometry", &path(&seq), "--out", &out("p4.txt"), "--register-every-scan"]),
        s(&["--no-spawn", "odometry", &path(&seq), "--out", &out("p5.txt"), "--times", &path(&times)]),
        s(&[
            "--no-spawn",
            "odometry",
            &path(&seq),
            "--out",
            &out("p3.txt"),
            "--preset",
            "indoor_light",
            "--voxel",
            "0.05",
        ]),
        s(&[
            "--no-spawn",
            "batch",
            &path(&list),
            "--out",
            &out("est.log"),
            "--quiet",
            "--in-flight",
            "1",
            "--shard",
            "2/2",
        ]),
        s(&["--no-spawn", "batch", &path(&list), "--out", &out("est2.log"), "--json", "--preset", "indoor_light"]),
        s(&["status"]),
        s(&["status", "--json"]),
        s(&["--version"]),
        s(&["register", "--help"]),
    ];
    let mut failed = Vec::new();
    let check = |args: &[String], failed: &mut Vec<String>| {
        let (status, _, err) = client(&env, args);
        if !status.success() || err.contains("panicked") {
            failed.push(format!("t-client {}: {status}\n{err}", args.join(" ")));
        }
    };
    for args in &runs {
        check(args, &mut failed);
    }
    drop(echo);

    // The pose stage's options on the real network: every correspondence source with each estimator.
    let model = env.start_service(&["--engine", "model"]);
    let mut pose_runs = Vec::new();
    for matches in ["learned", "geometric", "both"] {
        for estimator in ["ransac", "clique"] {
            pose_runs.push(register(&["--demo", "--json", "--matches", matches, "--estimator", estimator]));
        }
    }
    for args in &pose_runs {
        check(args, &mut failed);
    }
    drop(model);
    assert!(failed.is_empty(), "{} invocations failed:\n{}", failed.len(), failed.join("\n"));
    runs.extend(pose_runs);

    // Coverage: every option of every --help appears in a run of its subcommand (global ones in any run).
    let used = |sub: Option<&str>| -> BTreeSet<String> {
        runs.iter()
            .filter(|r| sub.is_none_or(|s| r.iter().any(|a| a == s)))
            .flat_map(|r| r.iter().filter(|a| a.starts_with("--")).cloned())
            .collect()
    };
    let mut missing = Vec::new();
    let globals = options_in_help(&env, None);
    for sub in [None, Some("register"), Some("odometry"), Some("batch"), Some("status")] {
        let listed = options_in_help(&env, sub);
        let ran = used(sub);
        // A global option is listed under every subcommand too: it is covered by a run of any of them.
        let listed = if sub.is_some() { listed.difference(&globals).cloned().collect() } else { listed };
        for o in listed.difference(&ran) {
            if o != "--help" {
                missing.push(format!("{} {o}", sub.unwrap_or("(global)")));
            }
        }
    }
    assert!(missing.is_empty(), "options in --help that no invocation runs: {missing:?}");
}

/// The README's list of `register --json` keys (its "scripts" row, a key and what it holds when) is exactly the
/// top-level keys of `register --demo --json`.
#[test]
fn the_readme_names_the_json_keys_register_prints() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md")).expect("README");
    let row = readme.lines().find(|l| l.starts_with("| scripts | `--json`:")).expect("the README's scripts row");
    let listed: BTreeSet<String> = row
        .trim_start_matches("| scripts | `--json`:")
        .trim_end_matches('|')
        .split(',')
        .filter_map(|k| k.split_whitespace().next().map(str::to_owned))
        .collect();
    let env = Env::new("json-keys");
    let _echo = env.start_service(&["--engine", "echo"]);
    let (status, out, err) = client(&env, &s(&["register", "--demo", "--json"]));
    assert!(status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("one JSON document");
    let keys: BTreeSet<String> = v.as_object().expect("an object").keys().cloned().collect();
    assert_eq!(listed, keys, "the README's --json keys against the output's");
}
