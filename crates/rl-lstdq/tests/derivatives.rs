//! The quadratic approximator's derivatives against central finite differences, at
//! random points: `grad_theta Q`, `grad_theta V` (envelope theorem through the policy),
//! and the stationarity of the policy `dQ/du = 0`.

mod common;
use common::{max_abs_diff, problem, rng};
use rand::RngExt;
use rand_distr::StandardNormal;
use rl_lstdq::lqr::QuadraticQ;
use rl_lstdq::{HessianKind, QApproximator};

fn fd_gradient(theta: &[f64], f: impl Fn(&[f64]) -> f64) -> Vec<f64> {
    let h = 1e-6;
    (0..theta.len())
        .map(|i| {
            let (mut p, mut m) = (theta.to_vec(), theta.to_vec());
            p[i] += h;
            m[i] -= h;
            (f(&p) - f(&m)) / (2.0 * h)
        })
        .collect()
}

#[test]
fn gradients_match_finite_differences() {
    let truth = problem(1e-2).true_parameters().unwrap();
    let mut r = rng(17);
    for case in 0..50 {
        let theta: Vec<f64> = truth
            .iter()
            .map(|v| v * (1.0 + 0.2 * r.sample::<f64, _>(StandardNormal)))
            .collect();
        let x: Vec<f64> = (0..2).map(|_| r.sample::<f64, _>(StandardNormal)).collect();
        let u = [r.sample::<f64, _>(StandardNormal)];
        let mut q = QuadraticQ::new(2, 1, 0.9, &theta).unwrap();
        let Ok(v) = q.evaluate_v(&x) else { continue };
        let qe = q.evaluate_q(&x, &u, HessianKind::Exact).unwrap();
        let q_at = |t: &[f64]| {
            QuadraticQ::new(2, 1, 0.9, t)
                .unwrap()
                .evaluate_q(&x, &u, HessianKind::Exact)
                .unwrap()
                .value
        };
        let v_at = |t: &[f64]| {
            QuadraticQ::new(2, 1, 0.9, t)
                .unwrap()
                .evaluate_v(&x)
                .unwrap()
                .value
        };
        let scale = 1.0 + qe.value.abs() + v.value.abs();
        assert!(
            max_abs_diff(&qe.gradient, &fd_gradient(&theta, q_at)) < 1e-7 * scale,
            "case {case}: grad Q"
        );
        assert!(
            max_abs_diff(&v.gradient, &fd_gradient(&theta, v_at)) < 1e-6 * scale,
            "case {case}: grad V"
        );
        // The policy minimises Q: dQ/du = 0 and V = Q(x, pi(x)) <= Q(x, u).
        let h = 1e-5;
        let qu = |du: f64| {
            q.clone()
                .evaluate_q(&x, &[v.action[0] + du], HessianKind::Exact)
                .unwrap()
                .value
        };
        assert!(
            ((qu(h) - qu(-h)) / (2.0 * h)).abs() < 1e-6 * scale,
            "case {case}: dQ/du"
        );
        assert!(v.value <= qe.value + 1e-12 * scale);
        // Q is linear in theta: the exact Hessian is zero.
        assert!(qe.hessian.iter().all(|&h| h == 0.0));
    }
}
