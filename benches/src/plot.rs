//! The e2e latency picture: one empirical CDF per run, labelled with our pixel font (plotters is built
//! without a font backend).

use crate::error::BenchError;
use crate::latency::sorted;
use cofinet_glyphs::{self as glyphs, Anchor};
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
/// vertical grid line every `tick_ms`, horizontal ones at 0.5, 0.9 and 0.99, and `labels[i]` in the legend.
pub fn cdf(path: &Path, runs: &[Vec<f64>], labels: &[String], tick_ms: f64) -> Result<(), BenchError> {
    let err = |e: &dyn std::fmt::Display| BenchError::Plot(e.to_string());
    let x_max = runs.iter().flatten().copied().fold(0.0, f64::max).max(1.0) * 1.05;
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .margin_top(44)
        .margin_bottom(48)
        .margin_left(72)
        .margin_right(28)
        .build_cartesian_2d(0.0..x_max, 0.0..1.0)
        .map_err(|e| err(&e))?;
    let (grey, ink) = (RGBColor(220, 220, 220), RGBColor(40, 40, 40));
    for x in glyphs::ticks(x_max, tick_ms) {
        chart.draw_series(LineSeries::new([(x, 0.0), (x, 1.0)], grey)).map_err(|e| err(&e))?;
        let (px, py) = chart.backend_coord(&(x, 0.0));
        glyphs::draw(&root, &glyphs::tick_label(x, tick_ms), (px, py + 8), 2, Anchor::Centre, &ink)
            .map_err(|e| err(&e))?;
    }
    for q in [0.0, 0.5, 0.9, 0.99] {
        chart.draw_series(LineSeries::new([(0.0, q), (x_max, q)], grey)).map_err(|e| err(&e))?;
        let (px, py) = chart.backend_coord(&(0.0, q));
        glyphs::draw(&root, &format!("{q}"), (px - 8, py - 7), 2, Anchor::Right, &ink).map_err(|e| err(&e))?;
    }
    chart
        .draw_series(LineSeries::new([(0.0, 0.0), (x_max, 0.0), (x_max, 1.0), (0.0, 1.0), (0.0, 0.0)], BLACK))
        .map_err(|e| err(&e))?;
    glyphs::draw(&root, "LATENCY (MS)", (472, 540 - 18), 2, Anchor::Centre, &ink).map_err(|e| err(&e))?;
    glyphs::draw(&root, "FRACTION", (8, 14), 2, Anchor::Left, &ink).map_err(|e| err(&e))?;
    glyphs::draw(&root, "LATENCY CDF OF THE OK ANSWERS", (472, 14), 2, Anchor::Centre, &ink).map_err(|e| err(&e))?;
    // Legend, bottom right inside the plot: a swatch and the label of each run.
    let (right, bottom) = chart.backend_coord(&(x_max, 0.0));
    for (i, (label, (_, colour))) in labels.iter().zip(COLOURS.iter().cycle()).enumerate() {
        let row = (labels.len() - 1 - i) as i32;
        let y = bottom - 24 - row * 22;
        let x = right - 16 - glyphs::width(label, 2);
        root.draw(&Rectangle::new([(x - 34, y + 5), (x - 8, y + 9)], colour.filled())).map_err(|e| err(&e))?;
        glyphs::draw(&root, label, (x, y), 2, Anchor::Left, &ink).map_err(|e| err(&e))?;
    }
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
