//! The `atppnet` command line.

mod cli_simulate;

use clap::{Parser, Subcommand};

/// ATPPNet LiDAR range-image prediction on any GPU.
#[derive(Parser, Debug)]
#[command(name = "atppnet", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Write a simulated KITTI-format LiDAR sequence (no dataset download needed).
    Simulate(cli_simulate::SimulateArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Simulate(args) => cli_simulate::run_simulate(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
