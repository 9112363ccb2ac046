//! Switching a workspace between pivot-pair modes (the closed loop's cold solves pair
//! every unbounded variable, its warm solves only the structurally zero diagonals) keeps
//! the other mode's workspace instead of rebuilding it; every solve after a switch is
//! bit for bit the solve of a workspace built in that mode with the same memory of
//! earlier solves.

use rnmpc_ocp::nlp::{MuStrategy, PivotPairs, Settings, Solver};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::robot::{robot_ocp, set_window};

fn settings(pivot_pairs: PivotPairs) -> Settings {
    Settings {
        tol: 1e-8,
        mu_strategy: MuStrategy::Adaptive,
        pivot_pairs,
        ..Settings::default()
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_switched_workspace_solves_as_a_fresh_one_in_that_mode() {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 0);
    let mut switching = Solver::new(&ocp, settings(PivotPairs::ZeroDiagonal)).unwrap();
    let modes = [
        PivotPairs::ZeroDiagonal,
        PivotPairs::Unbounded,
        PivotPairs::ZeroDiagonal,
        PivotPairs::Unbounded,
        PivotPairs::Unbounded,
        PivotPairs::ZeroDiagonal,
    ];
    for (i, &mode) in modes.iter().enumerate() {
        set_window(&mut ocp, 8 * i);
        switching.set_settings(settings(mode)).unwrap();
        let memory = switching.memory();
        let mut fresh = Solver::new(&ocp, settings(mode)).unwrap();
        fresh.restore_memory(&memory);
        let a = switching.solve(&mut ocp, None).unwrap().clone();
        let b = fresh.solve(&mut ocp, None).unwrap().clone();
        assert!(
            a.status.is_success(),
            "window {i} ({mode:?}): {:?}",
            a.status
        );
        assert_eq!(a.status, b.status, "window {i} ({mode:?})");
        assert_eq!(
            a.statistics.iterations, b.statistics.iterations,
            "window {i} ({mode:?})"
        );
        assert_eq!(bits(&a.x), bits(&b.x), "window {i} ({mode:?})");
        assert_eq!(bits(&a.lambda), bits(&b.lambda), "window {i} ({mode:?})");
        assert_eq!(bits(&a.z_l), bits(&b.z_l), "window {i} ({mode:?})");
    }
}
