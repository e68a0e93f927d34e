//! Run logs: `train.csv` (one row per step), `val.csv` (one row per validation) and `loss.png` (loss curve
//! with a moving average, plotters bitmap backend).

use crate::error::TrainError;
use crate::trainer::StepReport;
use crate::validate::EvalSummary;
use cofinet_figures as figures;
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
    if !figures::register_font() {
        return Err(err(&"the embedded font does not parse"));
    }
    let x_max = points.iter().map(|p| p.0).max().unwrap_or(1).max(1) as f64;
    let finite: Vec<f32> = points.iter().map(|p| p.1).filter(|v| v.is_finite()).collect();
    let y_max = finite.iter().copied().fold(0.0f32, f32::max).max(1e-3) as f64 * 1.05;
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let w = window.max(1);
    let mut chart = figures::chart(&root, "Training loss", 0.0..x_max, 0.0..y_max).map_err(|e| err(&e))?;
    figures::mesh(&mut chart, ("step", "loss"), 10, 0).map_err(|e| err(&e))?;
    let (light, dark) = (RGBColor(160, 190, 230), RGBColor(20, 60, 160));
    let raw = points.iter().map(|&(s, l)| (s as f64, l as f64));
    chart
        .draw_series(LineSeries::new(raw, light))
        .map_err(|e| err(&e))?
        .label("each step")
        .legend(figures::swatch(light, 2));
    let avg = (0..points.len()).map(|i| {
        let lo = i.saturating_sub(w - 1);
        let s: f64 = points[lo..=i].iter().map(|p| p.1 as f64).sum();
        (points[i].0 as f64, s / (i - lo + 1) as f64)
    });
    chart
        .draw_series(LineSeries::new(avg, dark.stroke_width(2)))
        .map_err(|e| err(&e))?
        .label(format!("mean of {w} steps"))
        .legend(figures::swatch(dark, 4));
    figures::legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// One `val.csv` row: step, then IR, FMR and RR.
pub type ValidationPoint = (u64, [f64; 3]);

/// Reads (step, [IR, FMR, RR]) from a `val.csv` (no file: none).
pub fn read_validation(path: &Path) -> Result<Vec<ValidationPoint>, TrainError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(TrainError::io(path, e)),
    };
    Ok(text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let v = |k: usize| f.get(k)?.parse::<f64>().ok();
            Some((f.first()?.parse().ok()?, [v(2)?, v(3)?, v(4)?]))
        })
        .collect())
}

/// Draws the validation metrics (IR, FMR, RR on the validation pairs) against the step into a PNG with
/// labelled axes: x from the first to the last validated step, y from 0 to 1.
pub fn plot_validation(points: &[ValidationPoint], path: &Path) -> Result<(), TrainError> {
    let err = |e: &dyn std::fmt::Display| TrainError::io(path, e);
    let (Some(first), Some(last)) = (points.first(), points.last()) else { return Ok(()) };
    if !figures::register_font() {
        return Err(err(&"the embedded font does not parse"));
    }
    let x = first.0 as f64..(last.0 as f64).max(first.0 as f64 + 1.0);
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = figures::chart(&root, "Validation", x, 0.0..1.0).map_err(|e| err(&e))?;
    figures::mesh(&mut chart, ("step", "fraction"), 10, 0).map_err(|e| err(&e))?;
    let series = [
        ("IR (inlier ratio)", RGBColor(20, 60, 160)),
        ("FMR (IR > 5 %)", RGBColor(200, 120, 20)),
        ("RR (RMSE <= 0.2 m)", RGBColor(30, 140, 60)),
    ];
    for (k, (label, colour)) in series.into_iter().enumerate() {
        let line = points.iter().map(|p| (p.0 as f64, p.1[k]));
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(label)
            .legend(figures::swatch(colour, 4));
        chart
            .draw_series(points.iter().map(|p| Circle::new((p.0 as f64, p.1[k]), 3, colour.filled())))
            .map_err(|e| err(&e))?;
    }
    figures::legend(&mut chart, SeriesLabelPosition::UpperRight).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_rows_read_back_and_plot() {
        let dir = std::env::temp_dir().join(format!("cofinet-val-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let csv = dir.join("val.csv");
        std::fs::write(
            &csv,
            "step,pairs,inlier_ratio,fmr,rr,rre_deg,rte_m\n300,20,0.1,0.5,0.25,3.0,0.08\n600,20,0.2,0.6,0.3,,\n",
        )
        .expect("csv");
        let points = read_validation(&csv).expect("read");
        assert_eq!(points, vec![(300, [0.1, 0.5, 0.25]), (600, [0.2, 0.6, 0.3])]);
        let png = dir.join("validation.png");
        plot_validation(&points, &png).expect("plot");
        assert!(std::fs::metadata(&png).expect("a PNG").len() > 1000);
        assert!(read_validation(&dir.join("none.csv")).expect("no file").is_empty());
        std::fs::remove_dir_all(&dir).ok();
    }
}
