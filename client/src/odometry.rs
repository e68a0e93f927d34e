//! `cofinet-client odometry`: registers each scan of a sequence onto the previous one through the service,
//! several requests in flight, and chains the motions into a trajectory (KITTI or TUM poses).
//!
//! A step whose registration is not confident (or fails) does not poison the trajectory silently: it keeps
//! the previous accepted motion (a constant-velocity guess) and is marked in `OUT.steps.csv`.

use crate::pool::{Done, Job, p50_p99, register_all, rigid_transform};
use crate::{ClientOptions, RegisterOptions};
use cofinet::eval::trajectory::{RelativeError, ate_rmse, chain, rpe};
use nalgebra::{Isometry3, Matrix4};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Output pose format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseFormat {
    /// KITTI odometry: 12 numbers a line, the 3 x 4 pose row-major.
    Kitti,
    /// TUM RGB-D: `timestamp tx ty tz qx qy qz qw`, the timestamp being the scan index.
    Tum,
}

/// A whole run.
#[derive(Debug, Clone)]
pub struct Odometry {
    /// The scans, in order.
    pub scans: Vec<PathBuf>,
    /// One step per scan after the first, in order: step k registered scan k + 1 onto scan k.
    pub steps: Vec<Done>,
    /// Pose of every scan in the frame of scan 0.
    pub poses: Vec<Isometry3<f64>>,
    /// Wall time of all steps, seconds.
    pub wall_s: f64,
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

/// Registers every scan onto its predecessor with `in_flight` clients at once; `on_step` is called as each
/// answer comes (in completion order).
pub fn run(
    scans: &[PathBuf],
    options: &ClientOptions,
    register: &RegisterOptions,
    in_flight: usize,
    on_step: impl FnMut(&Done),
) -> Result<Odometry, String> {
    let start = Instant::now();
    let jobs: Vec<Job> = scans.windows(2).map(|w| Job { src: w[1].clone(), tgt: w[0].clone() }).collect();
    let steps = register_all(&jobs, options, register, in_flight, on_step)?;
    // Chain: a step that is not confident repeats the last confident motion.
    let mut last = Isometry3::identity();
    let motions: Vec<Isometry3<f64>> = steps
        .iter()
        .map(|step| {
            if let (true, Ok(r)) = (step.confident(), &step.result) {
                last = rigid_transform(r);
            }
            last
        })
        .collect();
    Ok(Odometry { scans: scans.to_vec(), poses: chain(&motions), steps, wall_s: start.elapsed().as_secs_f64() })
}

impl Odometry {
    /// Writes the poses in `format` to `out`, and `OUT.steps.csv` with one line per step.
    pub fn write(&self, out: &Path, format: PoseFormat) -> Result<PathBuf, String> {
        let text = match format {
            PoseFormat::Kitti => cofinet_io::encode_kitti_poses(&self.matrices()),
            PoseFormat::Tum => {
                let stamps: Vec<f64> = (0..self.poses.len()).map(|i| i as f64).collect();
                cofinet_io::encode_tum_poses(&self.matrices(), &stamps)
            }
        };
        std::fs::write(out, text).map_err(|e| format!("writing {}: {e}", out.display()))?;
        let csv = out.with_file_name(format!(
            "{}.steps.csv",
            out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        ));
        let mut lines = vec!["scan,file,action,confident,inliers,latency_ms,reason".to_string()];
        for s in &self.steps {
            let scan = s.job + 1;
            let file = self.scans[scan].display().to_string().replace(',', ";");
            let (action, confident, inliers, reason) = match &s.result {
                Ok(r) if r.confident => ("registered", "true", r.inliers.to_string(), String::new()),
                Ok(r) => ("kept_previous_motion", "false", r.inliers.to_string(), r.doubt.clone().unwrap_or_default()),
                Err(e) => ("kept_previous_motion", "false", String::new(), e.clone()),
            };
            let reason = reason.replace([',', '\n'], ";");
            lines.push(format!("{scan},{file},{action},{confident},{inliers},{:.1},{reason}", s.latency_ms));
        }
        std::fs::write(&csv, lines.join("\n") + "\n").map_err(|e| format!("writing {}: {e}", csv.display()))?;
        Ok(csv)
    }

    /// The poses as homogeneous matrices (what the pose files store).
    fn matrices(&self) -> Vec<Matrix4<f64>> {
        self.poses.iter().map(Isometry3::to_homogeneous).collect()
    }

    /// Steps that kept the previous motion.
    pub fn failures(&self) -> usize {
        self.steps.iter().filter(|s| !s.confident()).count()
    }

    /// p50 and p99 of the step latencies, milliseconds.
    pub fn latency_p50_p99(&self) -> (f64, f64) {
        p50_p99(&self.steps)
    }

    /// ATE (metres) and RPE against true poses (a KITTI pose file with one line per scan).
    pub fn errors(&self, gt: &[Isometry3<f64>]) -> Result<(f64, RelativeError), String> {
        if gt.len() != self.poses.len() {
            return Err(format!("{} true poses for {} scans", gt.len(), self.poses.len()));
        }
        // Express the truth in the frame of scan 0, as the estimate is.
        let first = gt[0].inverse();
        let gt: Vec<Isometry3<f64>> = gt.iter().map(|p| first * p).collect();
        let ate = ate_rmse(&self.poses, &gt).ok_or("ATE needs at least 3 scans")?;
        let rpe = rpe(&self.poses, &gt).ok_or("RPE needs at least 2 scans")?;
        Ok((ate, rpe))
    }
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
