//! A first look: the robust and nominal NMPC of the shipped scenario solve at the start.

use rl_rnmpc::mpc::{MpcController, closed_loop_settings};
use rnmpc_ocp::ocp::Scheme;
use wmr_sim::Scenario;

#[test]
fn both_schemes_solve_at_the_initial_state() {
    let s = Scenario::paper().unwrap();
    for scheme in [Scheme::Nominal, Scheme::Robust] {
        let mut c = MpcController::new(&s, scheme, &closed_loop_settings()).unwrap();
        let sol = c.solve(&s.initial_state, 0).unwrap().clone();
        eprintln!(
            "{scheme:?}: {:?} f = {} iters {} time {:.3} ms",
            sol.status,
            sol.objective,
            sol.statistics.iterations,
            sol.statistics.time_total * 1e3
        );
        assert!(sol.status.is_success(), "{scheme:?}: {:?}", sol.status);
        let u = c.first_input(&sol);
        eprintln!("u0 = {u:?}");
    }
}
