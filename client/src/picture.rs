//! The pictures of an alignment: `register --png` (the aligned pair from above, the front and the side,
//! source and target in two colours, in the project's chart frame, [`cofinet_figures`]) and
//! `register --save-aligned` (the same pair as one coloured PLY for a 3D viewer).

use cofinet_figures as figures;
use plotters::prelude::*;
use std::path::Path;

/// Most points drawn per cloud and view (every n-th point beyond it).
const MAX_DRAWN: usize = 30_000;
/// Target and source colours.
const TARGET: RGBColor = RGBColor(31, 119, 180);
const SOURCE: RGBColor = RGBColor(255, 127, 14);

/// Writes the aligned source (orange) and the target (blue) as one binary PLY with a colour per point.
pub fn write_aligned_ply(path: &Path, aligned_src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<(), cofinet_io::IoError> {
    let rgb = |c: RGBColor| [c.0, c.1, c.2];
    let points: Vec<[f32; 3]> = aligned_src.iter().chain(tgt).copied().collect();
    let colours: Vec<[u8; 3]> = std::iter::repeat_n(rgb(SOURCE), aligned_src.len())
        .chain(std::iter::repeat_n(rgb(TARGET), tgt.len()))
        .collect();
    cofinet_io::write_coloured_ply(path, &points, &colours, cofinet_io::PlyFormat::BinaryLittleEndian)
}

/// Writes a PNG of `aligned_src` (the source moved by the estimated transform) over `tgt`: three views side
/// by side (x-y from above, x-z from the front, y-z from the side), equal scales on both axes of a view.
pub fn render_alignment(path: &Path, aligned_src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("drawing {}: {e}", path.display());
    if !figures::register_font() {
        return Err(err(&"the embedded font does not parse"));
    }
    let root = BitMapBackend::new(path, (1500, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let views = [
        ("from above", (0, 1), ("x (m)", "y (m)")),
        ("front", (0, 2), ("x (m)", "z (m)")),
        ("side", (1, 2), ("y (m)", "z (m)")),
    ];
    for (area, (name, (a, b), axes)) in root.split_evenly((1, 3)).iter().zip(views) {
        let (x, y) = square_extent(aligned_src.iter().chain(tgt).map(|p| (p[a] as f64, p[b] as f64)));
        let mut chart = figures::chart(area, name, x, y).map_err(|e| err(&e))?;
        figures::mesh(&mut chart, axes, 6, 1).map_err(|e| err(&e))?;
        for (cloud, colour, label) in [(tgt, TARGET, "target"), (aligned_src, SOURCE, "source, aligned")] {
            let step = cloud.len().div_ceil(MAX_DRAWN).max(1);
            let dots = cloud.iter().step_by(step).map(|p| Pixel::new((p[a] as f64, p[b] as f64), colour));
            chart.draw_series(dots).map_err(|e| err(&e))?.label(label).legend(figures::swatch(colour, 6));
        }
        if name == "from above" {
            figures::legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))
}

/// Axis ranges around the points with the larger span on both axes, so a view keeps its proportions
/// (a 2 % margin; a unit square for no points).
fn square_extent(points: impl Iterator<Item = (f64, f64)>) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for (u, v) in points.filter(|(u, v)| u.is_finite() && v.is_finite()) {
        (lo[0], lo[1], hi[0], hi[1]) = (lo[0].min(u), lo[1].min(v), hi[0].max(u), hi[1].max(v));
    }
    if lo[0] > hi[0] {
        return (0.0..1.0, 0.0..1.0);
    }
    let half = 0.51 * (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6);
    let mid = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    (mid[0] - half..mid[0] + half, mid[1] - half..mid[1] + half)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extents_are_square_and_hold_every_point() {
        let (x, y) = square_extent([(0.0, 0.0), (4.0, 1.0), (f64::NAN, 9.0)].into_iter());
        assert!((x.end - x.start - (y.end - y.start)).abs() < 1e-12);
        assert!(x.start < 0.0 && x.end > 4.0 && y.start < 0.0 && y.end > 1.0);
        assert_eq!(square_extent(std::iter::empty()), (0.0..1.0, 0.0..1.0));
    }
}
