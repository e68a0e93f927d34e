//! A fleet of producer processes (this binary's hidden `producer` subcommand) started together against
//! one service; gathers every request's outcome.

use crate::child::{Namespace, Proc};
use crate::error::{BenchError, io};
use crate::producer::unix_us;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::process::{ChildStdout, Stdio};
use std::time::Duration;

/// One configuration of the fleet.
#[derive(Debug, Clone, Copy)]
pub struct FleetPlan {
    /// Producer processes.
    pub producers: usize,
    /// Requests each sends.
    pub requests: usize,
    /// Requests per second over the whole fleet; 0: closed loop.
    pub rate: f64,
    /// Clients (threads) per producer.
    pub threads: usize,
}

/// What the fleet saw.
pub struct FleetResult {
    /// The plan.
    pub plan: FleetPlan,
    /// Every reported request (see `producer.rs` for the fields).
    pub records: Vec<Value>,
    /// Producers that failed, with why.
    pub failures: Vec<String>,
}

impl FleetResult {
    /// Requests planned.
    pub fn expected(&self) -> usize {
        self.plan.producers * self.plan.requests
    }

    /// Records with this outcome.
    pub fn count(&self, outcome: &str) -> usize {
        self.records.iter().filter(|r| r["outcome"] == outcome).count()
    }

    /// Requests without an answer: reported lost, or never reported by a failed producer.
    pub fn lost(&self) -> usize {
        self.expected() - self.count("ok") - self.count("busy") - self.count("rejected")
    }

    /// Latencies of the answered-Ok requests, milliseconds.
    pub fn ok_latencies_ms(&self) -> Vec<f64> {
        self.records
            .iter()
            .filter(|r| r["outcome"] == "ok")
            .filter_map(|r| r["latency_us"].as_f64())
            .map(|us| us / 1e3)
            .collect()
    }

    /// From the common start to the last answer, seconds.
    pub fn wall_s(&self) -> f64 {
        self.records.iter().filter_map(|r| r["done_us"].as_f64()).fold(0.0, f64::max) / 1e6
    }

    /// Ok answers per second of wall time.
    pub fn throughput(&self) -> f64 {
        let w = self.wall_s();
        if w > 0.0 { self.count("ok") as f64 / w } else { 0.0 }
    }
}

/// A started producer.
struct Member {
    proc: Proc,
    out: Option<BufReader<ChildStdout>>,
}

fn read_line(m: &mut Member) -> Result<String, String> {
    let out = m.out.as_mut().ok_or("no stdout")?;
    let mut line = String::new();
    match out.read_line(&mut line) {
        Ok(0) => Err("exited without a word".into()),
        Ok(_) => Ok(line),
        Err(e) => Err(format!("reading its stdout: {e}")),
    }
}

/// Starts the producers, waits until all are ready, releases them together and collects their reports.
pub fn run(ns: &Namespace, plan: FleetPlan) -> Result<FleetResult, BenchError> {
    let mut members = Vec::new();
    for i in 0..plan.producers {
        let args: Vec<String> = vec![
            "producer".into(),
            "--index".into(),
            i.to_string(),
            "--producers".into(),
            plan.producers.to_string(),
            "--requests".into(),
            plan.requests.to_string(),
            "--rate".into(),
            (plan.rate / plan.producers as f64).to_string(),
            "--threads".into(),
            plan.threads.to_string(),
        ];
        let child = ns
            .command(&args)?
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(io("starting a producer"))?;
        let mut proc = Proc::new(child, "producer");
        let out = proc.child_mut().and_then(|c| c.stdout.take()).map(BufReader::new);
        members.push(Member { proc, out });
    }
    let mut failures = Vec::new();
    let mut ready = vec![false; members.len()];
    for (i, m) in members.iter_mut().enumerate() {
        match read_line(m) {
            Ok(l) if l.trim() == "ready" => ready[i] = true,
            Ok(l) => failures.push(format!("producer {i}: said {l:?} instead of ready")),
            Err(e) => failures.push(format!("producer {i}: {e}")),
        }
    }
    let go = format!("go {}\n", unix_us() + 100_000);
    for m in members.iter_mut() {
        if let Some(stdin) = m.proc.child_mut().and_then(|c| c.stdin.as_mut()) {
            let _ = stdin.write_all(go.as_bytes()).and_then(|()| stdin.flush());
        }
    }
    let mut records = Vec::new();
    for (i, m) in members.iter_mut().enumerate().filter(|(i, _)| ready[*i]) {
        let report =
            read_line(m).and_then(|l| serde_json::from_str::<Value>(&l).map_err(|e| format!("bad report: {e}")));
        match report {
            Ok(v) => records.extend(v["results"].as_array().cloned().unwrap_or_default()),
            Err(e) => failures.push(format!("producer {i}: {e}")),
        }
    }
    for m in members.iter_mut() {
        m.proc.stop(Duration::from_secs(10));
    }
    Ok(FleetResult { plan, records, failures })
}
