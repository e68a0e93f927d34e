//! `cofinet-weights`: train, evaluate, calibrate and export the network on the CPU, one module per subcommand.

mod calibrate;
mod eval;
mod export;
mod pairs;
mod plot;
mod sources;
mod synth_sequence;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "cofinet-weights",
    version,
    about = "Train and evaluate the CoFiNet point-cloud registration network on the CPU"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train CoFiNet (losses of the paper, Adam, exponential lr decay) on synthetic, folder or cropped pairs.
    ///
    /// Settings come from the defaults, then --config TOML (any subset of the fields printed by
    /// --print-config), then the flags. Writes OUT/train.csv, OUT/val.csv, OUT/loss.png and
    /// OUT/checkpoints/step_*.{safetensors,optim.bpk,json} (+ latest.json).
    Train(Box<train::TrainArgs>),
    /// Register every pair of a pairs folder with given weights and report IR / FMR / RR / RRE / RTE.
    Eval(eval::EvalArgs),
    /// Write weights (an official .pth or a .safetensors) as a project safetensors file, float32 or float16.
    Export(export::ExportArgs),
    /// Draw the loss curve of a train.csv (e.g. of a run stopped before its end) as a PNG.
    Plot(plot::PlotArgs),
    /// Write pairs of a training source (augmented as in training) as a pairs folder with ground truth:
    /// held-in pairs for `cofinet-weights eval` and `cofinet-weights calibrate`.
    Pairs(pairs::PairsArgs),
    /// Register a pairs folder and score a grid of confidence rules: precision and recall of "confident",
    /// and the rule with the best recall at the precision asked.
    Calibrate(calibrate::CalibrateArgs),
    /// Write a scan sequence with ground truth: the simulated depth camera walking through a procedural room,
    /// one PLY a frame (frame_000000.ply, ...) and poses_gt.txt (KITTI format: the pose of each frame in the
    /// frame of the first). Input for `cofinet-client odometry DIR --gt DIR/poses_gt.txt`.
    SynthSequence(synth_sequence::SynthSequenceArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    cofinet_network::host::memory::retain_freed_memory();
    let result = match cli.command {
        Command::Train(a) => train::train(*a),
        Command::Eval(a) => eval::eval(a),
        Command::Export(a) => export::export(a),
        Command::Plot(a) => plot::plot(a),
        Command::Pairs(a) => pairs::pairs(a),
        Command::Calibrate(a) => calibrate::calibrate(a),
        Command::SynthSequence(a) => synth_sequence::synth_sequence(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
