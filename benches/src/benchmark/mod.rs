//! `benchmark`: the 3DMatch / 3DLoMatch benchmark through the service, as a client runs it. Every pair of
//! each scene's `gt.log` is registered (two requests in flight, a progress bar), its answer appended to the
//! scene's `results.jsonl` under `--out` (a run resumes: pairs already answered with a pose are skipped),
//! the scene's `est.log` written, and everything scored by the benchmark's rule ([`score`]) beside any other
//! est.log (`--compare NAME=FILE`). `--shard K/N` registers every N-th pair (one machine's part); `--merge` joins the
//! parts' results folders and scores them as one run.

mod confidence;
mod layout;
mod record;
mod score;

use crate::child::Namespace;
use crate::error::{BenchError, io};
use crate::report::Report;
use crate::table::Table;
use cofinet_geometry::eval::inlier_ratio;
use cofinet_ipc_client::batch::Shard;
use cofinet_ipc_client::pool::{Job, register_all, rigid_transform};
use cofinet_ipc_client::{ClientOptions, MatchSource, Preset, RegisterOptions};
pub use confidence::Calibration;
use layout::Scene;
use score::Score;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Requests in flight at once, as `cofinet-client batch` sends them.
const IN_FLIGHT: usize = 2;

/// What `benchmark` was asked to do.
pub struct Plan {
    /// The benchmark's folder (`fragments/`, `3DMatch/`, `3DLoMatch/`).
    pub dir: PathBuf,
    /// Only the scenes whose name contains this.
    pub scenes: Option<String>,
    /// Where the results go (`<out>/<benchmark>/<scene>/{results.jsonl,est.log}`).
    pub out: PathBuf,
    /// Other est.logs to score beside ours: a name, and a file name in each scene's folder or a results
    /// folder of this bench's layout.
    pub compare: Vec<(String, PathBuf)>,
    /// Only this part of the pairs.
    pub shard: Option<Shard>,
    /// Results folders of other runs (shards) to join into `out` before scoring; nothing is registered.
    pub merge: Vec<PathBuf>,
    /// The request's correspondence source (default: the preset's).
    pub matches: Option<MatchSource>,
    /// The preset of the request and of the service's weights.
    pub preset: Option<Preset>,
    /// ICP refinement of the request (`Some(false)`: none; default: the preset's).
    pub icp: Option<bool>,
    /// A weights file for the service the bench starts (default: the embedded weights).
    pub weights: Option<PathBuf>,
    /// Register through the running service with this prefix instead of starting one.
    pub service: Option<String>,
    /// Choose a confidence rule on some scenes' answers and score it on every scene.
    pub calibrate: Option<Calibration>,
    /// No progress bar.
    pub quiet: bool,
}

/// Runs the plan: registers what is missing (unless merging), then scores.
pub fn run(plan: &Plan) -> Result<Report, BenchError> {
    let scenes = layout::scenes(&plan.dir, plan.scenes.as_deref())?;
    if plan.merge.is_empty() {
        register_missing(plan, &scenes)?;
    } else {
        merge(plan, &scenes)?;
    }
    let (mut ours, mut judged) = (Vec::new(), Vec::new());
    for scene in &scenes {
        let records = record::read(&record::results_path(&plan.out, scene))?;
        record::write_est_log(&plan.out, scene, &records)?;
        ours.push(score::score_records(scene, &records));
        let both_sources = plan.matches.is_none_or(|m| m == MatchSource::Both);
        judged.push(score::judged(scene, &records, both_sources));
    }
    let mut others: Vec<(String, Vec<Option<Score>>)> = Vec::new();
    for (name, file) in &plan.compare {
        let per_scene = scenes
            .iter()
            .map(|scene| {
                let path = match file.is_dir() {
                    true => file.join(scene.key()).join("est.log"),
                    false => scene.dir.join(file),
                };
                path.is_file()
                    .then(|| record::read_est_log(&path).map(|est| score::score_poses(scene, &est)))
                    .transpose()
            })
            .collect::<Result<Vec<_>, _>>()?;
        others.push((name.clone(), per_scene));
    }
    let mut report = report(plan, &scenes, &ours, &others);
    let calibration = plan.calibrate.as_ref().map(|c| (c, confidence::chosen(c, &scenes, &judged)));
    if let Some((c, rule)) = &calibration {
        let chosen = match rule {
            Some(r) => confidence::describe(&r.rule()),
            None => format!("no rule of the grid reaches precision {}", c.precision),
        };
        report.facts.push((format!("rule chosen on {} at precision {}", c.scenes.join(", "), c.precision), chosen));
    }
    report.tables.push(confidence::table(&scenes, &judged, calibration.as_ref().map(|(c, r)| (*c, *r))));
    Ok(report)
}

/// Registers every pair of `scenes` (of the shard) that has no record yet.
fn register_missing(plan: &Plan, scenes: &[Scene]) -> Result<(), BenchError> {
    // Every pair in one order (scene by scene, gt.log order): the shard takes its part of that order.
    let mut todo: Vec<(usize, usize)> = Vec::new();
    let mut position = 0;
    for (s, scene) in scenes.iter().enumerate() {
        let done = record::read(&record::results_path(&plan.out, scene))?;
        for (k, p) in scene.pairs.iter().enumerate() {
            let mine = plan.shard.is_none_or(|sh| sh.takes(position));
            position += 1;
            // A pair the service gave no pose for (a timeout, a stopped run) is sent again.
            if mine && done.get(&(p.src, p.tgt)).is_none_or(|r| r.transform.is_none()) {
                todo.push((s, k));
            }
        }
    }
    let total: usize = scenes.iter().map(|s| s.pairs.len()).sum();
    eprintln!(
        "benchmark: {} pairs in {} scenes{}, {} to register, results in {}",
        total,
        scenes.len(),
        plan.shard.map(|s| format!(" (shard {s})")).unwrap_or_default(),
        todo.len(),
        plan.out.display()
    );
    if todo.is_empty() {
        return Ok(());
    }
    let timeout = Duration::from_secs(600);
    let (options, _service) = match &plan.service {
        Some(prefix) => (ClientOptions { prefix: Some(prefix.clone()), timeout, ..ClientOptions::default() }, None),
        None => {
            let ns = Namespace::new("benchmark");
            let mut args: Vec<String> = ["--engine", "model", "--idle-timeout", "900"].map(String::from).to_vec();
            if let Some(w) = &plan.weights {
                args.extend(["--weights".into(), w.display().to_string()]);
            }
            if let Some(p) = plan.preset {
                args.extend(["--preset".into(), p.name().into()]);
            }
            let service = ns.start_service(&args, Duration::from_secs(180))?;
            (ns.client_options(timeout, 40_000), Some((service, ns)))
        }
    };
    let request = RegisterOptions {
        preset: plan.preset,
        matches: plan.matches,
        icp: plan.icp,
        return_correspondences: true,
        ..RegisterOptions::default()
    };
    let jobs: Vec<Job> = todo
        .iter()
        .map(|&(s, k)| {
            let (scene, p) = (&scenes[s], &scenes[s].pairs[k]);
            Job { src: scene.fragment(p.src), tgt: scene.fragment(p.tgt) }
        })
        .collect();
    let bar = progress(jobs.len(), plan.quiet);
    let mut failure: Option<BenchError> = None;
    register_all(&jobs, &options, &request, IN_FLIGHT, |d| {
        let (s, k) = todo[d.job];
        let (scene, p) = (&scenes[s], &scenes[s].pairs[k]);
        bar.set_message(format!("{} {} -> {}", scene.name, p.src, p.tgt));
        bar.inc(1);
        let r = match &d.result {
            Ok(reg) => record::Record {
                src: p.src,
                tgt: p.tgt,
                transform: Some(rigid_transform(reg)),
                confident: reg.confident,
                ms: d.latency_ms,
                inlier_ratio: learned_inlier_ratio(&jobs[d.job], reg, &p.gt),
                support: Some(record::Support::of(reg)),
                error: None,
            },
            Err(e) => record::Record {
                src: p.src,
                tgt: p.tgt,
                transform: None,
                confident: false,
                ms: d.latency_ms,
                inlier_ratio: None,
                support: None,
                error: Some(e.clone()),
            },
        };
        if let Err(e) = record::append(&record::results_path(&plan.out, scene), &r) {
            failure.get_or_insert(e);
        }
    })
    .map_err(BenchError::Child)?;
    bar.finish_and_clear();
    failure.map_or(Ok(()), Err)
}

/// The inlier ratio (at 10 cm under the true pose) of the correspondences the service returned: the
/// network's fine matches, indices into the clouds as sent.
fn learned_inlier_ratio(
    job: &Job,
    reg: &cofinet_ipc_client::Registration,
    gt: &nalgebra::Isometry3<f64>,
) -> Option<f64> {
    if reg.correspondences.is_empty() {
        return None;
    }
    let (src, tgt) = (cofinet_io::read_points(&job.src).ok()?, cofinet_io::read_points(&job.tgt).ok()?);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for c in &reg.correspondences {
        a.push(*src.get(c.src as usize)?);
        b.push(*tgt.get(c.tgt as usize)?);
    }
    Some(inlier_ratio(&a, &b, gt, cofinet_geometry::eval::INLIER_DISTANCE))
}

/// Joins the records of the `merge` folders into `out`, scene by scene (a pair in several keeps the first).
fn merge(plan: &Plan, scenes: &[Scene]) -> Result<(), BenchError> {
    for scene in scenes {
        let path = record::results_path(&plan.out, scene);
        let mut have = record::read(&path)?;
        for dir in &plan.merge {
            for (key, r) in record::read(&record::results_path(dir, scene))? {
                if let std::collections::btree_map::Entry::Vacant(v) = have.entry(key) {
                    record::append(&path, &r)?;
                    v.insert(r);
                }
            }
        }
    }
    Ok(())
}

fn progress(n: usize, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n as u64);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} pairs, {elapsed} (eta {eta}) {msg}")
    {
        bar.set_style(style);
    }
    bar
}

/// "registered / scored (recall)".
fn recall(s: &Score) -> String {
    format!("{} / {} ({:.3})", s.registered, s.scored, s.recall())
}

fn median(v: impl IntoIterator<Item = f64>) -> Option<f64> {
    let v: Vec<f64> = v.into_iter().filter(|x| x.is_finite()).collect();
    cofinet_geometry::eval::Percentiles::median(&v)
}

fn fixed(v: Option<f64>, digits: usize) -> Value {
    json!(v.map(|x| format!("{x:.digits$}")))
}

/// One row of the table; the request times, IR / FMR and the flag only for `ours` (an est.log has none).
fn row(benchmark: &str, scene: &str, method: &str, s: &Score, ours: bool) -> Vec<Value> {
    let (right, wrong) = s.confident;
    let only_ours = |v: Value| if ours { v } else { json!("-") };
    vec![
        json!(benchmark),
        json!(scene),
        json!(method),
        json!(recall(s)),
        json!(s.estimated),
        fixed(median(s.errors.iter().map(|e| e.0)), 2),
        fixed(median(s.errors.iter().map(|e| e.1)), 3),
        only_ours(fixed(median(s.ms.iter().copied()), 0)),
        only_ours(fixed(s.inlier_ratio(), 3)),
        only_ours(fixed(s.fmr(), 3)),
        only_ours(json!(format!("{right} / {wrong}"))),
    ]
}

/// The table: per benchmark, each scene and all, our row and each compared est.log's.
fn report(plan: &Plan, scenes: &[Scene], ours: &[Score], others: &[(String, Vec<Option<Score>>)]) -> Report {
    let mut t = Table::new(
        "registration recall by the benchmark's rule",
        &[
            "benchmark",
            "scene",
            "method",
            "registered",
            "estimated",
            "median RRE deg",
            "median RTE m",
            "median request ms",
            "IR",
            "FMR",
            "confident right / wrong",
        ],
    );
    let ours_name = match (plan.matches, &plan.weights) {
        (m, None) => format!("cofinet-rs{}", m.map(|m| format!(", matches {}", m.name())).unwrap_or_default()),
        (m, Some(w)) => format!(
            "cofinet-rs, {}{}",
            w.file_name().map_or_else(|| w.display().to_string(), |n| n.to_string_lossy().into_owned()),
            m.map(|m| format!(", matches {}", m.name())).unwrap_or_default()
        ),
    };
    for benchmark in layout::BENCHMARKS {
        let idx: Vec<usize> = (0..scenes.len()).filter(|&i| scenes[i].benchmark == benchmark).collect();
        if idx.is_empty() {
            continue;
        }
        let mut groups: Vec<(String, Vec<usize>)> = idx.iter().map(|&i| (scenes[i].name.clone(), vec![i])).collect();
        if idx.len() > 1 {
            groups.push(("all".into(), idx.clone()));
        }
        for (scene, members) in &groups {
            let mut mine = Score::default();
            members.iter().for_each(|&i| mine.add(&ours[i]));
            t.push(row(benchmark, scene, &ours_name, &mine, true));
            for (name, per_scene) in others {
                if members.iter().any(|&i| per_scene[i].is_none()) {
                    continue;
                }
                let mut s = Score::default();
                members.iter().filter_map(|&i| per_scene[i].as_ref()).for_each(|x| s.add(x));
                t.push(row(benchmark, scene, name, &s, false));
            }
        }
    }
    t.caption = Some(format!(
        "Scored pairs: every gt.log pair with j - i > 1. Registered: e = (t, q_xyz) of inv(T_gt) T_est with \
         e^T Info e / Info[0,0] <= {:.2}^2 (Info from gt.info); a pair without an estimate counts as not \
         registered. 'all' adds the scenes' pairs up. RRE / RTE: medians over the registered pairs. Request: \
         read, send and answer, {IN_FLIGHT} in flight, over the scored pairs. IR: the learned correspondences' \
         inlier ratio at {} m under the true pose, averaged over every pair with correspondences; FMR: the \
         fraction of those pairs with IR > {}. Confident: the service's flag on registered (right) and \
         unregistered (wrong) scored pairs. Compared rows score their est.log on the same pairs.",
        score::RMSE,
        cofinet_geometry::eval::INLIER_DISTANCE,
        score::FMR_RATIO
    ));
    let mut facts = vec![
        ("data".into(), plan.dir.display().to_string()),
        (
            "service".into(),
            match (&plan.service, &plan.weights) {
                (Some(p), _) => format!("the running service {p:?}"),
                (None, Some(w)) => format!("model engine, weights {}", w.display()),
                (None, None) => "model engine, the embedded weights".into(),
            },
        ),
        (
            "request".into(),
            format!(
                "preset {}, matches {}, ICP {}",
                plan.preset.map_or("(the service's)", |p| p.name()),
                plan.matches.map_or("(the preset's)", |m| m.name()),
                plan.icp.map_or("(the preset's)", |on| if on { "on" } else { "off" })
            ),
        ),
    ];
    if let Some(s) = plan.shard {
        facts.push(("shard".into(), s.to_string()));
    }
    if !plan.merge.is_empty() {
        facts
            .push(("merged".into(), plan.merge.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")));
    }
    Report {
        title: "benchmark: 3DMatch / 3DLoMatch through the service, by the benchmark's rule".into(),
        facts,
        rows: Vec::new(),
        tables: vec![t],
    }
}

/// `NAME=FILE` of `--compare`.
pub fn parse_compare(s: &str) -> Result<(String, PathBuf), String> {
    let (name, file) = s.split_once('=').ok_or_else(|| format!("{s:?}: expected NAME=FILE"))?;
    if name.is_empty() || file.is_empty() {
        return Err(format!("{s:?}: expected NAME=FILE"));
    }
    Ok((name.to_owned(), PathBuf::from(file)))
}

/// The default results folder: `~/.cache/cofinet/benchmark/<name>`.
pub fn default_out(name: &str) -> PathBuf {
    let home = std::env::var_os("HOME").map(PathBuf::from).unwrap_or_else(std::env::temp_dir);
    home.join(".cache/cofinet/benchmark").join(name)
}

/// Whether `path` names an existing folder (for error messages at the edge).
pub fn check_dir(path: &Path) -> Result<(), BenchError> {
    std::fs::metadata(path).map(|_| ()).map_err(io(format!("reading {}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The authors' est.log of each scene scores, by this bench's rule, what the benchmark's own script
    /// gives it (the data folder's README): pair for pair the same recall.
    #[test]
    #[cfg_attr(not(shared_data), ignore = "needs the benchmark data in ../shared")]
    fn the_authors_est_logs_score_as_the_benchmark_script_scores_them() {
        let dir = PathBuf::from(env!("COFINET_SHARED_DIR")).join("data/3dmatch-dev");
        let scenes = layout::scenes(&dir, None).expect("the three scenes of both benchmarks");
        let want = [
            ("3DMatch", "7-scenes-redkitchen", 433, 449),
            ("3DMatch", "sun3d-home_at-home_at_scan1_2013_jan_1", 106, 106),
            ("3DMatch", "sun3d-hotel_umd-maryland_hotel3", 22, 26),
            ("3DLoMatch", "7-scenes-redkitchen", 401, 524),
            ("3DLoMatch", "sun3d-home_at-home_at_scan1_2013_jan_1", 180, 283),
            ("3DLoMatch", "sun3d-hotel_umd-maryland_hotel3", 27, 42),
        ];
        assert_eq!(scenes.len(), want.len());
        for (benchmark, name, registered, scored) in want {
            let scene = scenes.iter().find(|s| s.benchmark == benchmark && s.name == name).expect("the scene");
            let est = record::read_est_log(&scene.dir.join("cofinet_official_est.log")).expect("the authors' est.log");
            let s = score::score_poses(scene, &est);
            assert_eq!((s.registered, s.scored), (registered, scored), "{benchmark} {name}");
        }
    }
}
