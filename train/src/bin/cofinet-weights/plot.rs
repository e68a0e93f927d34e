//! `cofinet-weights plot`.

use cofinet_train::error::TrainError;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub(crate) struct PlotArgs {
    /// A train.csv written by `cofinet-weights train`.
    #[arg(long)]
    csv: PathBuf,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Moving-average window in steps (the dark line).
    #[arg(long, default_value_t = 50)]
    window: usize,
    /// Also draw a val.csv written by `cofinet-weights train` (IR, FMR and RR against the step) into this PNG.
    #[arg(long, value_names = ["VAL_CSV", "PNG"], num_args = 2)]
    val: Option<Vec<PathBuf>>,
}

pub(crate) fn plot(a: PlotArgs) -> Result<(), TrainError> {
    let losses = cofinet_train::log::read_losses(&a.csv)?;
    cofinet_train::log::plot_losses(&losses, &a.out, a.window)?;
    let max = losses.iter().map(|p| p.1).filter(|v| v.is_finite()).fold(0.0f32, f32::max);
    let last = losses.last().map_or(0, |p| p.0);
    println!(
        "wrote {} ({} steps, axes labelled: x steps 0 to {last}, y loss 0 to {:.2}; light: per step, dark: mean of {})",
        a.out.display(),
        losses.len(),
        1.05 * max,
        a.window
    );
    if let Some([csv, png]) = a.val.as_deref() {
        let points = cofinet_train::log::read_validation(csv)?;
        cofinet_train::log::plot_validation(&points, png)?;
        println!("wrote {} ({} validations, x steps, y IR / FMR / RR from 0 to 1)", png.display(), points.len());
    }
    Ok(())
}
