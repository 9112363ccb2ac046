//! Cold starts of the robot's robust NMPC NLP (the shipped scenario's data, N = 15)
//! along the figure-eight, both barrier strategies, and the final KKT system at a
//! converged point. `cargo run --release -p rnmpc-ocp --example robust_cold_starts`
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

/// The final KKT system at converged robust OCP points: `solve_kkt` succeeds with a
/// relative residual below 1e-12 and its solution matches `K v` of `final_kkt_matrix`.
#[test]
fn final_kkt_system_is_solvable_at_converged_points() {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 0);
    let mut solver = Solver::new(&ocp, settings(MuStrategy::Monotone)).unwrap();
    let (n, m) = (
        rnmpc_ocp::nlp::Nlp::num_variables(&ocp),
        rnmpc_ocp::nlp::Nlp::num_constraints(&ocp),
    );
    let mut checked = 0;
    for k0 in [0, 8, 16, 48, 96, 160] {
        set_window(&mut ocp, k0);
        let status = solver.solve(&mut ocp, None).unwrap().status;
        if !status.is_success() {
            continue;
        }
        checked += 1;
        // a right-hand side with entries of different sizes
        let r_x0: Vec<f64> = (0..n).map(|j| ((j * 7 % 11) as f64 - 5.0) * 0.3).collect();
        let r_g0: Vec<f64> = (0..m).map(|i| ((i * 5 % 13) as f64 - 6.0) * 0.1).collect();
        let (mut r_x, mut r_g) = (r_x0.clone(), r_g0.clone());
        let rel = solver
            .solve_kkt(&mut r_x, &mut r_g)
            .unwrap_or_else(|e| panic!("k0 {k0}: {e}"));
        let k = solver.final_kkt_matrix().unwrap();
        let v: Vec<f64> = k
            .free_variables
            .iter()
            .map(|&j| r_x[j])
            .chain(k.active_rows.iter().map(|&i| r_g[i]))
            .collect();
        let b: Vec<f64> = k
            .free_variables
            .iter()
            .map(|&j| r_x0[j])
            .chain(k.active_rows.iter().map(|&i| r_g0[i]))
            .collect();
        let mut kv = vec![0.0; k.dim];
        k.multiply(&v, &mut kv);
        let k_norm = {
            let mut rs = vec![0.0f64; k.dim];
            for c in 0..k.dim {
                for p in k.col_ptr[c]..k.col_ptr[c + 1] {
                    let r = k.row_idx[p];
                    rs[r] += k.values[p].abs();
                    if r != c {
                        rs[c] += k.values[p].abs();
                    }
                }
            }
            rs.iter().fold(0.0f64, |a, &x| a.max(x))
        };
        let inf = |x: &[f64]| x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let r: Vec<f64> = b.iter().zip(&kv).map(|(b, kv)| b - kv).collect();
        let normwise = inf(&r) / (inf(&b) + k_norm * inf(&v));
        let plain = inf(&r) / inf(&b);
        eprintln!(
            "k0 {k0}: solve_kkt backward error {rel:.2e}, normwise {normwise:.2e}, \
             ||b - Kv|| / ||b|| {plain:.2e}, ||K|| {k_norm:.2e}"
        );
        assert!(plain < 1e-10, "k0 {k0}: {plain}");
        assert!(rel < 1e-12, "k0 {k0}: {rel}");
        assert!(normwise < 1e-12, "k0 {k0}: {normwise}");
    }
    assert!(checked >= 4);
}
