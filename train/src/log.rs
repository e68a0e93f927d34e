//! Run logs: `train.csv` (one row per step), `val.csv` (one row per validation) and `loss.png` (loss curve
//! with a moving average, plotters bitmap backend).

use crate::error::TrainError;
use crate::trainer::StepReport;
use crate::validate::EvalSummary;
use cofinet_glyphs::{self as glyphs, Anchor};
use plotters::prelude::*;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Appending CSV writers in the run folder.
#[derive(Debug)]
pub struct RunLog {
    dir: PathBuf,
    train: File,
    val: File,
}

fn open_csv(path: &Path, header: &str) -> Result<File, TrainError> {
    let fresh = !path.exists();
    let mut f = OpenOptions::new().create(true).append(true).open(path).map_err(|e| TrainError::io(path, e))?;
    if fresh {
        writeln!(f, "{header}").map_err(|e| TrainError::io(path, e))?;
    }
    Ok(f)
}

impl RunLog {
    /// Opens (appends to) the logs in `dir`.
    pub fn open(dir: &Path) -> Result<Self, TrainError> {
        std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
        let train = open_csv(
            &dir.join("train.csv"),
            "step,loss,coarse,fine,lr,secs,src_points,tgt_points,src_nodes,tgt_nodes,pair",
        )?;
        let val = open_csv(&dir.join("val.csv"), "step,pairs,inlier_ratio,fmr,rr,rre_deg,rte_m")?;
        Ok(Self { dir: dir.to_path_buf(), train, val })
    }

    /// One training row.
    pub fn step(&mut self, r: &StepReport) -> Result<(), TrainError> {
        let fine = r.fine.map(|f| f.to_string()).unwrap_or_default();
        writeln!(
            self.train,
            "{},{},{},{},{},{:.3},{},{},{},{},{}",
            r.step, r.loss, r.coarse, fine, r.lr, r.secs, r.points[0], r.points[1], r.nodes[0], r.nodes[1], r.pair
        )
        .map_err(|e| TrainError::io(self.dir.join("train.csv"), e))
    }

    /// One validation row.
    pub fn validation(&mut self, step: u64, s: &EvalSummary) -> Result<(), TrainError> {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_default();
        writeln!(
            self.val,
            "{step},{},{:.4},{:.4},{:.4},{},{}",
            s.pairs,
            s.inlier_ratio,
            s.fmr,
            s.rr,
            opt(s.rre_deg),
            opt(s.rte_m)
        )
        .map_err(|e| TrainError::io(self.dir.join("val.csv"), e))
    }
}

/// Reads (step, loss) from a `train.csv`.
pub fn read_losses(path: &Path) -> Result<Vec<(u64, f32)>, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
    Ok(text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            Some((f.next()?.parse().ok()?, f.next()?.parse().ok()?))
        })
        .collect())
}

/// Draws the loss curve (raw and a moving average over `window` steps) into a PNG with labelled axes:
/// x from 0 to the last step, y from 0 to 1.05 x the largest loss.
pub fn plot_losses(points: &[(u64, f32)], path: &Path, window: usize) -> Result<(), TrainError> {
    let err = |e: &dyn std::fmt::Display| TrainError::io(path, e);
    if points.is_empty() {
        return Ok(());
    }
    let x_max = points.iter().map(|p| p.0).max().unwrap_or(1).max(1) as f64;
    let finite: Vec<f32> = points.iter().map(|p| p.1).filter(|v| v.is_finite()).collect();
    let y_max = finite.iter().copied().fold(0.0f32, f32::max).max(1e-3) as f64 * 1.05;
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .margin_top(44)
        .margin_bottom(48)
        .margin_left(72)
        .margin_right(28)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .map_err(|e| err(&e))?;
    // Grid and axis numbers at round steps; the names and the title in the margins.
    let (grey, ink) = (RGBColor(225, 225, 225), RGBColor(40, 40, 40));
    let (xs, ys) = (glyphs::nice_step(x_max, 8), glyphs::nice_step(y_max, 6));
    for x in glyphs::ticks(x_max, xs) {
        chart.draw_series(LineSeries::new([(x, 0.0), (x, y_max)], grey)).map_err(|e| err(&e))?;
        let (px, py) = chart.backend_coord(&(x, 0.0));
        glyphs::draw(&root, &glyphs::tick_label(x, xs), (px, py + 8), 2, Anchor::Centre, &ink).map_err(|e| err(&e))?;
    }
    for y in glyphs::ticks(y_max, ys) {
        chart.draw_series(LineSeries::new([(0.0, y), (x_max, y)], grey)).map_err(|e| err(&e))?;
        let (px, py) = chart.backend_coord(&(0.0, y));
        glyphs::draw(&root, &glyphs::tick_label(y, ys), (px - 8, py - 7), 2, Anchor::Right, &ink)
            .map_err(|e| err(&e))?;
    }
    glyphs::draw(&root, "STEP", (486, 540 - 18), 2, Anchor::Centre, &ink).map_err(|e| err(&e))?;
    glyphs::draw(&root, "LOSS", (8, 14), 2, Anchor::Left, &ink).map_err(|e| err(&e))?;
    let title = format!("TRAINING LOSS - LIGHT: EACH STEP, DARK: MEAN OF {} STEPS", window.max(1));
    glyphs::draw(&root, &title, (486, 14), 2, Anchor::Centre, &ink).map_err(|e| err(&e))?;
    let raw = points.iter().map(|&(s, l)| (s as f64, l as f64));
    chart.draw_series(LineSeries::new(raw, RGBColor(160, 190, 230))).map_err(|e| err(&e))?;
    let w = window.max(1);
    let avg = (0..points.len()).map(|i| {
        let lo = i.saturating_sub(w - 1);
        let s: f64 = points[lo..=i].iter().map(|p| p.1 as f64).sum();
        (points[i].0 as f64, s / (i - lo + 1) as f64)
    });
    chart.draw_series(LineSeries::new(avg, RGBColor(20, 60, 160).stroke_width(2))).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
