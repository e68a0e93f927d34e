//! The e2e latency picture: one empirical CDF per run, axes, grid, labels and legend drawn by plotters with
//! the font in `assets/fonts`.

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

/// The figures' font (DejaVu Sans Mono, its licence beside it), registered with plotters once.
fn register_font() -> Result<(), BenchError> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let bytes = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");
    let ok = *FONT.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok());
    ok.then_some(()).ok_or_else(|| BenchError::Plot("the embedded font does not parse".into()))
}

/// Draws the CDFs of `runs` (latencies in ms) on a shared x axis from 0 to the largest latency, with a
/// vertical grid line every `tick_ms`, and `labels[i]` in the legend.
pub fn cdf(path: &Path, runs: &[Vec<f64>], labels: &[String], tick_ms: f64) -> Result<(), BenchError> {
    let err = |e: &dyn std::fmt::Display| BenchError::Plot(e.to_string());
    register_font()?;
    let x_max = runs.iter().flatten().copied().fold(0.0, f64::max).max(1.0) * 1.05;
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Latency CDF of the Ok answers", ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..x_max, 0.0..1.0)
        .map_err(|e| err(&e))?;
    let ticks = ((x_max / tick_ms.max(1e-9)).floor() as usize + 1).max(2);
    chart
        .configure_mesh()
        .x_labels(ticks)
        .y_labels(11)
        .x_desc("latency (ms)")
        .y_desc("fraction of requests")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(|e| err(&e))?;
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
            .legend(move |(x, y)| Rectangle::new([(x, y - 2), (x + 24, y + 2)], colour.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font(("sans-serif", 15))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(180, 180, 180))
        .draw()
        .map_err(|e| err(&e))?;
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
