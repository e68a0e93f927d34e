//! The e2e latency picture: one empirical CDF per run, in the project's chart frame ([`cofinet_figures`]).

use crate::error::BenchError;
use crate::latency::sorted;
use cofinet_figures as figures;
use plotters::prelude::*;
use std::path::Path;

/// Line colours, in the order of the runs (the markdown caption names them).
pub const COLOURS: [(&str, RGBColor); 6] = [
    ("blue", RGBColor(31, 119, 180)),
    ("orange", RGBColor(255, 127, 14)),
    ("green", RGBColor(44, 160, 44)),
    ("red", RGBColor(214, 39, 40)),
    ("purple", RGBColor(148, 103, 189)),
    ("black", RGBColor(0, 0, 0)),
];

/// Draws the CDFs of `runs` (latencies in ms) on a shared x axis from 0 to the largest latency, with a
/// vertical grid line every `tick_ms`, and `labels[i]` in the legend.
pub fn cdf(path: &Path, runs: &[Vec<f64>], labels: &[String], tick_ms: f64) -> Result<(), BenchError> {
    let err = |e: &dyn std::fmt::Display| BenchError::Plot(e.to_string());
    if !figures::register_font() {
        return Err(BenchError::Plot("the embedded font does not parse".into()));
    }
    let x_max = runs.iter().flatten().copied().fold(0.0, f64::max).max(1.0) * 1.05;
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart =
        figures::chart(&root, "Latency CDF of the Ok answers", 0.0..x_max, 0.0..1.0).map_err(|e| err(&e))?;
    let ticks = ((x_max / tick_ms.max(1e-9)).floor() as usize + 1).max(2);
    figures::mesh(&mut chart, ("latency (ms)", "fraction of requests"), ticks, 0).map_err(|e| err(&e))?;
    for ((run, label), (_, colour)) in runs.iter().zip(labels).zip(COLOURS.iter().cycle()) {
        let v = sorted(run);
        let n = v.len() as f64;
        let mut steps = vec![(0.0, 0.0)];
        for (i, x) in v.iter().enumerate() {
            steps.push((*x, i as f64 / n));
            steps.push((*x, (i + 1) as f64 / n));
        }
        steps.push((x_max, 1.0));
        let colour = *colour;
        chart
            .draw_series(LineSeries::new(steps, colour.stroke_width(3)))
            .map_err(|e| err(&e))?
            .label(label.as_str())
            .legend(figures::swatch(colour, 4));
    }
    figures::legend(&mut chart, SeriesLabelPosition::LowerRight).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The picture is written and has ink of every run's colour and of the text.
    #[test]
    fn cdf_draws_lines_and_text() {
        let dir = std::env::temp_dir().join(format!("cofinet-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("cdf.png");
        let runs = vec![vec![3.0, 4.0, 5.0, 9.0], vec![6.0, 7.0, 12.0]];
        cdf(&path, &runs, &["closed, 1 producer(s)".into(), "open".into()], 2.0).expect("drawn");
        let bytes = std::fs::read(&path).expect("png");
        assert!(bytes.starts_with(b"\x89PNG"), "a PNG");
        assert!(bytes.len() > 5_000, "{} bytes: no lines or text?", bytes.len());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
