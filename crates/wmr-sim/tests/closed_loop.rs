//! The plant driven by the hand-written tracking law.

mod common;

use common::Robot;
use wmr_sim::closed_loop::run;
use wmr_sim::controller::KanayamaController;

#[test]
fn without_noise_the_tracking_law_follows_the_figure_eight() {
    let mut s = Robot::paper();
    s.noise.std_d1 = 0.0;
    s.noise.std_d2 = 0.0;
    let reference = s.figure_eight();
    let ctrl = KanayamaController::new(s.input_bounds.lower, s.input_bounds.upper);
    let out = run(&s.track(), 640, |k, x| {
        ctrl.control(x, &reference.state(k), &reference.input(k))
    });
    assert_eq!(out.laps.len(), 2);
    // Starting on the path with heading 0 instead of atan2(3, 4): a transient, then
    // tracking to within a few centimetres.
    let last = &out.steps[600];
    let r = reference.state(600);
    let err = (last.state[0] - r[0]).hypot(last.state[1] - r[1]);
    assert!(err < 0.05, "position error {err}");
    assert!(out.laps[1].cost < out.laps[0].cost);
}

#[test]
fn with_noise_runs_are_reproducible_and_inputs_stay_in_bounds() {
    let s = Robot::paper();
    let reference = s.figure_eight();
    let ctrl = KanayamaController::new(s.input_bounds.lower, s.input_bounds.upper);
    let a = run(&s.track(), 320, |k, x| {
        ctrl.control(x, &reference.state(k), &reference.input(k))
    });
    let b = run(&s.track(), 320, |k, x| {
        ctrl.control(x, &reference.state(k), &reference.input(k))
    });
    assert_eq!(a, b);
    for r in &a.steps {
        assert!((0.0..=1.0).contains(&r.input[0]) && (-1.0..=1.0).contains(&r.input[1]));
    }
    // Common random numbers: the disturbance sequence does not depend on the controller.
    let c = run(&s.track(), 320, |_, _| [0.3, 0.0]);
    let da: Vec<_> = a.steps.iter().map(|r| r.disturbance).collect();
    let dc: Vec<_> = c.steps.iter().map(|r| r.disturbance).collect();
    assert_eq!(da, dc);
    assert_eq!(a.laps.len(), 1);
    let total: f64 = a.steps.iter().map(|r| r.cost).sum();
    assert!((a.laps[0].cost - total).abs() < 1e-9 * total);
}
