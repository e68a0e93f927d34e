//! Labels for the project's pictures. plotters is built here without a font backend (no system fonts, no
//! font files shipped), so this crate carries a 5 x 7 pixel font of its own and draws text as filled
//! rectangles: axis numbers, axis names, titles and legends.
//!
//! ```
//! use plotters::prelude::*;
//! let mut buf = vec![255u8; 200 * 40 * 3];
//! {
//!     let root = BitMapBackend::with_buffer(&mut buf, (200, 40)).into_drawing_area();
//!     cofinet_glyphs::draw(&root, "LOSS 4.25", (4, 4), 2, Anchor::Left, &BLACK).unwrap();
//! }
//! assert!(buf.iter().any(|&v| v == 0), "some pixels are black");
//! # use cofinet_glyphs::Anchor;
//! ```

mod font;

use plotters::coord::Shift;
use plotters::prelude::*;

/// Glyph cell: 5 columns of pixels and one of spacing, 7 rows.
pub const CELL_W: i32 = 6;
/// Glyph height in font pixels.
pub const CELL_H: i32 = 7;

/// Where `(x, y)` lies on the text's top edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// Text starts at x.
    Left,
    /// Text is centred on x.
    Centre,
    /// Text ends at x.
    Right,
}

/// Width in pixels of `text` at `scale` (pixels per font pixel), without the trailing gap.
pub fn width(text: &str, scale: u32) -> i32 {
    let n = text.chars().count() as i32;
    (n * CELL_W - 1).max(0) * scale as i32
}

/// Height in pixels of a line at `scale`.
pub fn height(scale: u32) -> i32 {
    CELL_H * scale as i32
}

/// Draws `text` (upper case; lower case is drawn as upper case, unknown characters as `?`) with its top
/// edge at `y` and anchored at `x` as `anchor` says.
pub fn draw<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    (x, y): (i32, i32),
    scale: u32,
    anchor: Anchor,
    colour: &RGBColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let s = scale.max(1) as i32;
    let left = match anchor {
        Anchor::Left => x,
        Anchor::Centre => x - width(text, scale) / 2,
        Anchor::Right => x - width(text, scale),
    };
    for (i, c) in text.chars().enumerate() {
        let x0 = left + i as i32 * CELL_W * s;
        for (row, bits) in font::rows(c).iter().enumerate() {
            for col in 0..5 {
                if bits & (0b10000 >> col) != 0 {
                    let (px, py) = (x0 + col * s, y + row as i32 * s);
                    // plotters fills [x0, x1) x [y0, y1).
                    area.draw(&Rectangle::new([(px, py), (px + s, py + s)], colour.filled()))?;
                }
            }
        }
    }
    Ok(())
}

/// A round axis step for `span`: about `target` ticks, 1, 2 or 5 times a power of ten.
///
/// ```
/// assert_eq!(cofinet_glyphs::nice_step(7.8, 8), 1.0);
/// assert_eq!(cofinet_glyphs::nice_step(3100.0, 8), 500.0);
/// ```
pub fn nice_step(span: f64, target: usize) -> f64 {
    let raw = (span / target.max(1) as f64).max(f64::MIN_POSITIVE);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|t| *t >= raw * 0.999).unwrap_or(10.0 * p)
}

/// The multiples of `step` from 0 to `max` (inclusive, within rounding).
///
/// ```
/// assert_eq!(cofinet_glyphs::ticks(1.0, 0.25), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
/// ```
pub fn ticks(max: f64, step: f64) -> Vec<f64> {
    if !(step > 0.0 && max.is_finite()) {
        return vec![0.0];
    }
    (0..).map(|i| i as f64 * step).take_while(|v| *v <= max * (1.0 + 1e-9)).take(1000).collect()
}

/// `value` written with as many decimals as `step` needs (none for steps of 1 and more).
///
/// ```
/// assert_eq!(cofinet_glyphs::tick_label(2500.0, 500.0), "2500");
/// assert_eq!(cofinet_glyphs::tick_label(0.3, 0.1), "0.3");
/// assert_eq!(cofinet_glyphs::tick_label(0.25, 0.05), "0.25");
/// ```
pub fn tick_label(value: f64, step: f64) -> String {
    let decimals = if step >= 1.0 { 0 } else { (-step.log10()).ceil().max(0.0) as usize };
    format!("{value:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_glyph_is_five_columns_and_distinct() {
        let all = font::covered();
        assert!(all.len() >= 26 + 10 + 10, "{} glyphs", all.len());
        for c in &all {
            assert!(font::rows(*c).iter().all(|r| *r < 32), "{c} wider than 5");
        }
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(font::rows(*a), font::rows(*b), "{a} and {b} look the same");
            }
        }
        assert_eq!(font::rows('a'), font::rows('A'));
        assert_eq!(font::rows('\u{263A}'), font::rows('?'));
    }

    #[test]
    fn drawn_pixels_match_the_glyph() {
        let (w, h) = (40u32, 20u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            draw(&root, "1", (2, 3), 2, Anchor::Left, &BLACK).expect("draw");
        }
        let dark = |x: u32, y: u32| buf[((y * w + x) * 3) as usize] == 0;
        // '1' at scale 2: row 0 has its pixel in column 2, so pixels x 6-7, y 3-4 are dark, x 2 is not.
        let lit: Vec<(u32, u32)> =
            (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).filter(|&(x, y)| dark(x, y)).collect();
        assert!(dark(6, 3) && dark(7, 4) && !dark(2, 3), "{lit:?}");
        let count = (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).filter(|&(x, y)| dark(x, y)).count();
        let on: u32 = font::rows('1').iter().map(|r| r.count_ones()).sum();
        assert_eq!(count as u32, on * 4, "each font pixel is a 2 x 2 block");
        assert_eq!(width("10", 2), 22);
    }
}
