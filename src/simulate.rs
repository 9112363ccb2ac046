//! `rl-rnmpc simulate`: the plant in closed loop under the Kanayama tracking law.

use std::fmt::Write as _;
use std::path::PathBuf;

use crate::Scenario;
use wmr_sim::closed_loop::{ClosedLoopRun, run};
use wmr_sim::controller::KanayamaController;

use crate::AppError;

/// Options of a simulation run.
#[derive(Debug, Clone)]
pub struct SimulateOptions {
    /// Scenario file.
    pub scenario: Option<PathBuf>,
    /// Laps (default: the scenario's).
    pub laps: Option<usize>,
    /// Plant seed (default: the scenario's).
    pub seed: Option<u64>,
    /// Trajectory CSV output.
    pub csv: Option<PathBuf>,
}

/// Runs the closed loop and returns a printable lap report.
///
/// # Errors
/// [`AppError`] if the scenario is invalid, `laps` is zero or the CSV cannot be written.
pub fn simulate(options: &SimulateOptions) -> Result<String, AppError> {
    let mut scenario = crate::load_scenario(options.scenario.as_deref())?;
    if let Some(laps) = options.laps {
        if laps == 0 {
            return Err(AppError::Argument {
                argument: "--laps".into(),
                reason: "must be at least 1".into(),
            });
        }
        scenario.laps = laps;
        scenario.validate().map_err(|e| AppError::Argument {
            argument: "--laps".into(),
            reason: e.to_string(),
        })?;
    }
    if let Some(seed) = options.seed {
        scenario.seeds.base = seed;
    }
    let reference = scenario.figure_eight();
    let controller =
        KanayamaController::new(scenario.input_bounds.lower, scenario.input_bounds.upper);
    let out = run(&scenario.track(), scenario.total_steps(), |k, x| {
        controller.control(x, &reference.state(k), &reference.input(k))
    });
    if let Some(path) = &options.csv {
        std::fs::write(path, trajectory_csv(&out)).map_err(|source| AppError::Write {
            path: path.display().to_string(),
            source,
        })?;
    }
    Ok(lap_report(&scenario, &out))
}

/// The run's steps as CSV (`step,px,py,psi,v,omega,d1,d2,cost,worst_h`).
pub fn trajectory_csv(run: &ClosedLoopRun) -> String {
    let mut s = String::from("step,px,py,psi,v,omega,d1,d2,cost,worst_h\n");
    for r in &run.steps {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{}",
            r.step,
            r.state[0],
            r.state[1],
            r.state[2],
            r.input[0],
            r.input[1],
            r.disturbance[0],
            r.disturbance[1],
            r.cost,
            r.worst_constraint
        );
    }
    s
}

fn lap_report(scenario: &Scenario, run: &ClosedLoopRun) -> String {
    let mut s = format!(
        "scenario `{}`, seed {}, {} laps of {} steps, Kanayama tracking law\n\
         lap          J  violating steps  max h   min clearance\n",
        scenario.name, scenario.seeds.base, scenario.laps, scenario.reference.lap_steps
    );
    for lap in &run.laps {
        let _ = writeln!(
            s,
            "{:>3} {:>10.3} {:>16} {:>8.3} {:>14.3}",
            lap.lap, lap.cost, lap.violation_steps, lap.max_violation, lap.min_clearance
        );
    }
    let mean = run.laps.iter().map(|l| l.cost).sum::<f64>() / run.laps.len().max(1) as f64;
    let _ = writeln!(s, "mean J per lap: {mean:.3}");
    s
}
