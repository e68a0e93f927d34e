//! A benchmark report: named rows of measured medians with optional reference figures, plus free-form
//! tables (latency percentiles), printed as markdown or JSON and saved under `benches/results/`.

use crate::table::Table;
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::PathBuf;

/// One measured quantity.
pub struct Row {
    /// What was timed.
    pub name: String,
    /// Median over the repetitions, milliseconds.
    pub median_ms: f64,
    /// Minimum, milliseconds.
    pub min_ms: f64,
    /// The reference's median for the same stage, milliseconds, when it publishes one.
    pub reference_ms: Option<f64>,
    /// Target, milliseconds, when the issue sets one.
    pub target_ms: Option<f64>,
}

/// A whole report.
pub struct Report {
    /// Title line.
    pub title: String,
    /// Free-form facts (input sizes, threads, memory).
    pub facts: Vec<(String, String)>,
    /// Timed rows.
    pub rows: Vec<Row>,
    /// Further tables (latency percentiles and the like).
    pub tables: Vec<Table>,
}

/// Median and minimum of durations in milliseconds.
pub fn stats(mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    (ms[ms.len() / 2], ms[0])
}

/// Times `f` `reps` times after one warm-up; returns (median, min) in ms.
pub fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, f64) {
    std::hint::black_box(f());
    let ms = (0..reps)
        .map(|_| {
            let t = std::time::Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    stats(ms)
}

/// Peak resident memory of this process (VmHWM), MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Where reports go: `$COFINET_BENCH_RESULTS`, else `benches/results/` of the source checkout.
pub fn results_dir() -> PathBuf {
    match std::env::var_os("COFINET_BENCH_RESULTS").filter(|d| !d.is_empty()) {
        Some(dir) => PathBuf::from(dir),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("results"),
    }
}

impl Report {
    /// The report as one JSON document.
    pub fn to_json(&self) -> Value {
        let rows: Vec<Value> = self
            .rows
            .iter()
            .map(|r| json!({"name": r.name, "median_ms": r.median_ms, "min_ms": r.min_ms, "reference_ms": r.reference_ms, "target_ms": r.target_ms,
                "speedup_vs_reference": r.reference_ms.map(|x| x / r.median_ms)}))
            .collect();
        let facts: serde_json::Map<String, Value> = self.facts.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
        let tables: Vec<Value> = self.tables.iter().map(Table::to_json).collect();
        json!({"title": self.title, "facts": facts, "rows": rows, "tables": tables})
    }

    /// The report as markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!("# {}\n\n", self.title);
        for (k, v) in &self.facts {
            let _ = writeln!(s, "- {k}: {v}");
        }
        if !self.rows.is_empty() {
            s.push_str("\n| stage | median ms | min ms | reference ms | ratio (reference / ours) | target ms |\n|---|---:|---:|---:|---:|---:|\n");
            for r in &self.rows {
                let fmt = |x: Option<f64>| x.map(|v| format!("{v:.1}")).unwrap_or_else(|| "-".into());
                let ratio = r.reference_ms.map(|x| format!("{:.1}x", x / r.median_ms)).unwrap_or_else(|| "-".into());
                let _ = writeln!(
                    s,
                    "| {} | {:.2} | {:.2} | {} | {} | {} |",
                    r.name,
                    r.median_ms,
                    r.min_ms,
                    fmt(r.reference_ms),
                    ratio,
                    fmt(r.target_ms)
                );
            }
        }
        for t in &self.tables {
            s.push('\n');
            s.push_str(&t.markdown());
        }
        s
    }

    /// Prints a markdown table or JSON.
    pub fn print(&self, as_json: bool) {
        if as_json {
            println!("{}", self.to_json());
        } else {
            print!("{}", self.markdown());
        }
    }

    /// Writes `results/<name>.json` and `results/<name>.md`; returns the paths.
    pub fn save(&self, name: &str) -> std::io::Result<Vec<PathBuf>> {
        let dir = results_dir();
        std::fs::create_dir_all(&dir)?;
        let json_path = dir.join(format!("{name}.json"));
        let md_path = dir.join(format!("{name}.md"));
        let pretty = serde_json::to_string_pretty(&self.to_json()).map_err(std::io::Error::other)?;
        std::fs::write(&json_path, pretty + "\n")?;
        std::fs::write(&md_path, self.markdown())?;
        Ok(vec![json_path, md_path])
    }
}
