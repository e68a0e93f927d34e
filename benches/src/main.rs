//! `cofinet-bench`: timings of the core stages and of the network, next to the reference's figures
//! (ARCHITECTURE.md section 17, measured on this kind of 2-core machine).

mod core;
mod data;
mod network;
mod report;

use clap::{Parser, Subcommand};

/// Benchmarks for cofinet-rs. Every subcommand prints a table, or one JSON document with --json.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print one JSON document on stdout instead of the table.
    #[arg(long, global = true)]
    json: bool,
    /// Fewer repetitions (finishes in well under a minute).
    #[arg(long, global = true)]
    quick: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Voxel grid, pyramid and RANSAC on the parity pair (synthetic pair when ../shared is absent).
    Core,
    /// Per-stage times of one CoFiNet forward on the parity pair, CPU backend, and peak memory.
    Network,
}

fn main() {
    let cli = Cli::parse();
    let reps = if cli.quick { 3 } else { 7 };
    let result = match cli.command {
        Command::Core => core::run(reps),
        Command::Network => network::run(reps.min(3)),
    };
    match result {
        Ok(report) => report.print(cli.json),
        Err(e) => {
            eprintln!("cofinet-bench: {e}");
            std::process::exit(1);
        }
    }
}
