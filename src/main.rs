//! `rl-rnmpc`: the command-line front end of the application layer.
//!
//! Subcommands:
//! * `simulate`: a closed-loop run of the real plant on the figure-eight under the
//!   hand-written Kanayama tracking law (no MPC), with per-lap cost, violations and
//!   clearance, and optionally the trajectory as CSV.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rl_rnmpc::simulate::{SimulateOptions, simulate};

#[derive(Debug, Parser)]
#[command(name = "rl-rnmpc", version, about = "RL-tuned approximate robust NMPC")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the plant in closed loop under the hand-written tracking law.
    Simulate {
        /// Scenario file (RON).
        #[arg(long, default_value = "scenarios/wmr_paper.ron")]
        scenario: PathBuf,
        /// Laps to run (default: the scenario's).
        #[arg(long)]
        laps: Option<usize>,
        /// Seed of the plant's disturbances (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Write the trajectory as CSV to this file.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate {
            scenario,
            laps,
            seed,
            csv,
        } => simulate(&SimulateOptions {
            scenario,
            laps,
            seed,
            csv,
        })
        .map(|report| print!("{report}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
