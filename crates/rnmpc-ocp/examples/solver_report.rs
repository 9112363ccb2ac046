//! Measurement report: iterations, factorisations and time per iteration of the solver on
//! the Hock-Schittkowski collection, the outcome problems and the scalable unicycle OCP,
//! for each barrier strategy and adaptive oracle:
//!
//! ```text
//! cargo run --release -p rnmpc-ocp --example solver_report            # totals
//! cargo run --release -p rnmpc-ocp --example solver_report -- --verbose  # one line per problem
//! ```

use rnmpc_ocp::nlp::{AdaptiveMuOracle, MuStrategy, Settings, Solver};
use rnmpc_ocp::test_problems::outcome::outcome_problems;
use rnmpc_ocp::test_problems::{UnicycleTracking, hock_schittkowski};

fn variants() -> [(&'static str, Settings); 3] {
    [
        (
            "monotone",
            Settings {
                mu_strategy: MuStrategy::Monotone,
                ..Settings::default()
            },
        ),
        (
            "adaptive/quality-function",
            Settings {
                mu_strategy: MuStrategy::Adaptive,
                adaptive_mu_oracle: AdaptiveMuOracle::QualityFunction,
                ..Settings::default()
            },
        ),
        (
            "adaptive/probing",
            Settings {
                mu_strategy: MuStrategy::Adaptive,
                adaptive_mu_oracle: AdaptiveMuOracle::Probing,
                ..Settings::default()
            },
        ),
    ]
}

fn main() {
    let verbose = std::env::args().any(|a| a == "--verbose");
    for (label, settings) in variants() {
        let (mut it, mut fac, mut ok, mut cnt, mut resto) = (0, 0, 0, 0, 0);
        let mut fails = Vec::new();
        for mut p in hock_schittkowski() {
            let mut solver = Solver::new(&*p.problem, settings.clone()).unwrap();
            let sol = solver.solve(&mut *p.problem, None).unwrap();
            let st = sol.statistics;
            cnt += 1;
            it += st.iterations;
            fac += st.factorizations;
            resto += st.restoration_iterations;
            let good = sol.status.is_success()
                && std::iter::once(p.f_opt)
                    .chain(p.other_local_minima.iter().copied())
                    .any(|f| (sol.objective - f).abs() <= 1e-6 * f.abs().max(1.0));
            if good {
                ok += 1;
            } else {
                fails.push(p.name);
            }
            if verbose {
                eprintln!(
                    "{label:>26} {:>6}: {:?} it {} fac {} resto {} f {:.10e}",
                    p.name,
                    sol.status,
                    st.iterations,
                    st.factorizations,
                    st.restoration_iterations,
                    sol.objective
                );
            }
        }
        eprintln!(
            "{label:>26} HS: {ok}/{cnt} solved, {it} iterations, {fac} factorisations ({:.2} per iteration), {resto} restoration iterations, not solved: {fails:?}",
            fac as f64 / it as f64
        );
        for mut p in outcome_problems() {
            let mut s = settings.clone();
            s.max_iter = 500;
            let mut solver = Solver::new(&*p.problem, s).unwrap();
            let sol = solver.solve(&mut *p.problem, None).unwrap();
            eprintln!(
                "{label:>26} {:>24}: {:?} it {} (resto {}) fac {} f {:.8e}",
                p.name,
                sol.status,
                sol.statistics.iterations,
                sol.statistics.restoration_iterations,
                sol.statistics.factorizations,
                sol.objective
            );
        }
        for horizon in [15, 30, 60, 120, 240] {
            let mut o = UnicycleTracking::new(horizon);
            let mut solver = Solver::new(&o, settings.clone()).unwrap();
            solver.solve(&mut o, None).unwrap();
            // time a few warm repeats
            let reps = 20;
            let t = std::time::Instant::now();
            for _ in 0..reps {
                solver.solve(&mut o, None).unwrap();
            }
            let el = t.elapsed().as_secs_f64() / reps as f64;
            let sol = solver.solution();
            let st = sol.statistics;
            eprintln!(
                "{label:>26} unicycle N={horizon:3} ({solver:?}): {:?} it {} fac {} f {:.10e}, {:.3} ms/solve, {:.1} us/iteration",
                sol.status,
                st.iterations,
                st.factorizations,
                sol.objective,
                1e3 * el,
                1e6 * el / st.iterations.max(1) as f64
            );
        }
    }
}
