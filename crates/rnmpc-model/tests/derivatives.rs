//! Every AD derivative of the model layer against central finite differences, on random
//! points (proptest), the nested third-order case of the covariance propagation included.

use proptest::prelude::*;
use rnmpc_model::ad::{
    ConstraintsFn, ScalarFunction, StackedDynamics, StageCostFn, TerminalCostFn, VectorFunction,
    WeightedSum, dynamics_jacobians, gradient, hessian, jacobian,
};
use rnmpc_model::covariance::{CovariancePropagation, packed_len};
use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_model::{Dynamics, InequalityConstraints};

const FD_STEP: f64 = 1e-6;

/// Central differences of a vector function: row-major `m x n`.
fn fd_jacobian<F: VectorFunction>(f: &F, z: &[f64]) -> Vec<f64> {
    let (n, m) = (f.input_dim(), f.output_dim());
    let mut jac = vec![0.0; m * n];
    let (mut plus, mut minus) = (vec![0.0; m], vec![0.0; m]);
    for j in 0..n {
        let mut zp = z.to_vec();
        let mut zm = z.to_vec();
        zp[j] += FD_STEP;
        zm[j] -= FD_STEP;
        f.eval(&zp, &mut plus);
        f.eval(&zm, &mut minus);
        for i in 0..m {
            jac[i * n + j] = (plus[i] - minus[i]) / (2.0 * FD_STEP);
        }
    }
    jac
}

/// Central differences of the AD gradient: the Hessian, row-major.
fn fd_hessian_of_gradient<F: ScalarFunction>(f: &F, z: &[f64]) -> Vec<f64> {
    let n = f.input_dim();
    let mut hess = vec![0.0; n * n];
    let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
    for j in 0..n {
        let mut zp = z.to_vec();
        let mut zm = z.to_vec();
        zp[j] += FD_STEP;
        zm[j] -= FD_STEP;
        gradient(f, zp.as_slice(), &mut gp);
        gradient(f, zm.as_slice(), &mut gm);
        for i in 0..n {
            hess[i * n + j] = (gp[i] - gm[i]) / (2.0 * FD_STEP);
        }
    }
    hess
}

fn fd_gradient<F: ScalarFunction>(f: &F, z: &[f64]) -> Vec<f64> {
    (0..f.input_dim())
        .map(|j| {
            let mut zp = z.to_vec();
            let mut zm = z.to_vec();
            zp[j] += FD_STEP;
            zm[j] -= FD_STEP;
            (f.eval(zp.as_slice()) - f.eval(zm.as_slice())) / (2.0 * FD_STEP)
        })
        .collect()
}

fn assert_close(what: &str, ad: &[f64], fd: &[f64], rel: f64) {
    assert_eq!(ad.len(), fd.len());
    let scale = fd.iter().fold(1.0_f64, |a, v| a.max(v.abs()));
    for (k, (a, f)) in ad.iter().zip(fd).enumerate() {
        assert!(
            (a - f).abs() <= rel * scale,
            "{what}[{k}]: AD {a} vs FD {f} (scale {scale})"
        );
    }
}

fn vector(len: usize, lo: f64, hi: f64) -> impl Strategy<Value = Vec<f64>> {
    prop::collection::vec(lo..hi, len)
}

fn model() -> DisturbedUnicycle {
    DisturbedUnicycle::new(0.2)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn dynamics_jacobian_matches_fd(z in vector(8, -2.0, 2.0)) {
        let m = model();
        let f = StackedDynamics { model: &m };
        let mut value = vec![0.0; 3];
        let mut jac = vec![0.0; 24];
        jacobian(&f, z.as_slice(), &mut value, &mut jac);
        assert_close("df/dz", &jac, &fd_jacobian(&f, &z), 1e-7);
    }

    /// The unicycle's hand-written Jacobians against the AD default.
    #[test]
    fn hand_written_jacobians_match_ad(z in vector(8, -2.0, 2.0)) {
        let m = model();
        let (x, u, d) = (&z[..3], &z[3..5], &z[5..]);
        let (mut xn, mut jx, mut ju, mut jd) = ([0.0; 3], [0.0; 9], [0.0; 6], [0.0; 9]);
        m.jacobians(x, u, d, &mut xn, &mut jx, &mut ju, &mut jd);
        let (mut xa, mut ax, mut au, mut ad_) = ([0.0; 3], [0.0; 9], [0.0; 6], [0.0; 9]);
        dynamics_jacobians(&m, x, u, d, &mut xa, &mut ax, &mut au, &mut ad_);
        assert_close("f", &xn, &xa, 1e-14);
        assert_close("df/dx", &jx, &ax, 1e-13);
        assert_close("df/du", &ju, &au, 1e-13);
        assert_close("df/dd", &jd, &ad_, 1e-13);
    }

    #[test]
    fn dynamics_weighted_hessian_matches_fd(z in vector(8, -2.0, 2.0), w in vector(3, -3.0, 3.0)) {
        let m = model();
        let f = StackedDynamics { model: &m };
        let phi = WeightedSum { function: &f, weights: &w };
        let (mut g, mut h) = (vec![0.0; 8], vec![0.0; 64]);
        let value = hessian(&phi, z.as_slice(), &mut g, &mut h);
        assert_close("grad w'f", &g, &fd_gradient(&phi, &z), 1e-7);
        assert_close("hess w'f", &h, &fd_hessian_of_gradient(&phi, &z), 1e-6);
        prop_assert!((value - phi.eval(z.as_slice())).abs() < 1e-14);
    }

    #[test]
    fn stage_and_terminal_cost_derivatives_match_fd(
        z in vector(5, -3.0, 3.0), r in vector(5, -3.0, 3.0)
    ) {
        let cost = QuadraticTracking { state_weights: vec![10.0, 10.0, 1.0], input_weights: vec![1.0, 2.0] };
        let l = StageCostFn { cost: &cost, x_ref: &r[..3], u_ref: &r[3..] };
        let (mut g, mut h) = (vec![0.0; 5], vec![0.0; 25]);
        hessian(&l, z.as_slice(), &mut g, &mut h);
        assert_close("grad l", &g, &fd_gradient(&l, &z), 1e-7);
        assert_close("hess l", &h, &fd_hessian_of_gradient(&l, &z), 1e-6);
        // The state block is the constant 2Q the robust cost modification uses.
        let q2 = cost.state_hessian();
        for i in 0..3 { for j in 0..3 { prop_assert!((h[i * 5 + j] - q2[i * 3 + j]).abs() < 1e-12); } }

        let term = QuadraticTerminal { weights: vec![10.0, 10.0, 1.0] };
        let t = TerminalCostFn { cost: &term, x_ref: &r[..3] };
        let (mut g, mut h) = (vec![0.0; 3], vec![0.0; 9]);
        hessian(&t, &z[..3], &mut g, &mut h);
        assert_close("grad T", &g, &fd_gradient(&t, &z[..3]), 1e-7);
        assert_close("hess T", &h, &fd_hessian_of_gradient(&t, &z[..3]), 1e-6);
    }

    #[test]
    fn obstacle_derivatives_match_fd(z in vector(5, -6.0, 6.0), w in vector(3, -3.0, 3.0)) {
        let obs = EllipticObstacles { obstacles: vec![
            EllipticObstacle { center: [3.26, 2.0], radii: [0.25, 0.6] },
            EllipticObstacle { center: [-5.24, 2.1], radii: [0.22, 0.5] },
            EllipticObstacle { center: [1.83, 3.6], radii: [0.5, 0.25] },
        ]};
        let h = ConstraintsFn { constraints: &obs, nx: 3, nu: 2 };
        let (mut value, mut jac) = (vec![0.0; 3], vec![0.0; 15]);
        jacobian(&h, z.as_slice(), &mut value, &mut jac);
        assert_close("dh/dz", &jac, &fd_jacobian(&h, &z), 1e-7);
        for (j, ob) in obs.obstacles.iter().enumerate() {
            let g = ob.gradient(z[0], z[1]);
            assert_close("closed-form grad h", &jac[j * 5..j * 5 + 3], &g, 1e-12);
        }
        // The hand-written Jacobians against AD.
        let (mut hv, mut hx, mut hu) = (vec![0.0; 3], vec![0.0; 9], vec![0.0; 6]);
        obs.jacobians(&z[..3], &z[3..], &mut hv, &mut hx, &mut hu);
        assert_close("h", &hv, &value, 1e-15);
        for j in 0..3 {
            assert_close("dh/dx", &hx[j * 3..j * 3 + 3], &jac[j * 5..j * 5 + 3], 1e-14);
            assert_close("dh/du", &hu[j * 2..j * 2 + 2], &jac[j * 5 + 3..j * 5 + 5], 1e-14);
        }
        let phi = WeightedSum { function: &h, weights: &w };
        let (mut g, mut hh) = (vec![0.0; 5], vec![0.0; 25]);
        hessian(&phi, z.as_slice(), &mut g, &mut hh);
        assert_close("hess w'h", &hh, &fd_hessian_of_gradient(&phi, &z), 1e-6);
    }

    /// The nested case: `Sigma+ = A Sigma A' + B Lambda B'` uses `df/dx`, so its
    /// Hessian holds third derivatives of `f`.
    #[test]
    fn covariance_propagation_derivatives_match_fd(
        xud in vector(8, -1.5, 1.5),
        sig in vector(6, -0.5, 0.5),
        lam in vector(6, -0.5, 0.5),
        gain in vector(6, -2.0, 2.0),
        w in vector(6, -2.0, 2.0),
    ) {
        let m = model();
        let f = CovariancePropagation { model: &m, gain: &gain };
        let n = f.input_dim();
        prop_assert_eq!(n, 8 + 6 + 6);
        prop_assert_eq!(f.output_dim(), packed_len(3));
        let z: Vec<f64> = xud.iter().chain(&sig).chain(&lam).copied().collect();
        let (mut value, mut jac) = (vec![0.0; 6], vec![0.0; 6 * n]);
        jacobian(&f, z.as_slice(), &mut value, &mut jac);
        assert_close("dSigma+/dz", &jac, &fd_jacobian(&f, &z), 1e-6);
        let phi = WeightedSum { function: &f, weights: &w };
        let (mut g, mut h) = (vec![0.0; n], vec![0.0; n * n]);
        hessian(&phi, z.as_slice(), &mut g, &mut h);
        assert_close("grad w'Sigma+", &g, &fd_gradient(&phi, &z), 1e-6);
        assert_close("hess w'Sigma+", &h, &fd_hessian_of_gradient(&phi, &z), 1e-6);
        // Symmetric, and linear in (Sigma, Lambda): that block of the Hessian is zero.
        for i in 0..n { for j in 0..n { prop_assert_eq!(h[i * n + j], h[j * n + i]); } }
        for i in 8..n { for j in 8..n { prop_assert!(h[i * n + j].abs() < 1e-12); } }
    }
}
