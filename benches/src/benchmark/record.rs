//! What a run keeps of each registered pair, one JSON line a pair in `<out>/<benchmark>/<scene>/results.jsonl`
//! (appended as answers come, so a stopped run resumes where it was), and the scene's `est.log` written from
//! those lines.

use super::layout::Scene;
use crate::error::{BenchError, io};
use cofinet_geometry::cloud::se3;
use nalgebra::{Isometry3, Matrix4};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One pair's answer.
#[derive(Debug, Clone)]
pub struct Record {
    /// Source fragment (`j`).
    pub src: usize,
    /// Target fragment (`i`).
    pub tgt: usize,
    /// `tgt = T src` as estimated; `None` when the service gave no pose (the error in `error`).
    pub transform: Option<Isometry3<f64>>,
    /// The service's confidence flag.
    pub confident: bool,
    /// Request to answer, milliseconds.
    pub ms: f64,
    /// Inlier ratio of the learned correspondences under the true pose (at 10 cm), when any were returned.
    pub inlier_ratio: Option<f64>,
    /// What the pose rests on, as the service reports it (records written before it was kept have none).
    pub support: Option<Support>,
    /// Why there is no pose.
    pub error: Option<String>,
}

/// The support of an answered pose: what the confidence rule judges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// Correspondences that fed the estimator and agree with the pose.
    pub inliers: u32,
    /// `inliers` over the correspondences that fed the estimator.
    pub inlier_fraction: f64,
    /// The verified overlap of the pose.
    pub overlap: f64,
    /// The consistency clique the pose was fitted on (0 without the clique estimator).
    pub clique: u32,
    /// Which candidate the pose is.
    pub pose_source: Option<&'static str>,
    /// Whether the geometric correspondences' own candidate ends at the pose (the service's flag bit).
    pub geometric_agrees: bool,
}

impl Support {
    /// The support of a service's answer.
    pub fn of(reg: &cofinet_ipc_client::Registration) -> Self {
        Self {
            inliers: reg.inliers,
            inlier_fraction: f64::from(reg.confidence),
            overlap: f64::from(reg.overlap),
            clique: reg.clique,
            pose_source: reg.pose_source.map(|p| p.name()),
            geometric_agrees: reg.geometric_agrees,
        }
    }

    fn to_json(self) -> Value {
        json!({
            "inliers": self.inliers,
            "inlier_fraction": self.inlier_fraction,
            "overlap": self.overlap,
            "clique": self.clique,
            "pose_source": self.pose_source,
            "geometric_agrees": self.geometric_agrees,
        })
    }

    fn from_json(v: &Value) -> Option<Self> {
        Some(Self {
            inliers: u32::try_from(v["inliers"].as_u64()?).ok()?,
            inlier_fraction: v["inlier_fraction"].as_f64()?,
            overlap: v["overlap"].as_f64()?,
            clique: u32::try_from(v["clique"].as_u64()?).ok()?,
            pose_source: v["pose_source"]
                .as_str()
                .and_then(|n| cofinet_ipc_client::PoseSource::ALL.iter().find(|p| p.name() == n))
                .map(|p| p.name()),
            geometric_agrees: v["geometric_agrees"].as_bool().unwrap_or(false),
        })
    }
}

impl Record {
    fn to_json(&self) -> Value {
        json!({
            "src": self.src,
            "tgt": self.tgt,
            "transform": self.transform.map(|t| t.to_homogeneous().transpose().as_slice().to_vec()),
            "confident": self.confident,
            "ms": self.ms,
            "inlier_ratio": self.inlier_ratio,
            "support": self.support.map(Support::to_json),
            "error": self.error,
        })
    }

    fn from_json(v: &Value) -> Option<Self> {
        let transform = match v["transform"].as_array() {
            Some(m) if m.len() == 16 => {
                let m: Vec<f64> = m.iter().filter_map(Value::as_f64).collect();
                (m.len() == 16).then(|| se3::from_matrix(&Matrix4::from_row_slice(&m)))
            }
            _ => None,
        };
        Some(Self {
            src: usize::try_from(v["src"].as_u64()?).ok()?,
            tgt: usize::try_from(v["tgt"].as_u64()?).ok()?,
            transform,
            confident: v["confident"].as_bool().unwrap_or(false),
            ms: v["ms"].as_f64().unwrap_or(f64::NAN),
            inlier_ratio: v["inlier_ratio"].as_f64(),
            support: Support::from_json(&v["support"]),
            error: v["error"].as_str().map(str::to_owned),
        })
    }
}

/// The records of one scene, keyed by `(src, tgt)`.
pub type Records = BTreeMap<(usize, usize), Record>;

/// `<out>/<benchmark>/<scene>/results.jsonl`.
pub fn results_path(out: &Path, scene: &Scene) -> PathBuf {
    out.join(scene.key()).join("results.jsonl")
}

/// The records kept so far (none when the file does not exist; a torn last line is skipped).
pub fn read(path: &Path) -> Result<Records, BenchError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Records::new()),
        Err(e) => return Err(io(format!("reading {}", path.display()))(e)),
    };
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| Record::from_json(&v))
        .map(|r| ((r.src, r.tgt), r))
        .collect())
}

/// Appends one record (and flushes it: the line is there if the run stops right after).
pub fn append(path: &Path, record: &Record) -> Result<(), BenchError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io(format!("creating {}", dir.display())))?;
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io(format!("opening {}", path.display())))?;
    writeln!(f, "{}", record.to_json()).map_err(io(format!("writing {}", path.display())))
}

/// Writes the scene's `est.log` (the benchmark tools' input) from its records, in `gt.log` order.
pub fn write_est_log(out: &Path, scene: &Scene, records: &Records) -> Result<PathBuf, BenchError> {
    let entries: Vec<cofinet_io::GtLogEntry> = scene
        .pairs
        .iter()
        .filter_map(|p| {
            let t = records.get(&(p.src, p.tgt))?.transform?;
            Some(cofinet_io::GtLogEntry {
                first: p.tgt,
                second: p.src,
                n_fragments: p.n_fragments,
                transform: t.to_homogeneous(),
            })
        })
        .collect();
    let path = out.join(scene.key()).join("est.log");
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(io(format!("creating {}", dir.display())))?;
    }
    cofinet_io::write_gt_log(&path, &entries).map_err(|e| BenchError::Data(e.to_string()))?;
    Ok(path)
}

/// The poses of an est.log, keyed by `(src, tgt)` (`(j, i)` of its records).
pub fn read_est_log(path: &Path) -> Result<BTreeMap<(usize, usize), Isometry3<f64>>, BenchError> {
    let log = cofinet_io::read_gt_log(path).map_err(|e| BenchError::Data(e.to_string()))?;
    Ok(log.iter().map(|e| ((e.src(), e.tgt()), se3::from_matrix(&e.transform))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_reads_back_as_written() {
        let t = Isometry3::new(nalgebra::Vector3::new(0.1, -0.2, 0.3), nalgebra::Vector3::new(0.01, 0.2, -0.05));
        let r = Record {
            src: 7,
            tgt: 2,
            transform: Some(t),
            confident: true,
            ms: 12.5,
            inlier_ratio: Some(0.25),
            support: Some(Support {
                inliers: 40,
                inlier_fraction: 0.05,
                overlap: 0.3,
                clique: 22,
                pose_source: Some("geometric"),
                geometric_agrees: true,
            }),
            error: None,
        };
        let back = Record::from_json(&r.to_json()).expect("reads back");
        assert_eq!((back.src, back.tgt, back.confident, back.ms, back.inlier_ratio), (7, 2, true, 12.5, Some(0.25)));
        assert_eq!(back.support, r.support);
        let d = back.transform.expect("a pose").to_homogeneous() - t.to_homogeneous();
        assert!(d.abs().max() < 1e-12, "{d}");
        let failed = Record { transform: None, support: None, error: Some("busy".into()), ..r };
        let back = Record::from_json(&failed.to_json()).expect("reads back");
        assert!(back.transform.is_none() && back.support.is_none() && back.error.as_deref() == Some("busy"));
    }
}
