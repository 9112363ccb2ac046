//! A first look: the robust and nominal NMPC of the shipped scenario solve at the start.

use rl_rnmpc::Scenario;
use rl_rnmpc::mpc::{MpcController, Start, closed_loop_settings};
use rnmpc_ocp::ocp::Scheme;

#[test]
fn both_schemes_solve_at_the_initial_state() {
    let s = Scenario::paper().unwrap();
    for scheme in [Scheme::Nominal, Scheme::Robust] {
        let mut c = MpcController::new(&s, scheme, &closed_loop_settings()).unwrap();
        c.evaluate_v(&s.initial_state, 0, Start::Cold, None)
            .unwrap();
        let sol = c.last_policy_solution().clone();
        eprintln!(
            "{scheme:?}: {:?} f = {} iters {} time {:.3} ms",
            sol.status,
            sol.objective,
            sol.statistics.iterations,
            sol.statistics.time_total * 1e3
        );
        assert!(sol.status.is_success(), "{scheme:?}: {:?}", sol.status);
        let st = &sol.statistics;
        eprintln!(
            "  eval {:.3} ms, factor {:.3} ms, other {:.3} ms; evals: f {} g {} c {} j {} h {}; factorizations {}",
            st.time_evaluation * 1e3,
            st.time_factorization * 1e3,
            st.time_other * 1e3,
            st.objective_evaluations,
            st.gradient_evaluations,
            st.constraint_evaluations,
            st.jacobian_evaluations,
            st.hessian_evaluations,
            st.factorizations
        );
        let u = c.ocp().first_input(&sol.x).to_vec();
        eprintln!("u0 = {u:?}");
    }
}
