//! `rl-rnmpc solve`'s report: a converged `V` solve carries the policy's sensitivities,
//! a `Q` solve none, and a solve that does not converge reports no value at all.

use rl_rnmpc::solve::{SolveOptions, solve};
use rnmpc_ocp::ocp::Scheme;

fn options(state: [f64; 3], action: Option<[f64; 2]>) -> SolveOptions {
    SolveOptions {
        scenario: None,
        state,
        k0: 0,
        theta: None,
        action,
        scheme: Scheme::Robust,
        margin: None,
        hessian: None,
    }
}

#[test]
fn a_converged_v_solve_reports_the_policy_sensitivities() {
    let r = solve(&options([-1.0, 2.0, 0.0], None)).expect("solve");
    assert_eq!(r.status, "Solved");
    assert!(r.value.is_some_and(f64::is_finite));
    let g = r.gradient.expect("gradient");
    assert_eq!(g.len(), 75);
    let dpi = r.dpi_dtheta.expect("dpi/dtheta");
    assert_eq!(dpi.len(), 2);
    assert!(dpi.iter().all(|row| row.len() == 75));
    let ds = r.dpi_ds.expect("dpi/ds");
    assert_eq!(ds.len(), 2);
    assert!(ds.iter().all(|row| row.len() == 3));
    // At the start omega sits on its upper bound: it does not move with the state.
    let u0 = r.u0.expect("u0");
    assert!((u0[1] - 1.0).abs() < 1e-6, "{u0:?}");
    assert!(ds[1].iter().all(|d| d.abs() < 1e-6), "{ds:?}");
    assert!(ds[0].iter().any(|d| d.abs() > 0.1), "{ds:?}");
}

#[test]
fn a_q_solve_has_no_policy_sensitivities() {
    let r = solve(&options([-1.0, 2.0, 0.0], Some([0.3, 0.5]))).expect("solve");
    assert_eq!(r.status, "Solved");
    assert_eq!(r.u0, Some([0.3, 0.5]));
    assert!(r.dpi_dtheta.is_none() && r.dpi_ds.is_none());
    assert!(r.gradient.is_some());
}

#[test]
fn a_failed_solve_reports_no_value() {
    let r = solve(&options([1e300, 2.0, 0.0], None)).expect("a report, not an error");
    assert_ne!(r.status, "Solved");
    assert!(r.value.is_none() && r.u0.is_none() && r.gradient.is_none());
    assert!(r.dpi_dtheta.is_none() && r.dpi_ds.is_none());
    let json = serde_json::to_string(&r).expect("json");
    assert!(json.contains("\"value\":null") && json.contains("\"gradient\":null"));
}

#[test]
fn a_reference_index_of_any_size_is_the_same_point_of_the_lap() {
    // The reference is periodic with 320 samples per lap: an index far beyond any float's
    // exact integer range, or at the end of usize (where k0 + k would wrap), is the
    // same point of the lap as its remainder, bit for bit.
    let at = |k0: usize| {
        let mut o = options([-0.9, 2.1, 0.3], None);
        o.k0 = k0;
        solve(&o).expect("solve")
    };
    let lap = 320;
    let base = at(7);
    assert_eq!(base.status, "Solved");
    let huge = 7 + lap * 9_375_000_000_000; // about 3e15
    let max = usize::MAX - usize::MAX % lap + 7 - lap; // usize::MAX rounded down into the lap
    assert_eq!(max % lap, 7);
    for k0 in [7 + lap, huge, max, usize::MAX] {
        let r = at(k0);
        if k0 % lap == 7 {
            assert_eq!(
                r.value.map(f64::to_bits),
                base.value.map(f64::to_bits),
                "{k0}"
            );
            assert_eq!(r.u0, base.u0, "{k0}");
        } else {
            assert_eq!(r.status, "Solved", "k0 = usize::MAX");
        }
    }
}
