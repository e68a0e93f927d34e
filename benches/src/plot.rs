//! The e2e latency picture: one empirical CDF per run, no text (plotters is built without fonts).

use crate::error::BenchError;
use crate::latency::sorted;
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

/// Draws the CDFs of `runs` (latencies in ms) on a shared x axis from 0 to the largest latency; the grid
/// has a vertical line every `tick_ms`.
pub fn cdf(path: &Path, runs: &[Vec<f64>], tick_ms: f64) -> Result<(), BenchError> {
    let err = |e: &dyn std::fmt::Display| BenchError::Plot(e.to_string());
    let x_max = runs.iter().flatten().copied().fold(0.0, f64::max).max(1.0) * 1.05;
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root).margin(20).build_cartesian_2d(0.0..x_max, 0.0..1.0).map_err(|e| err(&e))?;
    let grey = RGBColor(220, 220, 220);
    let mut x = 0.0;
    while x <= x_max {
        chart.draw_series(LineSeries::new([(x, 0.0), (x, 1.0)], grey)).map_err(|e| err(&e))?;
        x += tick_ms;
    }
    for q in [0.5, 0.9, 0.99] {
        chart.draw_series(LineSeries::new([(0.0, q), (x_max, q)], grey)).map_err(|e| err(&e))?;
    }
    chart.draw_series(LineSeries::new([(0.0, 0.0), (x_max, 0.0), (x_max, 1.0), (0.0, 1.0), (0.0, 0.0)], BLACK)).map_err(|e| err(&e))?;
    for (run, (_, colour)) in runs.iter().zip(COLOURS.iter().cycle()) {
        let v = sorted(run);
        let n = v.len() as f64;
        let mut steps = vec![(0.0, 0.0)];
        for (i, x) in v.iter().enumerate() {
            steps.push((*x, i as f64 / n));
            steps.push((*x, (i + 1) as f64 / n));
        }
        steps.push((x_max, 1.0));
        chart.draw_series(LineSeries::new(steps, colour.stroke_width(3))).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
