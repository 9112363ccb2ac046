//! Cold starts of the robust NMPC away from the reference (`docs/ocp.md`, "Cold starts
//! off the reference"). Ahead of the reference the optimum stops the robot (`v = 0`), so
//! `Sigma_1 = 0` and the tightened rows sit where the guarded root's curvature is about
//! `-1e11`; with only the zero diagonals paired, the factorisation of those Newton
//! matrices failed and 23 of 96 such one-off solves did not converge.

use rl_rnmpc::Scenario;
use rl_rnmpc::mpc::{MpcController, Start, closed_loop_settings};
use rnmpc_ocp::nlp::Settings;
use rnmpc_ocp::ocp::Scheme;
use rnmpc_sens::SensitivityOptions;

/// The settings of `rl-rnmpc solve`.
fn solve_settings() -> Settings {
    Settings {
        tol: 1e-10,
        ..closed_loop_settings()
    }
}

/// States where the optimum stops the robot: each plain cold start failed before
/// `PivotPairs::Unbounded` (`MaxIterations` after 3000 iterations, or
/// `RestorationFailed`). The value is checked against the nominal NMPC's: far from the
/// obstacles no tightened row is active and the two NLPs share their optimum.
#[test]
fn robust_cold_starts_ahead_of_the_reference_solve() {
    let s = Scenario::paper().unwrap();
    let cases = [
        ([-0.8, 2.0, 0.0], 0),
        ([-1.0, 1.8, 0.0], 0),
        ([-0.6, 2.3, 0.6435], 0),
    ];
    for (state, k0) in cases {
        let mut robust = MpcController::new(&s, Scheme::Robust, &solve_settings()).unwrap();
        let r = robust.evaluate_v(&state, k0, Start::Cold, None).unwrap();
        assert!(r.status.is_success(), "{state:?}: {:?}", r.status);
        assert!(r.iterations < 40, "{state:?}: {} iterations", r.iterations);
        let mut nominal = MpcController::new(&s, Scheme::Nominal, &solve_settings()).unwrap();
        let n = nominal.evaluate_v(&state, k0, Start::Cold, None).unwrap();
        assert!(n.status.is_success(), "{state:?}: nominal {:?}", n.status);
        eprintln!(
            "{state:?}: robust V = {:.12} u0 = {:?} ({} it), nominal V = {:.12} u0 = {:?}",
            r.value, r.u0, r.iterations, n.value, n.u0
        );
        // The robot waits or creeps; no tightened row is active (every obstacle is a
        // metre or more away), so both NLPs have the same optimum, up to the
        // tolerance: the robust value is the nominal one.
        assert!(r.u0[0] < 0.05 && n.u0[0] < 0.05, "{state:?}");
        let rel = (r.value - n.value).abs() / n.value.abs();
        assert!(
            rel < 1e-8,
            "{state:?}: {} vs {} ({rel:.1e})",
            r.value,
            n.value
        );
        assert!((r.u0[0] - n.u0[0]).abs() < 1e-6 && (r.u0[1] - n.u0[1]).abs() < 1e-6);
    }
}

/// The one-off solve of `rl-rnmpc solve` (cold start, continuation in `eps`, walk along
/// the reference) 0.2 and 0.5 m ahead of, behind, left and right of the reference at
/// three points of the lap, the gradient included, and `Q(s, a)` at the corner
/// `a = (1, -1)` of the input box with its exact Hessian at the 0.5 m states: every one
/// succeeds. (The first case, 0.5 m ahead at `k0 = 240` near the left bend's obstacle,
/// needs the continuation.)
#[test]
fn one_off_solves_off_the_reference_succeed() {
    let s = Scenario::paper().unwrap();
    let reference = s.figure_eight();
    let mut failed = Vec::new();
    let mut total = 0;
    for k0 in [240, 0, 120] {
        let p = reference.state(k0);
        let (c, sn) = (p[2].cos(), p[2].sin());
        for dist in [0.5, 0.2] {
            for (along, across) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
                let state = [
                    p[0] + dist * (along * c - across * sn),
                    p[1] + dist * (along * sn + across * c),
                    p[2],
                ];
                let mut ctl = MpcController::new(&s, Scheme::Robust, &solve_settings()).unwrap();
                let options = SensitivityOptions {
                    paper_hessian: false,
                    primal_dual: false,
                    exact_hessian: false,
                    rows: false,
                };
                let e = ctl
                    .evaluate_one_off(&state, k0, None, Some(options))
                    .unwrap();
                total += 1;
                let gradient_ok = e
                    .sensitivities
                    .as_ref()
                    .is_some_and(|r| r.gradient.iter().all(|g| g.is_finite()));
                if !(e.status.is_success() && gradient_ok && e.value.is_finite()) {
                    failed.push((k0, dist, along, across, None, e.status));
                }
                if dist == 0.5 {
                    // Q(s, a) at a corner of the input box, with the exact Hessian.
                    let a = [1.0, -1.0];
                    let options = SensitivityOptions {
                        exact_hessian: true,
                        ..options
                    };
                    let q = ctl
                        .evaluate_one_off(&state, k0, Some(&a), Some(options))
                        .unwrap();
                    total += 1;
                    let hessian_ok = q
                        .sensitivities
                        .as_ref()
                        .is_some_and(|r| r.exact_hessian.iter().all(|h| h.is_finite()));
                    if !(q.status.is_success() && hessian_ok && q.u0 == a) {
                        failed.push((k0, dist, along, across, Some(a), q.status));
                    }
                }
            }
        }
    }
    assert!(
        failed.is_empty(),
        "{} of {total} failed: {failed:?}",
        failed.len()
    );
}
