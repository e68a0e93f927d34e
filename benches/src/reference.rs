//! The authors' PyTorch code as a timing peer: `../shared/tools/reference_timing.py` run on a checkout of
//! their repository (outside this project, its C++ extensions built) with a Python that has torch, one
//! process per measurement, so that its runs alternate with ours in the same bench run.

use crate::error::BenchError;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Where the reference runs.
#[derive(Debug, Clone)]
pub struct ReferencePeer {
    /// The checkout of the authors' repository.
    pub checkout: PathBuf,
    /// A Python with torch, numpy, scipy, pyyaml and easydict.
    pub python: PathBuf,
    /// `../shared` (the timing script, the parity pair and the random-weight checkpoint).
    pub shared: PathBuf,
}

/// One timed run of the reference: its preprocessing (the pyramid) and its forward, milliseconds.
#[derive(Debug, Clone, Copy)]
pub struct ReferenceRun {
    /// `collate_fn_descriptor`: subsampling and neighbours of every level.
    pub pyramid_ms: f64,
    /// `model(batch)` under `torch.no_grad()`.
    pub forward_ms: f64,
}

impl ReferencePeer {
    /// The peer of checkout `dir`, with `python` (default `python3`) and the `../shared` beside this
    /// project.
    pub fn new(dir: &Path, python: Option<&Path>) -> Result<Self, BenchError> {
        let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared");
        let script = shared.join("tools/reference_timing.py");
        if !script.is_file() {
            return Err(BenchError::Data(format!("{} is missing: the reference needs ../shared", script.display())));
        }
        if !dir.join("model/Models/roughmatching.py").is_file() {
            return Err(BenchError::Data(format!("{} is not a checkout of the authors' CoFiNet code", dir.display())));
        }
        let python = python.map_or_else(|| PathBuf::from("python3"), Path::to_path_buf);
        Ok(Self { checkout: dir.to_path_buf(), python, shared })
    }

    /// The script's own description of what it runs, and the interpreter's versions.
    pub fn describe(&self) -> String {
        let versions = crate::python::versions(&self.python, &[("torch", "torch"), ("numpy", "numpy")]);
        let commit = Command::new("git")
            .args(["-C", &self.checkout.to_string_lossy(), "rev-parse", "--short", "HEAD"])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
            .unwrap_or_else(|| "a checkout".into());
        format!(
            "the authors' code ({commit}) through ../shared/tools/reference_timing.py on the CPU, 2 torch threads, {versions}; one process per measurement, its second run timed (the first warms it), alternating with ours"
        )
    }

    /// One measurement: a fresh process, two runs, the second one's times.
    pub fn run_once(&self) -> Result<ReferenceRun, BenchError> {
        let out = Command::new(&self.python)
            .arg(self.shared.join("tools/reference_timing.py"))
            .arg(&self.checkout)
            .arg(&self.shared)
            .arg("2")
            .env("OMP_NUM_THREADS", "2")
            .output()
            .map_err(|e| BenchError::Data(format!("starting {}: {e}", self.python.display())))?;
        let text = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let tail: Vec<&str> = err.lines().rev().take(5).collect();
            return Err(BenchError::Data(format!("the reference failed: {}", tail.join(" | "))));
        }
        parse_run(&text, 1)
            .ok_or_else(|| BenchError::Data(format!("no `run 1:` line in the reference's output: {text}")))
    }
}

/// The times of `run K: preprocessing X s, forward Y s` in `text`.
fn parse_run(text: &str, k: usize) -> Option<ReferenceRun> {
    let line = text.lines().find(|l| l.starts_with(&format!("run {k}:")))?;
    let seconds = |key: &str| -> Option<f64> {
        let rest = &line[line.find(key)? + key.len()..];
        rest.split_whitespace().next()?.parse::<f64>().ok()
    };
    Some(ReferenceRun { pyramid_ms: seconds("preprocessing")? * 1e3, forward_ms: seconds("forward")? * 1e3 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timing_lines_are_read() {
        let text =
            "run 0: preprocessing 0.300 s, forward 3.100 s\nrun 1: preprocessing 0.270 s, forward 2.980 s\nmedian ...";
        let r = parse_run(text, 1).expect("run 1");
        assert!((r.pyramid_ms - 270.0).abs() < 1e-9 && (r.forward_ms - 2980.0).abs() < 1e-9);
        assert!(parse_run(text, 2).is_none());
        assert!(parse_run("run 1: preprocessing x s", 1).is_none());
    }
}
