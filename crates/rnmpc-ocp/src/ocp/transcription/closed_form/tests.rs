//! Tests of the closed-form stage derivatives against AD, and the test OCPs the
//! parameter derivatives' tests share.

use super::super::{OcpModel, RobustOcp};
use super::*;
use crate::ocp::{FeedbackGain, Margin, OcpConfig, Scheme};
use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;

/// The interior stages' patterns taken from stage 1 are those a probe of every
/// stage finds (robust and nominal schemes), and so are the whole OCP's structures.
#[test]
fn interior_stages_share_stage_one_patterns() {
    for scheme in [Scheme::Robust, Scheme::Nominal] {
        let fast = robot_ocp_of(scheme);
        let mut full = fast.clone();
        full.probe_sparsity(false);
        full.build_structures();
        assert_eq!(fast.core.patterns.len(), full.core.patterns.len());
        for (k, (a, b)) in fast
            .core
            .patterns
            .iter()
            .zip(&full.core.patterns)
            .enumerate()
        {
            assert!(a == b, "{scheme:?}: stage {k}");
        }
        assert_eq!(fast.jac_rows, full.jac_rows);
        assert_eq!(fast.jac_cols, full.jac_cols);
        assert_eq!(fast.hess_rows, full.hess_rows);
        assert_eq!(fast.hess_cols, full.hess_cols);
    }
}

/// The robot's jet passes give the `Dual64` and `HyperDual64` passes' numbers bit for
/// bit, and the cache returns them for the same inputs and recomputes them for others.
#[test]
fn jet_passes_equal_dual_passes_and_the_cache_follows_the_inputs() {
    let ocp = robot_ocp();
    let c = &ocp.core;
    let l = &c.layout;
    let mut p = Buf::new();
    for k in 0..=l.horizon {
        c.stage_params(k, &mut p);
        let ny = c.y_len(k);
        let y: Vec<f64> = (0..ny)
            .map(|i| 0.3 + 0.17 * i as f64 - 0.05 * k as f64)
            .collect();
        let po = StageParameters::new(l.nx, l.nd);
        let dynamics = DynamicsOutputs {
            core: c,
            d: &p[po.dbar..po.dbar + l.nd],
        };
        let constraints = ConstraintOutputs { core: c, k };
        let pat = &c.patterns[k];
        let mut cases: Vec<(usize, &[usize])> = vec![(2 * k, &pat.constraint_dirs)];
        if k < l.horizon {
            cases.push((2 * k + 1, &pat.dynamics_dirs));
        }
        for (slot, dirs) in cases {
            let (s, len) = if slot % 2 == 0 {
                (dirs.len(), constraints.len())
            } else {
                (dirs.len(), dynamics.len())
            };
            assert!(
                (1..=4).contains(&s),
                "stage {k}: the robot takes the jet path"
            );
            let mut reference = Work::new(l.nx, l.nu, l.nd, l.nh, l.horizon + 1);
            let mut jet = reference.clone();
            if slot % 2 == 0 {
                reference.second_order(&constraints, &y, dirs);
                jet.derivatives(&constraints, &y, dirs, slot, Order::First);
            } else {
                reference.second_order(&dynamics, &y, dirs);
                jet.derivatives(&dynamics, &y, dirs, slot, Order::First);
            }
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let (n1, n2) = (s * len, packed_len(s) * len);
            let c = &jet.cache[slot];
            assert_eq!(bits(&c.out[..len]), bits(&reference.out[..len]));
            assert_eq!(bits(&c.d1[..n1]), bits(&reference.d1[..n1]));
            assert_eq!(bits(&c.d2[..n2]), bits(&reference.d2[..n2]));
            // a hit (the Hessian after the Jacobian at the same point) computes nothing
            jet.cache[slot].out[0] = 12345.0;
            let mut y2 = y.clone();
            if slot % 2 == 0 {
                jet.derivatives(&constraints, &y, dirs, slot, Order::Second);
            } else {
                jet.derivatives(&dynamics, &y, dirs, slot, Order::Second);
            }
            assert_eq!(jet.cache[slot].out[0], 12345.0);
            // a miss: another point
            y2[dirs[0]] += 0.25;
            if slot % 2 == 0 {
                reference.second_order(&constraints, &y2, dirs);
                jet.derivatives(&constraints, &y2, dirs, slot, Order::Second);
            } else {
                reference.second_order(&dynamics, &y2, dirs);
                jet.derivatives(&dynamics, &y2, dirs, slot, Order::Second);
            }
            let c = &jet.cache[slot];
            assert_eq!(bits(&c.out[..len]), bits(&reference.out[..len]));
            assert_eq!(bits(&c.d1[..n1]), bits(&reference.d1[..n1]));
            assert_eq!(bits(&c.d2[..n2]), bits(&reference.d2[..n2]));
        }
    }
}

/// The constant-dimension kernels give the run-time ones' results (the robot takes
/// the constant path everywhere else, so this is what tests the run-time path).
/// A small robust robot OCP with obstacle margins and `Lambda != 0`.
pub(in crate::ocp::transcription) fn robot_ocp()
-> RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles> {
    robot_ocp_with(DisturbedUnicycle::new(0.2), robot_obstacles())
}

pub(in crate::ocp::transcription) fn robot_obstacles() -> EllipticObstacles {
    EllipticObstacles {
        obstacles: vec![EllipticObstacle {
            center: [1.0, 0.3],
            radii: [0.25, 0.6],
        }],
    }
}

/// [`robot_ocp`] with other dynamics and constraints.
pub(in crate::ocp::transcription) fn robot_ocp_with<F: Dynamics, H: InequalityConstraints>(
    dynamics: F,
    constraints: H,
) -> RobustOcp<F, QuadraticTracking, QuadraticTerminal, H> {
    robot_ocp_scheme(dynamics, constraints, Scheme::Robust)
}

/// [`robot_ocp`] of `scheme`.
fn robot_ocp_of(
    scheme: Scheme,
) -> RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles> {
    robot_ocp_scheme(DisturbedUnicycle::new(0.2), robot_obstacles(), scheme)
}

fn robot_ocp_scheme<F: Dynamics, H: InequalityConstraints>(
    dynamics: F,
    constraints: H,
    scheme: Scheme,
) -> RobustOcp<F, QuadraticTracking, QuadraticTerminal, H> {
    let model = OcpModel {
        dynamics,
        stage_cost: QuadraticTracking {
            state_weights: vec![10.0, 10.0, 1.0],
            input_weights: vec![1.0, 1.0],
        },
        terminal_cost: QuadraticTerminal {
            weights: vec![10.0, 10.0, 1.0],
        },
        constraints,
    };
    let config = OcpConfig {
        horizon: 4,
        scheme,
        margin: Margin::Paper,
        sqrt_eps: 1e-8,
        discount: 0.99,
        slack_weights: vec![100.0],
        terminal_slack_weights: vec![100.0],
        input_lower: vec![0.0, -1.0],
        input_upper: vec![1.0, 1.0],
        feedback: FeedbackGain::Constant(vec![0.3, -0.2, 0.1, 0.05, 0.4, -0.3]),
    };
    let mut ocp = RobustOcp::new(model, config).unwrap();
    let x_ref: Vec<f64> = (0..5).flat_map(|k| [0.1 * k as f64, 0.0, 0.2]).collect();
    ocp.set_problem(&[0.0, 0.1, 0.2], &x_ref, &[0.5, 0.1].repeat(4))
        .unwrap();
    let mut theta = vec![0.0; ocp.layout().theta.len()];
    let tl = ocp.layout().theta;
    theta[tl.lambda()..tl.lambda() + 6].copy_from_slice(&[0.04, 0.01, 0.0, 0.16, 0.05, 0.16]);
    for k in 1..=4 {
        theta[tl.sigma(k)] = 2.0;
    }
    ocp.set_theta(&theta).unwrap();
    ocp
}

/// A model without jets (the defaults of `jacobians_jet` and `jacobians_cross`): the
/// closed form and the derivatives in `theta` fall back to `Dual64` / `HyperDual64`
/// passes.
#[derive(Debug, Clone)]
pub(in crate::ocp::transcription) struct NoJets<M>(pub(in crate::ocp::transcription) M);

impl<M: Dynamics> Dynamics for NoJets<M> {
    fn dims(&self) -> rnmpc_model::Dims {
        self.0.dims()
    }
    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]) {
        self.0.next_state(x, u, d, x_next);
    }
    fn jacobians<S: Scalar>(
        &self,
        x: &[S],
        u: &[S],
        d: &[S],
        x_next: &mut [S],
        jx: &mut [S],
        ju: &mut [S],
        jd: &mut [S],
    ) {
        self.0.jacobians(x, u, d, x_next, jx, ju, jd);
    }
}

impl<M: InequalityConstraints> InequalityConstraints for NoJets<M> {
    fn count(&self) -> usize {
        self.0.count()
    }
    fn eval<S: Scalar>(&self, x: &[S], u: &[S], h: &mut [S]) {
        self.0.eval(x, u, h);
    }
    fn jacobians<S: Scalar>(&self, x: &[S], u: &[S], h: &mut [S], hx: &mut [S], hu: &mut [S]) {
        self.0.jacobians(x, u, h, hx, hu);
    }
}

/// The solver's Jacobian and Hessian are the same numbers, bit for bit, with and
/// without the model's jets: at two points with the Jacobian first (the Hessian then
/// reads the cache), and for a Hessian at a point where no Jacobian was evaluated
/// (a cache miss).
#[test]
fn jets_and_the_hyperdual_fallback_give_the_same_derivatives() {
    use crate::nlp::Nlp;
    let mut a = robot_ocp();
    let mut b = robot_ocp_with(
        NoJets(DisturbedUnicycle::new(0.2)),
        NoJets(robot_obstacles()),
    );
    let (n, m) = (a.num_variables(), a.num_constraints());
    assert_eq!((n, m), (b.num_variables(), b.num_constraints()));
    let (nj, nh) = (a.jacobian_nnz(), a.hessian_nnz());
    assert_eq!((nj, nh), (b.jacobian_nnz(), b.hessian_nnz()));
    let mut x = vec![0.0; n];
    a.initial_point(&mut x);
    let lambda: Vec<f64> = (0..m).map(|i| 0.1 + 0.01 * (i % 7) as f64).collect();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (mut ja, mut jb) = (vec![0.0; nj], vec![0.0; nj]);
    let (mut ha, mut hb) = (vec![0.0; nh], vec![0.0; nh]);
    for step in 0..3 {
        for (i, v) in x.iter_mut().enumerate() {
            *v += 0.01 * ((i + step) % 5) as f64;
        }
        if step < 2 {
            a.jacobian_values(&x, &mut ja).unwrap();
            b.jacobian_values(&x, &mut jb).unwrap();
            assert_eq!(bits(&ja), bits(&jb), "Jacobian, step {step}");
        }
        a.hessian_values(&x, 1.0, &lambda, &mut ha).unwrap();
        b.hessian_values(&x, 1.0, &lambda, &mut hb).unwrap();
        assert_eq!(bits(&ha), bits(&hb), "Hessian, step {step}");
        assert!(ha.iter().any(|v| *v != 0.0));
    }
}

#[test]
fn fixed_and_runtime_dimensions_agree() {
    let ocp = robot_ocp();
    let c = &ocp.core;
    let l = &c.layout;
    let mut work = Work::new(l.nx, l.nu, l.nd, l.nh, l.horizon + 1);
    let mut state = 11u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut p = Buf::new();
    for k in 0..=l.horizon {
        c.stage_params(k, &mut p);
        let nz = c.block_len(k);
        let mut z: Vec<f64> = (0..nz).map(|_| 0.5 * next()).collect();
        if l.variables[k].has_sigma {
            let ny = nz - l.ns;
            for (i, v) in [0.02, 0.001, 0.0, 0.03, 0.002, 0.01].iter().enumerate() {
                z[ny + i] = *v;
            }
        }
        let m = c.rows_len(k);
        let w: Vec<f64> = (0..m).map(|_| next()).collect();
        let fixed = FixedDims::<3, 2, 3>;
        let runtime = RuntimeDims(3, 2, 3);
        for order in [Order::First, Order::Second] {
            let len = if order == Order::First {
                m * nz
            } else {
                nz * nz
            };
            let (mut a, mut b) = (vec![0.0; len], vec![0.0; len]);
            let (wo, wm) = w.split_at(l.nh);
            c.obstacle_derivatives(fixed, k, &z, &p, order, wo, &mut a, &mut work);
            c.obstacle_derivatives(runtime, k, &z, &p, order, wo, &mut b, &mut work);
            if k < l.horizon {
                let off = if order == Order::First { l.nh * nz } else { 0 };
                c.model_derivatives(fixed, k, &z, &p, order, wm, &mut a[off..], &mut work);
                c.model_derivatives(runtime, k, &z, &p, order, wm, &mut b[off..], &mut work);
            }
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (x - y).abs() <= 1e-14 * (1.0 + y.abs()),
                    "stage {k} {order:?}"
                );
            }
            assert!(a.iter().any(|v| *v != 0.0));
        }
    }
}
