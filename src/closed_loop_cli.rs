//! `rl-rnmpc closed-loop`: an NMPC scheme on the real plant, with lap and solver
//! statistics.

use std::fmt::Write as _;
use std::path::PathBuf;

use rnmpc_ocp::ocp::Scheme;

use crate::AppError;
use crate::closed_loop::run_scheme;
use crate::mpc::scenario_settings;
use crate::simulate::trajectory_csv;

/// Options of `rl-rnmpc closed-loop`.
#[derive(Debug, Clone)]
pub struct ClosedLoopOptions {
    /// Scenario file.
    pub scenario: Option<PathBuf>,
    /// The scheme.
    pub scheme: Scheme,
    /// Steps (default: one lap).
    pub steps: Option<usize>,
    /// Plant seed override.
    pub seed: Option<u64>,
    /// Trajectory CSV output.
    pub csv: Option<PathBuf>,
    /// Run the robust NMPC at this theta (plain or structured RON) instead of the
    /// scenario's.
    pub theta: Option<PathBuf>,
}

/// A step count given on the command line: at least 1, at most
/// [`wmr_sim::closed_loop::MAX_RUN_STEPS`].
///
/// # Errors
/// [`AppError::Argument`] naming `argument`.
pub fn check_steps(argument: &str, steps: usize) -> Result<(), AppError> {
    let max = wmr_sim::closed_loop::MAX_RUN_STEPS;
    if steps == 0 || steps > max {
        return Err(AppError::Argument {
            argument: argument.into(),
            reason: format!(
                "must be between 1 and {max} (a run keeps every step in memory), got {steps}"
            ),
        });
    }
    Ok(())
}

/// Percentile `q` in `[0, 1]` of sorted values (nearest rank).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Runs the scheme and returns the report.
///
/// # Errors
/// [`AppError`] for a bad scenario or options.
pub fn closed_loop(options: &ClosedLoopOptions) -> Result<String, AppError> {
    let mut scenario = crate::load_scenario(options.scenario.as_deref())?;
    if let Some(seed) = options.seed {
        scenario.seeds.base = seed;
    }
    if let Some(path) = &options.theta {
        let theta = crate::solve::read_theta(path, scenario.horizon)?;
        scenario.theta = crate::scenario::ThetaSpec::from_canonical(scenario.horizon, &theta)?;
    }
    let steps = options.steps.unwrap_or(scenario.reference.lap_steps);
    check_steps("--steps", steps)?;
    let r = run_scheme(
        &scenario,
        options.scheme,
        &scenario_settings(&scenario),
        steps,
    )?;
    if let Some(path) = &options.csv {
        std::fs::write(path, trajectory_csv(&r.run)).map_err(|source| AppError::Write {
            path: path.display().to_string(),
            source,
        })?;
    }
    let mut times = r.solve_times.clone();
    times.sort_by(f64::total_cmp);
    let mut iters: Vec<f64> = r.iterations.iter().map(|&i| i as f64).collect();
    iters.sort_by(f64::total_cmp);
    let mut s = format!(
        "{:?} NMPC, scenario `{}`, seed {}, {steps} steps{}\n\
         lap          J  violating steps  max h   min clearance\n",
        options.scheme,
        scenario.name,
        scenario.seeds.base,
        options
            .theta
            .as_ref()
            .map_or_else(String::new, |p| format!(", theta from {}", p.display()))
    );
    for lap in &r.run.laps {
        let _ = writeln!(
            s,
            "{:>3} {:>10.3} {:>16} {:>8.3} {:>14.3}",
            lap.lap, lap.cost, lap.violation_steps, lap.max_violation, lap.min_clearance
        );
    }
    let st = &r.statuses;
    let fb = &r.fallbacks;
    let _ = writeln!(
        s,
        "solves: {} ({} solved, {} acceptable, {} failed); inputs: {} warm, {} cold, \
         {} previous plan, {} reference\n\
         time per step: median {:.3} ms, p90 {:.3} ms, max {:.3} ms; iterations: median {}, \
         p90 {}, max {}",
        st.total(),
        st.solved,
        st.acceptable,
        st.failed,
        fb.warm,
        fb.cold,
        fb.previous_plan,
        fb.reference_input,
        percentile(&times, 0.5) * 1e3,
        percentile(&times, 0.9) * 1e3,
        percentile(&times, 1.0) * 1e3,
        percentile(&iters, 0.5),
        percentile(&iters, 0.9),
        percentile(&iters, 1.0),
    );
    Ok(s)
}
