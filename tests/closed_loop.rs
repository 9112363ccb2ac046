//! A closed-loop lap of the nominal NMPC and of the robust NMPC on the real plant (the
//! scenario's seed), warm-started, with every solve's status counted.

use rl_rnmpc::Scenario;
use rl_rnmpc::closed_loop::run_scheme;
use rl_rnmpc::mpc::closed_loop_settings;
use rnmpc_ocp::ocp::Scheme;

#[test]
fn one_lap_of_each_scheme_without_a_solver_failure() {
    let s = Scenario::paper().unwrap();
    let steps = s.reference.lap_steps;
    let mut costs = Vec::new();
    for scheme in [Scheme::Nominal, Scheme::Robust] {
        let r = run_scheme(&s, scheme, &closed_loop_settings(), steps).unwrap();
        assert_eq!(r.statuses.total(), steps, "{scheme:?}: one solve per step");
        assert_eq!(r.statuses.failed, 0, "{scheme:?}: {:?}", r.statuses);
        assert_eq!(r.fallbacks.previous_plan + r.fallbacks.reference_input, 0);
        assert_eq!(r.fallbacks.cold, 1, "only the first step is cold");
        assert_eq!(r.run.laps.len(), 1);
        let lap = r.run.laps[0];
        // Tracking within the bounds: a lap costs far less than the hand-written law's
        // ~300 (which drives through obstacle 3).
        assert!(lap.cost < 40.0, "{scheme:?}: J = {}", lap.cost);
        for step in &r.run.steps {
            assert!((0.0..=1.0).contains(&step.input[0]));
            assert!((-1.0..=1.0).contains(&step.input[1]));
        }
        costs.push((scheme, lap));
    }
    eprintln!("{costs:?}");
}
