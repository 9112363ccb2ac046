//! One warm closed-loop lap of the robust NMPC at a given horizon and backend of the
//! Newton matrix: its solves, failures, interior-point iterations and fallbacks, and the
//! wall time per iteration. Under `valgrind --tool=callgrind` the instructions of
//! `Ipm::run` divided by the printed iterations give the cost of one iteration free of
//! the machine's noise (`docs/performance.md`).
//!
//! ```sh
//! cargo run --release --example warm_lap_cost -- --horizon 60 --backend riccati
//! ```

use std::time::Instant;

use rl_rnmpc::Scenario;
use rl_rnmpc::closed_loop::run_scheme;
use rl_rnmpc::mpc::closed_loop_settings;
use rnmpc_ocp::nlp::{LinearSolverKind, Settings};
use rnmpc_ocp::ocp::Scheme;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut horizon, mut backend) = (15usize, LinearSolverKind::Sparse);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--horizon" => horizon = value()?.parse()?,
            "--backend" => {
                backend = match value()?.as_str() {
                    "sparse" => LinearSolverKind::Sparse,
                    "stagewise" => LinearSolverKind::Stagewise,
                    "riccati" => LinearSolverKind::Riccati,
                    other => return Err(format!("unknown backend {other}").into()),
                }
            }
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    if horizon == 0 {
        return Err("the horizon must be positive".into());
    }
    let mut s = Scenario::paper()?;
    if horizon != s.horizon {
        s.horizon = horizon;
        s.theta.dbar = vec![[0.0; 3]; horizon];
        s.theta.sigma = vec![s.theta.sigma[0]; horizon];
    }
    let settings = Settings {
        linear_solver: backend,
        ..closed_loop_settings()
    };
    let start = Instant::now();
    let lap = run_scheme(&s, Scheme::Robust, &settings, s.reference.lap_steps)?;
    let wall = start.elapsed().as_secs_f64();
    let iterations = lap.statuses.iterations;
    let solve_time: f64 = lap.solve_times.iter().sum();
    println!(
        "N = {horizon}, {backend:?}: {} steps, {} solves ({} failed), {iterations} iterations, \
         {:.1} us per iteration (solve time), {wall:.2} s in all",
        lap.run.steps.len(),
        lap.statuses.total(),
        lap.statuses.failed,
        1e6 * solve_time / iterations.max(1) as f64,
    );
    Ok(())
}
