//! `cofinet-client odometry`: a SLAM front-end's odometry over a sequence of scans. Each scan is tracked
//! against a local map ([`cofinet_geometry::odometry`], KISS-ICP's scan-to-map ICP) in this process; a scan the
//! tracker loses (ICP does not converge, too little overlap with the map, a residual out of bounds) is
//! registered onto the previous scan by the service's full pipeline, from no prior, and tracking restarts
//! from that pose. Every few metres a scan becomes a keyframe, and earlier keyframes near it in the current
//! estimate are registered onto it by the service in the background: the confident answers are loop edges
//! of the pose graph (`--g2o`), beside one odometry edge per step.

use crate::pool::read_cloud;
use crate::{Client, ClientOptions, RegisterOptions, Registration};
use cofinet_geometry::cloud::se3;
use cofinet_geometry::eval::trajectory::{RelativeError, ate_rmse, rpe};
use cofinet_geometry::odometry::{Edge, Keyframe, Keyframes, StageTimes, Step, Tracker, TrackerConfig, scan_range};
use nalgebra::{Isometry3, Matrix4, Matrix6};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Instant;

/// Output pose format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseFormat {
    /// KITTI odometry: 12 numbers a line, the 3 x 4 pose row-major.
    Kitti,
    /// TUM RGB-D: `timestamp tx ty tz qx qy qz qw`, the timestamp being the scan index.
    Tum,
}

/// The scans of `input`: a folder's point-cloud files in natural order (`000009` before `000010`), or the
/// paths listed one a line in a text file (relative to that file's folder).
pub fn list_scans(input: &Path) -> Result<Vec<PathBuf>, String> {
    let mut scans: Vec<PathBuf> = if input.is_dir() {
        let entries = std::fs::read_dir(input).map_err(|e| format!("reading {}: {e}", input.display()))?;
        let mut v: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                let ext = p.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
                p.is_file() && cofinet_io::POINT_EXTENSIONS.contains(&ext.as_str())
            })
            .collect();
        v.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
        v
    } else {
        let text = std::fs::read_to_string(input).map_err(|e| format!("reading {}: {e}", input.display()))?;
        let base = input.parent().unwrap_or(Path::new("."));
        text.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')).map(|l| base.join(l)).collect()
    };
    scans.dedup();
    if scans.len() < 2 {
        return Err(format!("{}: {} scan(s); odometry needs at least 2", input.display(), scans.len()));
    }
    Ok(scans)
}

/// Orders strings with their digit runs compared as numbers: `scan9 < scan10`.
pub fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return std::cmp::Ordering::Equal,
            (None, _) => return std::cmp::Ordering::Less,
            (_, None) => return std::cmp::Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let (na, ra) = a.split_at(a.iter().position(|c| !c.is_ascii_digit()).unwrap_or(a.len()));
                let (nb, rb) = b.split_at(b.iter().position(|c| !c.is_ascii_digit()).unwrap_or(b.len()));
                let trim = |n: &[u8]| n.iter().position(|&c| c != b'0').map_or(&n[n.len()..], |i| &n[i..]).to_vec();
                let (ta, tb) = (trim(na), trim(nb));
                let order = ta.len().cmp(&tb.len()).then(ta.cmp(&tb)).then(na.len().cmp(&nb.len()));
                if order != std::cmp::Ordering::Equal {
                    return order;
                }
                (a, b) = (ra, rb);
            }
            (Some(x), Some(y)) if x != y => return x.cmp(y),
            _ => (a, b) = (&a[1..], &b[1..]),
        }
    }
}

/// How a scan got its pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// The first scan: the world frame.
    First,
    /// Tracked against the local map.
    Tracked,
    /// Lost by the tracker, registered onto the previous scan by the service.
    Registered,
    /// Lost, and the service's registration was not confident either: the motion model's prediction.
    Predicted,
}

impl Action {
    /// The name in `OUT.steps.csv` and the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::First => "first",
            Self::Tracked => "tracked",
            Self::Registered => "registered",
            Self::Predicted => "predicted",
        }
    }
}

/// One scan's outcome.
#[derive(Debug, Clone)]
pub struct ScanRecord {
    /// The tracker's step (its pose is the prediction when lost); none where every scan is registered.
    pub step: Option<Step>,
    pub action: Action,
    /// The scan's pose (sensor into the first scan's frame).
    pub pose: Isometry3<f64>,
    /// Why the tracker lost the scan, and why the service's answer was not used, when so.
    pub reason: Option<String>,
    /// Reading the file, microseconds.
    pub read_us: u64,
    /// The service's answer to the full registration, milliseconds, when one was asked.
    pub register_ms: Option<f64>,
    /// The odometry edge from the previous scan (none for the first).
    pub edge: Option<Edge>,
}

/// What `odometry` does beside tracking.
#[derive(Debug, Clone)]
pub struct OdometrySettings {
    /// The sensor's range in metres, which sets the map's voxel (`max_range / 100`); default: the first
    /// scan's farthest point, at most 100 m.
    pub max_range: Option<f32>,
    /// A keyframe every this many metres travelled; default: 10 map voxels.
    pub keyframe_spacing: Option<f64>,
    /// Loop candidates within this distance of a keyframe (metres); default: two keyframe spacings.
    pub loop_radius: Option<f64>,
    /// Loop candidates at least this many scans apart.
    pub loop_min_gap: usize,
    /// The full registrations' options.
    pub register: RegisterOptions,
    /// Register every scan onto the previous one by the service instead of tracking (for sensors whose
    /// scans track poorly point to point, such as a depth camera's narrow view of walls and floor).
    pub register_every_scan: bool,
    /// Each scan's time in seconds: a step after a longer gap than the tracker's bound is registered by
    /// the service.
    pub times: Option<Vec<f64>>,
}

impl Default for OdometrySettings {
    fn default() -> Self {
        Self {
            max_range: None,
            keyframe_spacing: None,
            loop_radius: None,
            loop_min_gap: 100,
            register: RegisterOptions::default(),
            register_every_scan: false,
            times: None,
        }
    }
}

/// A loop closure the service confirmed.
#[derive(Debug, Clone)]
pub struct LoopEdge {
    pub edge: Edge,
    /// The service's answer.
    pub registration: Registration,
}

/// A whole run.
#[derive(Debug, Clone)]
pub struct Odometry {
    /// The scans, in order.
    pub scans: Vec<PathBuf>,
    /// One record per scan, in order.
    pub records: Vec<ScanRecord>,
    /// The keyframes' scan indices.
    pub keyframes: Vec<usize>,
    /// Loop candidates the service answered (confident or not).
    pub loop_candidates: usize,
    /// The confident ones.
    pub loops: Vec<LoopEdge>,
    /// The tracker's settings (from the first scan where not given).
    pub tracker: TrackerConfig,
    /// Wall time from the first read to the last pose (loop registrations included), seconds.
    pub wall_s: f64,
}

/// A loop candidate for the background worker: keyframe `to` onto keyframe `from`.
struct LoopJob {
    from: Keyframe,
    to: Keyframe,
}

/// Runs the front-end over `scans`; `on_scan` sees each record as it is made.
pub fn run(
    scans: &[PathBuf],
    options: &ClientOptions,
    settings: &OdometrySettings,
    mut on_scan: impl FnMut(&ScanRecord),
) -> Result<Odometry, String> {
    let start = Instant::now();
    let (scan_tx, scan_rx) = mpsc::sync_channel::<(Result<Vec<[f32; 3]>, String>, u64)>(2);
    let (loop_tx, loop_rx) = mpsc::channel::<LoopJob>();
    std::thread::scope(|s| {
        // Reading ahead while the previous scan is tracked.
        s.spawn(move || {
            for p in scans {
                let t = Instant::now();
                let points = read_cloud(p);
                if scan_tx.send((points, t.elapsed().as_micros() as u64)).is_err() {
                    return;
                }
            }
        });
        let loops = s.spawn(move || register_loops(scans, options, &settings.register, loop_rx));
        let mut front = Front::new(options, settings);
        for (i, (points, read_us)) in scan_rx.iter().enumerate() {
            let record = front.step(i, points?, read_us, &loop_tx);
            on_scan(&record);
            front.records.push(record);
        }
        drop(loop_tx);
        let (loop_candidates, loops) = loops.join().map_err(|_| "the loop-closure worker panicked".to_owned())?;
        let tracker = front.tracker.map(|t| t.config().clone()).unwrap_or_else(|| TrackerConfig::for_range(100.0));
        Ok(Odometry {
            scans: scans.to_vec(),
            records: front.records,
            keyframes: front.keyframes.all().iter().map(|k| k.index).collect(),
            loop_candidates,
            loops,
            tracker,
            wall_s: start.elapsed().as_secs_f64(),
        })
    })
}

/// The front-end's state between scans.
struct Front<'a> {
    options: &'a ClientOptions,
    settings: &'a OdometrySettings,
    /// Made from the first scan.
    tracker: Option<Tracker>,
    keyframes: Keyframes,
    /// Connected at the first full registration.
    client: Option<Client>,
    previous: Vec<[f32; 3]>,
    records: Vec<ScanRecord>,
}

impl<'a> Front<'a> {
    fn new(options: &'a ClientOptions, settings: &'a OdometrySettings) -> Self {
        Self {
            options,
            settings,
            tracker: None,
            keyframes: Keyframes::new(0.0),
            client: None,
            previous: Vec::new(),
            records: Vec::new(),
        }
    }

    /// Scan `i`: track it, register it where the tracker lost it, offer it as a keyframe.
    fn step(&mut self, i: usize, points: Vec<[f32; 3]>, read_us: u64, loops: &mpsc::Sender<LoopJob>) -> ScanRecord {
        let settings = self.settings;
        if self.tracker.is_none() {
            let range = settings.max_range.unwrap_or_else(|| scan_range(&points).min(100.0));
            self.tracker = Some(Tracker::new(TrackerConfig::for_range(range.max(1e-3))));
            self.keyframes = Keyframes::new(self.keyframes_spacing());
        }
        let tracker = self.tracker.as_mut().expect("made above");
        let time = settings.times.as_ref().and_then(|t| t.get(i).copied());
        let step = if settings.register_every_scan && i > 0 { None } else { Some(tracker.track(&points, time)) };
        let mut record = ScanRecord {
            pose: step.as_ref().map_or(Isometry3::identity(), |s| s.pose),
            action: if i == 0 { Action::First } else { Action::Tracked },
            reason: None,
            read_us,
            register_ms: None,
            edge: None,
            step,
        };
        let verdict = record.step.as_ref().map(|s| s.verdict);
        match verdict {
            Some(Ok(())) if i > 0 => {
                let previous = self.records[i - 1].pose;
                let a =
                    record.step.as_ref().and_then(|s| s.alignment.as_ref()).map_or(Matrix6::zeros(), |a| a.information);
                record.edge =
                    Some(Edge::from_left_information(i - 1, i, previous.inverse() * record.pose, &a, &record.pose));
            }
            Some(Ok(())) => {}
            _ if i == 0 => {}
            lost => {
                let lost = match lost {
                    Some(Err(lost)) => lost.to_string(),
                    _ => "every scan registered".to_owned(),
                };
                self.register_step(i, &points, lost, &mut record);
            }
        }
        if let Some(k) = self.keyframes.offer(i, record.pose) {
            let radius = settings.loop_radius.unwrap_or(2.0 * self.keyframes_spacing());
            for from in self.keyframes.loop_candidates(&k, radius, settings.loop_min_gap) {
                let _ = loops.send(LoopJob { from, to: k });
            }
        }
        self.previous = points;
        record
    }

    /// The service's registration of scan `i` onto the previous scan, where tracking did not give its pose.
    fn register_step(&mut self, i: usize, points: &[[f32; 3]], lost: String, record: &mut ScanRecord) {
        let previous = self.records[i - 1].pose;
        let t = Instant::now();
        let answer = self.register(points);
        record.register_ms = Some(t.elapsed().as_secs_f64() * 1e3);
        let tracked = record.step.is_some();
        let tracker = self.tracker.as_mut().expect("made at the first scan");
        match answer {
            Ok(r) if r.confident => {
                let motion = crate::pool::rigid_transform(&r);
                record.pose = previous * motion;
                record.action = Action::Registered;
                record.reason = Some(lost);
                if tracked {
                    tracker.recover(record.pose);
                }
                let info = Matrix6::from_fn(|a, b| r.information[a][b]);
                record.edge = Some(Edge::from_left_information(i - 1, i, motion, &info, &motion));
            }
            answer => {
                let why = match answer {
                    Ok(r) => r.doubt.unwrap_or_else(|| "not confident".into()),
                    Err(e) => e,
                };
                record.action = Action::Predicted;
                record.reason = Some(format!("{lost}; the service: {why}"));
                if tracked {
                    tracker.coast();
                } else {
                    // No tracker: the previous motion again.
                    let motion = match i {
                        1 => Isometry3::identity(),
                        _ => self.records[i - 2].pose.inverse() * previous,
                    };
                    record.pose = previous * motion;
                }
                // A weak edge keeps the graph connected where nothing measured the step.
                let weak = Matrix6::identity() * 1e-6;
                let motion = previous.inverse() * record.pose;
                record.edge = Some(Edge::from_left_information(i - 1, i, motion, &weak, &record.pose));
            }
        }
    }

    /// `--keyframe-spacing`, else 10 tracker voxels.
    fn keyframes_spacing(&self) -> f64 {
        self.settings
            .keyframe_spacing
            .unwrap_or_else(|| 10.0 * self.tracker.as_ref().map_or(1.0, |t| t.config().voxel as f64))
    }

    /// The service's registration of `points` onto the previous scan.
    fn register(&mut self, points: &[[f32; 3]]) -> Result<Registration, String> {
        if self.client.is_none() {
            self.client = Some(Client::connect(self.options.clone()).map_err(|e| format!("connecting: {e}"))?);
        }
        let client = self.client.as_mut().expect("connected above");
        client.register(points, &self.previous, &self.settings.register).map_err(|e| e.to_string())
    }
}

/// The loop-closure worker: registers each candidate's keyframe onto the earlier one, in its own client;
/// returns how many the service answered and the confident ones as edges.
fn register_loops(
    scans: &[PathBuf],
    options: &ClientOptions,
    register: &RegisterOptions,
    jobs: mpsc::Receiver<LoopJob>,
) -> (usize, Vec<LoopEdge>) {
    let (mut answered, mut found) = (0, Vec::new());
    let mut client: Option<Client> = None;
    for job in jobs {
        if client.is_none() {
            client = Client::connect(options.clone()).ok();
        }
        let Some(c) = client.as_mut() else { continue };
        let answer = read_cloud(&scans[job.to.index])
            .and_then(|src| Ok((src, read_cloud(&scans[job.from.index])?)))
            .and_then(|(src, tgt)| c.register(&src, &tgt, register).map_err(|e| e.to_string()));
        answered += usize::from(answer.is_ok());
        if let Some(r) = answer.ok().filter(|r| r.confident) {
            let motion = crate::pool::rigid_transform(&r);
            let info = Matrix6::from_fn(|a, b| r.information[a][b]);
            let edge = Edge::from_left_information(job.from.index, job.to.index, motion, &info, &motion);
            found.push(LoopEdge { edge, registration: r });
        }
    }
    (answered, found)
}

impl Odometry {
    /// Poses of every scan (sensor into the first scan's frame).
    pub fn poses(&self) -> Vec<Isometry3<f64>> {
        self.records.iter().map(|r| r.pose).collect()
    }

    /// Scans whose pose came by `action`.
    pub fn count(&self, action: Action) -> usize {
        self.records.iter().filter(|r| r.action == action).count()
    }

    /// Writes the poses in `format` to `out`, and `OUT.steps.csv` with one line per scan.
    pub fn write(&self, out: &Path, format: PoseFormat) -> Result<PathBuf, String> {
        let matrices = self.matrices();
        let text = match format {
            PoseFormat::Kitti => cofinet_io::encode_kitti_poses(&matrices),
            PoseFormat::Tum => {
                let stamps: Vec<f64> = (0..matrices.len()).map(|i| i as f64).collect();
                cofinet_io::encode_tum_poses(&matrices, &stamps)
            }
        };
        std::fs::write(out, text).map_err(|e| format!("writing {}: {e}", out.display()))?;
        let csv = out.with_file_name(format!(
            "{}.steps.csv",
            out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        ));
        let mut lines =
            vec!["scan,file,action,overlap,threshold_m,icp_iterations,track_ms,register_ms,reason".to_string()];
        for (i, r) in self.records.iter().enumerate() {
            let file = self.scans[i].display().to_string().replace(',', ";");
            let iterations = r.step.as_ref().and_then(|s| s.alignment.as_ref()).map_or(0, |a| a.iterations);
            let track_ms = r.step.as_ref().map_or(0.0, |s| total_us(&s.times) as f64 / 1e3);
            let (overlap, threshold) = r.step.as_ref().map_or((f64::NAN, f64::NAN), |s| (s.overlap, s.threshold));
            let register_ms = r.register_ms.map(|m| format!("{m:.1}")).unwrap_or_default();
            let reason = r.reason.clone().unwrap_or_default().replace([',', '\n'], ";");
            lines.push(format!(
                "{i},{file},{},{:.3},{:.3},{iterations},{track_ms:.1},{register_ms},{reason}",
                r.action.name(),
                overlap,
                threshold
            ));
        }
        std::fs::write(&csv, lines.join("\n") + "\n").map_err(|e| format!("writing {}: {e}", csv.display()))?;
        Ok(csv)
    }

    /// Writes the pose graph as g2o: a node per scan, an odometry edge per step, the loop edges.
    pub fn write_g2o(&self, path: &Path) -> Result<(), String> {
        let edges: Vec<cofinet_io::G2oEdge> = self
            .records
            .iter()
            .filter_map(|r| r.edge.as_ref())
            .chain(self.loops.iter().map(|l| &l.edge))
            .map(g2o_edge)
            .collect();
        cofinet_io::write_g2o(path, &self.matrices(), &edges).map_err(|e| e.to_string())
    }

    /// The poses as homogeneous matrices (what the pose files store).
    fn matrices(&self) -> Vec<Matrix4<f64>> {
        self.records.iter().map(|r| r.pose.to_homogeneous()).collect()
    }

    /// The median time of each tracking stage and of reading a scan, microseconds:
    /// `(read, voxelise, predict, icp, map)`.
    pub fn stage_medians_us(&self) -> [u64; 5] {
        let median = |f: &dyn Fn(&ScanRecord) -> u64| {
            let mut v: Vec<u64> = self.records.iter().map(f).collect();
            v.sort_unstable();
            v.get(v.len() / 2).copied().unwrap_or(0)
        };
        [
            median(&|r| r.read_us),
            median(&|r| r.step.as_ref().map_or(0, |s| s.times.voxelise_us)),
            median(&|r| r.step.as_ref().map_or(0, |s| s.times.predict_us)),
            median(&|r| r.step.as_ref().map_or(0, |s| s.times.icp_us)),
            median(&|r| r.step.as_ref().map_or(0, |s| s.times.map_us)),
        ]
    }

    /// Scans a second over the whole run.
    pub fn scans_per_s(&self) -> f64 {
        self.records.len() as f64 / self.wall_s.max(1e-9)
    }

    /// ATE (metres) and RPE against true poses (a KITTI pose file with one line per scan).
    pub fn errors(&self, gt: &[Isometry3<f64>]) -> Result<(f64, RelativeError), String> {
        if gt.len() != self.records.len() {
            return Err(format!("{} true poses for {} scans", gt.len(), self.records.len()));
        }
        // Express the truth in the frame of scan 0, as the estimate is.
        let first = gt[0].inverse();
        let gt: Vec<Isometry3<f64>> = gt.iter().map(|p| first * p).collect();
        let poses = self.poses();
        let ate = ate_rmse(&poses, &gt).ok_or("ATE needs at least 3 scans")?;
        let rpe = rpe(&poses, &gt).ok_or("RPE needs at least 2 scans")?;
        Ok((ate, rpe))
    }
}

fn total_us(t: &StageTimes) -> u64 {
    t.voxelise_us + t.predict_us + t.icp_us + t.map_us
}

/// An edge as the g2o writer takes it.
pub fn g2o_edge(e: &Edge) -> cofinet_io::G2oEdge {
    cofinet_io::G2oEdge {
        from: e.from,
        to: e.to,
        measurement: e.measurement.to_homogeneous(),
        information: std::array::from_fn(|a| std::array::from_fn(|b| e.information[(a, b)])),
    }
}

/// Scan times: one number of seconds a line (KITTI's `times.txt`), one line a scan.
pub fn read_times(path: &Path, scans: usize) -> Result<Vec<f64>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let times: Vec<f64> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .enumerate()
        .map(|(i, l)| l.parse().map_err(|e| format!("{}, line {}: {l:?}: {e}", path.display(), i + 1)))
        .collect::<Result<_, _>>()?;
    if times.len() != scans {
        return Err(format!("{}: {} times for {scans} scans", path.display(), times.len()));
    }
    Ok(times)
}

/// A true pose file's poses as rigid transforms.
pub fn rigid_poses(matrices: &[Matrix4<f64>]) -> Vec<Isometry3<f64>> {
    matrices.iter().map(se3::from_matrix).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Ordering;

    #[test]
    fn natural_order_compares_numbers_as_numbers() {
        assert_eq!(natural_cmp("000009.bin", "000010.bin"), Ordering::Less);
        assert_eq!(natural_cmp("scan9.ply", "scan10.ply"), Ordering::Less);
        assert_eq!(natural_cmp("a2b10", "a2b9"), Ordering::Greater);
        assert_eq!(natural_cmp("frame", "frame1"), Ordering::Less);
        assert_eq!(natural_cmp("x007", "x7"), Ordering::Greater, "equal values: the longer run last, a total order");
        let mut v = vec!["10.ply", "9.ply", "100.ply", "1.ply"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["1.ply", "9.ply", "10.ply", "100.ply"]);
    }
}
