//! Cold starts of the robot's robust NMPC NLP (the shipped scenario's data, N = 15)
//! along the figure-eight, both barrier strategies. `cargo run --release -p rnmpc-ocp --example robust_cold_starts`
//! prints every window's outcome, an iteration log or a diagnosis.

use rnmpc_ocp::nlp::{BoundMultInitMethod, MuStrategy, PivotPairs, Settings, Solver, Status};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::robot::{robot_ocp, set_window};

fn settings(strategy: MuStrategy) -> Settings {
    Settings {
        tol: 1e-8,
        mu_strategy: strategy,
        ..Settings::default()
    }
}

/// Cold-solves every 8th window of the lap; returns the windows that failed.
fn sweep(scheme: Scheme, strategy: MuStrategy) -> (Vec<(usize, Status)>, usize) {
    sweep_with(scheme, strategy, PivotPairs::default())
}

/// [`sweep`] with the given pivot pairs.
fn sweep_with(
    scheme: Scheme,
    strategy: MuStrategy,
    pairs: PivotPairs,
) -> (Vec<(usize, Status)>, usize) {
    let mut ocp = robot_ocp(scheme);
    set_window(&mut ocp, 0);
    let s = Settings {
        pivot_pairs: pairs,
        ..settings(strategy)
    };
    let mut solver = Solver::new(&ocp, s).unwrap();
    let mut failures = Vec::new();
    let mut iterations = 0;
    for k0 in (0..320).step_by(8) {
        set_window(&mut ocp, k0);
        let sol = solver.solve(&mut ocp, None).unwrap();
        iterations += sol.statistics.iterations;
        if !sol.status.is_success() {
            failures.push((k0, sol.status));
        }
    }
    (failures, iterations)
}

#[test]
fn nominal_cold_starts_all_solve() {
    let (failures, _) = sweep(Scheme::Nominal, MuStrategy::Monotone);
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn robust_cold_starts_monotone() {
    let (failures, iterations) = sweep(Scheme::Robust, MuStrategy::Monotone);
    eprintln!("monotone: failures {failures:?}, {iterations} iterations");
    // Measured: all 40 solve, 468 iterations (docs/solver.md).
    assert!(failures.is_empty(), "{failures:?}");
}

/// Cold-solves with `bound_mult_init_method = mu-based`.
fn sweep_mu_based(strategy: MuStrategy) -> Vec<(usize, Status)> {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 0);
    let mut s = settings(strategy);
    s.bound_mult_init_method = BoundMultInitMethod::MuBased;
    let mut solver = Solver::new(&ocp, s).unwrap();
    let mut failures = Vec::new();
    for k0 in (0..320).step_by(8) {
        set_window(&mut ocp, k0);
        let sol = solver.solve(&mut ocp, None).unwrap();
        if !sol.status.is_success() {
            failures.push((k0, sol.status));
        }
    }
    failures
}

#[test]
fn robust_cold_starts_adaptive_mu_based_bound_multipliers() {
    let failures = sweep_mu_based(MuStrategy::Adaptive);
    eprintln!("adaptive, mu-based z0: failures {failures:?}");
    // Measured: 39 of 40 solve; k0 = 32 ends in a failed restoration (docs/solver.md).
    assert!(40 - failures.len() >= 39, "{failures:?}");
}

#[test]
fn robust_cold_starts_adaptive() {
    let (failures, iterations) = sweep(Scheme::Robust, MuStrategy::Adaptive);
    eprintln!("adaptive: failures {failures:?}, {iterations} iterations");
    // Measured: 39 of 40 solve, 541 iterations; k0 = 32 ends in a failed restoration
    // (docs/solver.md).
    assert!(40 - failures.len() >= 39, "{failures:?}");
}

#[test]
fn robust_cold_starts_adaptive_all_unbounded_pairs() {
    let (failures, iterations) =
        sweep_with(Scheme::Robust, MuStrategy::Adaptive, PivotPairs::Unbounded);
    eprintln!("adaptive, unbounded pairs: failures {failures:?}, {iterations} iterations");
    assert!(failures.is_empty(), "{failures:?}");
}
