//! The RK4 combinator on the unicycle: fourth-order convergence, exact straight lines,
//! circles for constant inputs.

use rnmpc_model::unicycle::{DisturbedUnicycle, Unicycle};
use rnmpc_model::{Dynamics, Rk4};

/// Exact unicycle solution for constant `v`, `omega != 0` (a circle).
fn exact(x0: [f64; 3], v: f64, w: f64, t: f64) -> [f64; 3] {
    let psi = x0[2] + w * t;
    [
        x0[0] + v / w * (psi.sin() - x0[2].sin()),
        x0[1] - v / w * (psi.cos() - x0[2].cos()),
        psi,
    ]
}

fn integrate(steps: usize, horizon: f64, x0: [f64; 3], u: [f64; 2]) -> [f64; 3] {
    let model = Rk4::new(Unicycle, horizon / steps as f64);
    let mut x = x0;
    let mut next = [0.0; 3];
    for _ in 0..steps {
        model.next_state(&x, &u, &[], &mut next);
        x = next;
    }
    x
}

fn error(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter()
        .zip(&b)
        .map(|(p, q)| (p - q).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn global_error_falls_sixteen_fold_when_the_step_halves() {
    let (x0, u, t) = ([0.3, -0.2, 0.4], [0.8, 0.9], 8.0);
    let truth = exact(x0, u[0], u[1], t);
    let errors: Vec<f64> = [10, 20, 40, 80]
        .iter()
        .map(|&n| error(integrate(n, t, x0, u), truth))
        .collect();
    for pair in errors.windows(2) {
        let ratio = pair[0] / pair[1];
        assert!(
            (14.0..18.5).contains(&ratio),
            "ratio {ratio}, errors {errors:?}"
        );
    }
}

#[test]
fn zero_turn_rate_gives_an_exact_straight_line() {
    let x0 = [1.0, 2.0, 0.7];
    let x = integrate(37, 7.4, x0, [0.6, 0.0]);
    let d = 0.6 * 7.4;
    assert!((x[0] - (1.0 + d * 0.7f64.cos())).abs() < 1e-12);
    assert!((x[1] - (2.0 + d * 0.7f64.sin())).abs() < 1e-12);
    assert_eq!(x[2], 0.7);
}

#[test]
fn constant_inputs_stay_on_the_circle() {
    let (x0, v, w): ([f64; 3], f64, f64) = ([0.0, 0.0, 0.0], 0.5, 0.4);
    let (cx, cy, r) = (0.0, v / w, v / w);
    let model = Rk4::new(Unicycle, 0.2);
    let mut x = x0;
    let mut next = [0.0; 3];
    for k in 1..=500 {
        model.next_state(&x, &[v, w], &[], &mut next);
        x = next;
        let radius = ((x[0] - cx).powi(2) + (x[1] - cy).powi(2)).sqrt();
        // RK4 drifts off the circle by O(h^4) per unit time: tiny at h = 0.2, w = 0.4.
        assert!(
            (radius - r).abs() < 1e-5,
            "step {k}: radius {radius} vs {r}"
        );
        assert!((x[2] - w * 0.2 * k as f64).abs() < 1e-12);
    }
}

#[test]
fn disturbed_model_at_zero_disturbance_is_the_rk4_step() {
    let m = DisturbedUnicycle::new(0.2);
    let r = Rk4::new(Unicycle, 0.2);
    let (x, u) = ([0.1, 0.2, 0.3], [0.7, -0.4]);
    let (mut a, mut b) = ([0.0f64; 3], [0.0f64; 3]);
    m.next_state(&x, &u, &[0.0, 0.0, 0.0], &mut a);
    r.next_state(&x, &u, &[], &mut b);
    close(a, b);
    // d_c enters the heading directly, scaled by Ts v; d_a the speed, d_b the turn rate.
    m.next_state(&x, &u, &[0.0, 0.0, 0.5], &mut a);
    assert!((a[2] - (b[2] + 0.2 * 0.7 * 0.5)).abs() < 1e-15);
    close([a[0], a[1], 0.0], [b[0], b[1], 0.0]);
    m.next_state(&x, &u, &[0.5, 0.0, 0.0], &mut a);
    r.next_state(&x, &[0.7 * 1.5, -0.4], &[], &mut b);
    close(a, b);
}

fn close(a: [f64; 3], b: [f64; 3]) {
    for i in 0..3 {
        assert!((a[i] - b[i]).abs() < 1e-15, "{a:?} vs {b:?}");
    }
}

#[test]
fn the_closed_form_step_is_the_rk4_step() {
    let m = DisturbedUnicycle::new(0.2);
    let mut seed = 1u64;
    let mut next = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 4.0 - 2.0
    };
    for _ in 0..200 {
        let x = [next(), next(), next()];
        let u = [next(), next()];
        let d = [next(), next(), next()];
        let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
        m.next_state(&x, &u, &d, &mut a);
        m.next_state_rk4(&x, &u, &d, &mut b);
        for i in 0..3 {
            assert!((a[i] - b[i]).abs() < 1e-14, "{a:?} vs {b:?}");
        }
    }
}
