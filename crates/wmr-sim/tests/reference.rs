//! The figure-eight reference: closure, continuous heading, analytic derivatives.

mod common;

use common::Robot;
use std::f64::consts::PI;

use wmr_sim::reference::FigureEight;

fn reference() -> FigureEight {
    Robot::paper().figure_eight()
}

#[test]
fn one_lap_is_320_steps_of_64_seconds() {
    let r = reference();
    assert_eq!(r.lap_steps, 320);
    assert!((r.lap_time() - 64.0).abs() < 1e-12);
}

#[test]
fn the_reference_closes_after_one_lap() {
    let r = reference();
    for k in [0, 1, 77, 160, 319] {
        let (a, b) = (r.state(k), r.state(k + 320));
        for i in 0..3 {
            assert!(
                (a[i] - b[i]).abs() < 1e-9,
                "k = {k}, component {i}: {a:?} vs {b:?}"
            );
        }
        let (ua, ub) = (r.input(k), r.input(k + 320));
        assert!((ua[0] - ub[0]).abs() < 1e-12 && (ua[1] - ub[1]).abs() < 1e-12);
    }
    assert_eq!(r.state(0)[0], -1.0);
    assert_eq!(r.state(0)[1], 2.0);
}

#[test]
fn heading_starts_on_the_spec_branch_and_is_continuous() {
    let r = reference();
    assert!((r.state(0)[2] - 3f64.atan2(4.0)).abs() < 1e-15);
    // Continuity on a fine grid (1000 points per step): no jump of 2 pi anywhere.
    let t_lap = r.lap_time();
    let n = 320_000;
    let mut prev = r.state_at(0.0)[2];
    let mut max_jump: f64 = 0.0;
    for i in 1..=n {
        let psi = r.state_at(t_lap * i as f64 / n as f64)[2];
        max_jump = max_jump.max((psi - prev).abs());
        prev = psi;
    }
    assert!(max_jump < 1e-3, "largest heading jump {max_jump}");
}

#[test]
fn heading_matches_atan2_modulo_two_pi() {
    let r = reference();
    let h = 1e-6;
    for k in 0..640 {
        let t = k as f64 * r.sampling_time;
        let (p0, p1) = (r.state_at(t - h), r.state_at(t + h));
        let tangent = (p1[1] - p0[1]).atan2(p1[0] - p0[0]);
        let diff = (r.state_at(t)[2] - tangent).rem_euclid(2.0 * PI);
        let diff = diff.min(2.0 * PI - diff);
        assert!(diff < 1e-8, "k = {k}: heading off the tangent by {diff}");
    }
}

#[test]
fn speed_and_turn_rate_match_numerical_derivatives() {
    let r = reference();
    let h = 1e-5;
    for k in 0..320 {
        let t = k as f64 * r.sampling_time;
        let (a, b) = (r.state_at(t - h), r.state_at(t + h));
        let speed = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() / (2.0 * h);
        let rate = (b[2] - a[2]) / (2.0 * h);
        let [v, w] = r.input_at(t);
        assert!((v - speed).abs() < 1e-8, "k = {k}: v {v} vs {speed}");
        assert!((w - rate).abs() < 1e-7, "k = {k}: omega {w} vs {rate}");
        // Inside the input bounds of the scenario.
        assert!(v > 0.0 && v <= 1.0 && w.abs() <= 1.0);
    }
}

#[test]
fn an_index_is_reduced_modulo_the_lap_exactly() {
    let r = reference();
    for k in [0usize, 5, 319] {
        for laps in [1usize, 1000, 9_375_000_000_000, usize::MAX / 320 - 1] {
            let far = k + 320 * laps;
            assert_eq!(r.state(far), r.state(k), "k = {k}, laps = {laps}");
            assert_eq!(r.input(far), r.input(k), "k = {k}, laps = {laps}");
        }
    }
    // A window from any start cannot overflow and wraps into the lap.
    assert_eq!(r.index(usize::MAX, 15), (usize::MAX % 320 + 15) % 320);
    assert_eq!(r.index(310, 15), 5);
    assert_eq!(r.time_of(325), 5.0 * r.sampling_time);
}
