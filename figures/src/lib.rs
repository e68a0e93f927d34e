//! The project's pictures share one look: DejaVu Sans Mono (embedded, `fonts/` holds it and its licence, so
//! no system font is needed) and one chart frame (caption, light grid, axis names, a legend box).
//!
//! ```
//! use plotters::prelude::*;
//! let mut buf = vec![255u8; 320 * 200 * 3];
//! {
//!     let root = BitMapBackend::with_buffer(&mut buf, (320, 200)).into_drawing_area();
//!     let mut chart = cofinet_figures::chart(&root, "loss", 0.0..10.0, 0.0..1.0).unwrap();
//!     cofinet_figures::mesh(&mut chart, ("step", "loss"), 10, 0).unwrap();
//!     chart.draw_series(LineSeries::new([(0.0, 1.0), (10.0, 0.1)], BLUE)).unwrap();
//! }
//! assert!(buf.iter().any(|&v| v < 128), "lines and text were drawn");
//! ```

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::ops::Range;

/// The family name the font is registered under.
pub const FONT: &str = "sans-serif";

/// A 2-D chart over f64 axes.
pub type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Drawing errors of a backend.
pub type DrawError<DB> = DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>;

/// Registers the embedded font with plotters (once per process); false if it does not parse.
pub fn register_font() -> bool {
    static FONT_OK: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let bytes = include_bytes!("../fonts/DejaVuSansMono.ttf");
    *FONT_OK.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok())
}

/// A chart with `caption` over `x` and `y` on `area`, margins sized for the axis labels.
pub fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    x: Range<f64>,
    y: Range<f64>,
) -> Result<Chart<'a, DB>, DrawError<DB>> {
    register_font();
    ChartBuilder::on(area)
        .caption(caption, (FONT, 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)
}

/// The grid, about `x_ticks` tick labels on x with `x_decimals` decimals, and the axis names.
pub fn mesh<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    (x_desc, y_desc): (&str, &str),
    x_ticks: usize,
    x_decimals: usize,
) -> Result<(), DrawError<DB>> {
    let x_format = move |x: &f64| format!("{x:.x_decimals$}");
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(x_ticks)
        .x_label_formatter(&x_format)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
}

/// The legend of the labelled series, in a framed box at `position`.
pub fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    position: SeriesLabelPosition,
) -> Result<(), DrawError<DB>> {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(180, 180, 180))
        .draw()
}

/// A legend mark: a short bar of `colour`, `thickness` pixels high.
pub fn swatch(colour: RGBColor, thickness: i32) -> impl Fn((i32, i32)) -> Rectangle<(i32, i32)> {
    move |(x, y)| Rectangle::new([(x, y - thickness / 2), (x + 24, y + (thickness + 1) / 2)], colour.filled())
}
