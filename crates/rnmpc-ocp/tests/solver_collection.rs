//! The solver on the whole Hock-Schittkowski collection of `rnmpc_ocp::test_problems`
//! (both barrier strategies) and on the outcome problems (infeasible, unbounded,
//! degenerate, NaN callbacks, fixed variables, range constraints).

use rnmpc_ocp::nlp::{
    AdaptiveMuOracle, BoundMultInitMethod, MuStrategy, PivotPairs, Settings, Solver, Status,
};
use rnmpc_ocp::test_problems::hock_schittkowski;
use rnmpc_ocp::test_problems::outcome::{Expected, outcome_problems};

/// Known failures (problem name, strategy), kept visible rather than hidden (HS055 with
/// monotone mu ends at the other end of its feasible segment, f = 20/3, a legitimate
/// second local minimum listed in `other_local_minima`, so it is not a failure):
/// - WaechterBiegler (the Waechter-Biegler 2000 counterexample) from (-2, 1, 1): the
///   regular iterates stall at x1 ~ -1.5 with x2, x3 at their bounds (for x1 < 0 the
///   linearised constraints have no solution with x2, x3 >= 0), the first restoration
///   returns at x1 ~ -1.088, the regular phase stalls again, and the second restoration
///   converges to (-1, 0, 0), a genuine local minimiser of the l1 infeasibility (1.5;
///   moving x1 to the right raises |c1| by 2 dx and lowers |c2| by dx). The feasible set
///   needs x1 >= 1, behind that ridge. This is IPOPT's own behaviour, not a gap to it: its
///   restoration minimises the same l1 measure (the IPOPT port pounce reports the same
///   verdict at x1 = -1 on this start, its last restoration starting at x1 = -1.0885; see
///   `waechter_biegler_ends_at_the_l1_stationary_point`).
const KNOWN_FAILURES: &[(&str, MuStrategy)] = &[
    ("WaechterBiegler", MuStrategy::Monotone),
    ("WaechterBiegler", MuStrategy::Adaptive),
];

/// WaechterBiegler ends as IPOPT's algorithm does on it: two restoration calls (the second
/// started at x1 ~ -1.088), `LocalInfeasibility`, and the returned point is the
/// restoration's stationary point `(-1, 0, 0)` of the l1 infeasibility (value 1.5).
#[test]
fn waechter_biegler_ends_at_the_l1_stationary_point() {
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let mut p = outcome_problems()
            .into_iter()
            .find(|p| p.name == "WaechterBiegler")
            .expect("listed");
        let settings = Settings {
            mu_strategy: strategy,
            max_iter: 500,
            ..Settings::default()
        };
        let mut solver = Solver::new(&*p.problem, settings).expect("valid problem");
        let sol = solver.solve(&mut *p.problem, None).expect("solve runs");
        assert_eq!(sol.status, Status::LocalInfeasibility, "{strategy:?}");
        assert_eq!(sol.statistics.restoration_calls, 2, "{strategy:?}");
        let dist = (sol.x[0] + 1.0)
            .abs()
            .max(sol.x[1].abs())
            .max(sol.x[2].abs());
        assert!(dist < 1e-6, "{strategy:?}: x = {:?}", sol.x);
        assert!((sol.constr_viol - 1.5).abs() < 1e-6, "{strategy:?}");
    }
}

fn known(name: &str, strategy: MuStrategy) -> bool {
    KNOWN_FAILURES
        .iter()
        .any(|&(n, s)| n == name && s == strategy)
}

fn rel_err(f: f64, f_opt: f64) -> f64 {
    (f - f_opt).abs() / f_opt.abs().max(1.0)
}

fn run_collection(strategy: MuStrategy) -> (usize, usize, Vec<String>) {
    run_collection_with(strategy, PivotPairs::default())
}

fn run_collection_with(strategy: MuStrategy, pairs: PivotPairs) -> (usize, usize, Vec<String>) {
    run_collection_settings(&Settings {
        mu_strategy: strategy,
        pivot_pairs: pairs,
        ..Settings::default()
    })
}

fn run_collection_settings(settings: &Settings) -> (usize, usize, Vec<String>) {
    let strategy = settings.mu_strategy;
    let mut failures = Vec::new();
    let mut total_iter = 0;
    let mut count = 0;
    for mut p in hock_schittkowski() {
        let settings = settings.clone();
        let mut solver = Solver::new(&*p.problem, settings).expect("valid problem");
        let sol = solver.solve(&mut *p.problem, None).expect("solve runs");
        count += 1;
        total_iter += sol.statistics.iterations;
        let ok_f = rel_err(sol.objective, p.f_opt) <= 1e-6
            || p.other_local_minima
                .iter()
                .any(|&f| rel_err(sol.objective, f) <= 1e-6);
        let line = format!(
            "{:>6} {:?}: {:?} iters {} f {:.10e} (f* {:.10e}) viol {:.1e} resto {}",
            p.name,
            strategy,
            sol.status,
            sol.statistics.iterations,
            sol.objective,
            p.f_opt,
            sol.constr_viol,
            sol.statistics.restoration_iterations
        );
        eprintln!("{line}");
        let success = sol.status.is_success() && ok_f && sol.constr_viol <= 1e-4;
        if !success && !known(p.name, strategy) {
            failures.push(line);
        }
    }
    (count, total_iter, failures)
}

#[test]
fn hock_schittkowski_monotone() {
    let (count, iters, failures) = run_collection(MuStrategy::Monotone);
    eprintln!("monotone: {count} problems, {iters} iterations in total");
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

/// Every unbounded variable paired with an equality row (the MPC's cold starts): the
/// published optima on every problem with both barrier updates. HS027 (all three
/// variables free, one equality through `x1` and `x3`) needs the second-order correction
/// judged with the original step length, as IPOPT's `TrySecondOrderCorrection` does: with
/// the corrected step's own length in the switching and Armijo conditions it ended at
/// `MaxIterations` with monotone mu.
#[test]
fn hock_schittkowski_unbounded_pivot_pairs() {
    let mut all = Vec::new();
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let (count, iters, failures) = run_collection_with(strategy, PivotPairs::Unbounded);
        eprintln!("{strategy:?}, unbounded pairs: {count} problems, {iters} iterations");
        all.extend(failures);
    }
    assert!(all.is_empty(), "failures:\n{all:#?}");
}

/// IPOPT's `bound_mult_init_method = mu-based` (`z0 = mu_init / slack`) reaches the
/// published optima too, with both barrier updates (`docs/solver.md`, "Iterations by
/// strategy and oracle", compares its totals with the default's).
#[test]
fn hock_schittkowski_mu_based_bound_multipliers() {
    let mut all = Vec::new();
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let (count, iters, failures) = run_collection_settings(&Settings {
            mu_strategy: strategy,
            bound_mult_init_method: BoundMultInitMethod::MuBased,
            ..Settings::default()
        });
        eprintln!("{strategy:?}, mu-based bound multipliers: {count} problems, {iters} iterations");
        all.extend(failures);
    }
    assert!(all.is_empty(), "failures:\n{all:#?}");
}

#[test]
fn hock_schittkowski_adaptive() {
    let (count, iters, failures) = run_collection(MuStrategy::Adaptive);
    eprintln!("adaptive: {count} problems, {iters} iterations in total");
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

#[test]
fn outcome_problems_end_as_expected() {
    let mut failures = Vec::new();
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        for mut p in outcome_problems() {
            let settings = Settings {
                mu_strategy: strategy,
                max_iter: 500,
                ..Settings::default()
            };
            let mut solver = Solver::new(&*p.problem, settings).expect("valid problem");
            let sol = solver.solve(&mut *p.problem, None).expect("solve runs");
            let line = format!(
                "{:>24} {:?}: {:?} iters {} (resto {}) f {:.10e} viol {:.1e}",
                p.name,
                strategy,
                sol.status,
                sol.statistics.iterations,
                sol.statistics.restoration_iterations,
                sol.objective,
                sol.constr_viol
            );
            eprintln!("{line}");
            let ok = match &p.expected {
                Expected::Solved { f_opt, .. } => {
                    sol.status.is_success()
                        && rel_err(sol.objective, *f_opt) <= 1e-6
                        && sol.constr_viol <= 1e-4
                }
                Expected::Infeasible => sol.status == Status::LocalInfeasibility,
                Expected::Unbounded => !sol.status.is_success() && sol.statistics.iterations <= 500,
            };
            if !ok && !known(p.name, strategy) {
                failures.push(line);
            }
        }
    }
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

/// The quality-function oracle (IPOPT's default `mu_oracle`, not this crate's default):
/// every HS problem but HS055 (rank-deficient equalities; ends `RestorationFailed` after
/// the oracle drops `mu` to 1e-8 at iteration 3) is solved.
#[test]
fn hock_schittkowski_adaptive_quality_function() {
    let mut failures = Vec::new();
    for mut p in hock_schittkowski() {
        let settings = Settings {
            mu_strategy: MuStrategy::Adaptive,
            adaptive_mu_oracle: AdaptiveMuOracle::QualityFunction,
            ..Settings::default()
        };
        let mut solver = Solver::new(&*p.problem, settings).expect("valid problem");
        let sol = solver.solve(&mut *p.problem, None).expect("solve runs");
        let ok_f = std::iter::once(p.f_opt)
            .chain(p.other_local_minima.iter().copied())
            .any(|f| rel_err(sol.objective, f) <= 1e-6);
        if !(sol.status.is_success() && ok_f && sol.constr_viol <= 1e-4) && p.name != "HS055" {
            failures.push(format!("{} {:?} f {}", p.name, sol.status, sol.objective));
        }
    }
    assert!(failures.is_empty(), "failures:\n{}", failures.join("\n"));
}

/// "A problem started far from feasibility passes through restoration and solves": the
/// Hock-Schittkowski problems whose published start violates a constraint by more than
/// 0.5 and whose run enters the restoration phase end `Solved` at the published optimum
/// (objective to 1e-6 relative, violation below `constr_viol_tol`): HS015 (start
/// `(-2, 1)`, `x1 x2 >= 1` violated by 3, 7 restoration iterations with adaptive mu),
/// HS027 (violated by 7) in both modes and HS065 (by 2) with monotone mu.
#[test]
fn infeasible_starts_pass_through_restoration_and_solve() {
    let mut through_restoration = Vec::new();
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        for mut p in hock_schittkowski() {
            let viol0 = start_violation(&mut *p.problem);
            let settings = Settings {
                mu_strategy: strategy,
                ..Settings::default()
            };
            let tol = settings.constr_viol_tol;
            let mut solver = Solver::new(&*p.problem, settings).expect("valid problem");
            let sol = solver.solve(&mut *p.problem, None).expect("solve runs");
            if viol0 > 0.5 && sol.statistics.restoration_iterations > 0 {
                eprintln!(
                    "{:>6} {strategy:?}: start violation {viol0:.2e}, {} restoration \
                     iterations, {:?}, f {:.10e} (f* {:.10e})",
                    p.name,
                    sol.statistics.restoration_iterations,
                    sol.status,
                    sol.objective,
                    p.f_opt
                );
                assert_eq!(sol.status, Status::Solved, "{} {strategy:?}", p.name);
                assert!(rel_err(sol.objective, p.f_opt) <= 1e-6, "{}", p.name);
                assert!(sol.constr_viol <= tol, "{}", p.name);
                through_restoration.push((p.name, strategy));
            }
        }
    }
    // the cases measured when the test was written (any of them may stop needing
    // restoration after a solver change; then this list is updated, not the test removed)
    for case in [
        ("HS015", MuStrategy::Adaptive),
        ("HS027", MuStrategy::Monotone),
        ("HS027", MuStrategy::Adaptive),
        ("HS065", MuStrategy::Monotone),
    ] {
        assert!(
            through_restoration.contains(&case),
            "{case:?} did not pass through restoration: {through_restoration:?}"
        );
    }
}

/// The largest violation of a constraint row at the problem's published start.
fn start_violation(p: &mut (dyn rnmpc_ocp::nlp::Nlp + Send)) -> f64 {
    let (n, m) = (p.num_variables(), p.num_constraints());
    let (mut x_l, mut x_u, mut g_l, mut g_u) =
        (vec![0.0; n], vec![0.0; n], vec![0.0; m], vec![0.0; m]);
    p.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
    let mut x = vec![0.0; n];
    p.initial_point(&mut x);
    let mut g = vec![0.0; m];
    if p.constraints(&x, &mut g).is_err() {
        return f64::INFINITY;
    }
    (0..m)
        .map(|i| (g_l[i] - g[i]).max(g[i] - g_u[i]).max(0.0))
        .fold(0.0, f64::max)
}
