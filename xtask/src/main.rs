//! `cargo xtask`: project automation. It drives the `rl-rnmpc` binary (built in release
//! mode) and depends on nothing numerical itself.
//!
//! * `cargo xtask reproduce [--out DIR] [--laps N] [--seed S]`: runs the studies that
//!   exist so far and leaves their outputs under `DIR` (default `target/reproduce/`).
//!   Today that is the closed-loop baseline of the plant under the hand-written tracking
//!   law (`baseline_trajectory.csv`, `baseline_laps.txt`); the MPC schemes, the learner
//!   and the figures join as they land.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "xtask")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Debug, Subcommand)]
enum Task {
    /// Reproduce the study's outputs.
    Reproduce {
        /// Output folder.
        #[arg(long, default_value = "target/reproduce")]
        out: PathBuf,
        /// Scenario file.
        #[arg(long, default_value = "scenarios/wmr_paper.ron")]
        scenario: PathBuf,
        /// Laps (default: the scenario's).
        #[arg(long)]
        laps: Option<usize>,
        /// Plant seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
    },
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

fn reproduce(
    out: &Path,
    scenario: &Path,
    laps: Option<usize>,
    seed: Option<u64>,
) -> Result<(), String> {
    let root = workspace_root();
    let out = root.join(out);
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let csv = out.join("baseline_trajectory.csv");
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(&root)
        .args(["run", "--quiet", "--release", "--package", "rl-rnmpc", "--"])
        .arg("simulate")
        .arg("--scenario")
        .arg(root.join(scenario))
        .arg("--csv")
        .arg(&csv);
    if let Some(laps) = laps {
        cmd.arg("--laps").arg(laps.to_string());
    }
    if let Some(seed) = seed {
        cmd.arg("--seed").arg(seed.to_string());
    }
    eprintln!("[xtask] closed-loop baseline -> {}", out.display());
    let output = cmd.output().map_err(|e| format!("cannot run cargo: {e}"))?;
    if !output.status.success() {
        return Err(format!(
            "rl-rnmpc simulate failed:\n{}",
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    let report = out.join("baseline_laps.txt");
    std::fs::write(&report, &output.stdout)
        .map_err(|e| format!("cannot write {}: {e}", report.display()))?;
    print!("{}", String::from_utf8_lossy(&output.stdout));
    eprintln!("[xtask] wrote {} and {}", csv.display(), report.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.task {
        Task::Reproduce {
            out,
            scenario,
            laps,
            seed,
        } => reproduce(&out, &scenario, laps, seed),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
