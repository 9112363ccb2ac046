//! The baseline cost and the lap bookkeeping.

mod common;

use common::Robot;
use wmr_sim::laps::LapRecorder;

#[test]
fn baseline_cost_adds_weighted_violations_only_inside_obstacles() {
    let s = Robot::paper();
    let l = s.baseline_cost();
    let (x_ref, u_ref) = ([0.0, 0.0, 0.0], [0.0, 0.0]);
    // Far from every obstacle: the tracking cost only.
    let x = [0.5, -0.5, 0.1];
    let a = [0.3, 0.2];
    let tracking = 10.0 * 0.25 + 10.0 * 0.25 + 0.01 + 0.09 + 0.04;
    assert!((l.eval(&x, &a, &x_ref, &u_ref) - tracking).abs() < 1e-12);
    // At the centre of obstacle 3, h = 1: penalty w_3 * 1 = 30.
    let x = [1.83, 3.60, 0.0];
    let base = 10.0 * 1.83f64.powi(2) + 10.0 * 3.6f64.powi(2);
    assert!((l.eval(&x, &[0.0, 0.0], &x_ref, &u_ref) - base - 30.0).abs() < 1e-10);
    let h = l.constraint_values(&x);
    assert!((h[2] - 1.0).abs() < 1e-15 && h[0] < 0.0 && h[1] < 0.0);
}

#[test]
fn laps_close_every_320_steps_with_their_sums() {
    let mut r = LapRecorder::new(320);
    let mut done = Vec::new();
    for k in 0..700 {
        let h = if k == 5 { [0.2, -1.0] } else { [-0.5, -0.3] };
        if let Some(lap) = r.record(1.0 + k as f64 % 2.0, &h) {
            done.push(lap);
        }
    }
    assert_eq!(done.len(), 2);
    assert_eq!(r.laps(), &done[..]);
    assert_eq!(r.steps_in_current_lap(), 60);
    assert_eq!(done[0].cost, 320.0 + 160.0);
    assert_eq!(done[0].violation_steps, 1);
    assert_eq!(done[0].max_violation, 0.2);
    assert_eq!(done[0].min_clearance, -0.2);
    assert_eq!(done[1].lap, 1);
    assert_eq!(done[1].violation_steps, 0);
    assert_eq!(done[1].min_clearance, 0.3);
}

#[test]
fn a_resumed_lap_recorder_continues_the_laps() {
    let mut straight = LapRecorder::new(3);
    let costs = [1.0, 2.0, 0.5, 4.0, 0.25, 8.0, 1.5];
    for c in &costs[..4] {
        straight.record(*c, &[-1.0, 0.5]);
    }
    let mut resumed = LapRecorder::resume(
        straight.lap_steps(),
        straight.laps().to_vec(),
        *straight.current_lap(),
        straight.steps_in_current_lap(),
    )
    .unwrap();
    for c in &costs[4..] {
        assert_eq!(straight.record(*c, &[-2.0]), resumed.record(*c, &[-2.0]));
    }
    assert_eq!(straight.laps(), resumed.laps());
    assert_eq!(straight.current_lap(), resumed.current_lap());
    // Parts that do not fit together.
    let lap = *straight.current_lap();
    assert!(LapRecorder::resume(3, Vec::new(), lap, 0).is_none());
    assert!(LapRecorder::resume(3, straight.laps().to_vec(), lap, 3).is_none());
}
