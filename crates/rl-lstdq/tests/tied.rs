//! Tied parameters: the reduced gradient and Hessian against finite differences of the
//! composed function, bit-identical learning under the identity tie, the constraint
//! map, and bad tie maps as errors.

mod common;
use common::*;
use rl_lstdq::lqr::QuadraticQ;
use rl_lstdq::{
    EvaluationFailure, HessianKind, Learner, LearnerSettings, ParameterError, PsdBlock,
    QApproximator, QEvaluation, StepConstraints, TiedParameters, ValueEvaluation,
};

/// `Q(s, a; t) = exp(t0 s) + t1 t2 a + t3^2 a^2 + sin(t1) s a`, `V(s) = Q(s, 0)`: curved
/// in `theta`, with its gradient and Hessian in closed form.
#[derive(Debug, Clone)]
struct Curved {
    theta: Vec<f64>,
}

impl Curved {
    fn q(t: &[f64], s: f64, a: f64) -> f64 {
        (t[0] * s).exp() + t[1] * t[2] * a + t[3] * t[3] * a * a + t[1].sin() * s * a
    }
}

impl QApproximator for Curved {
    fn num_parameters(&self) -> usize {
        4
    }
    fn state_dim(&self) -> usize {
        1
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn parameters(&self) -> &[f64] {
        &self.theta
    }
    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError> {
        rl_lstdq::approximator::check_parameters(theta, 4)?;
        self.theta.copy_from_slice(theta);
        Ok(())
    }
    fn discount(&self) -> f64 {
        0.9
    }
    fn action_lower_bounds(&self) -> &[f64] {
        &[f64::NEG_INFINITY]
    }
    fn action_upper_bounds(&self) -> &[f64] {
        &[f64::INFINITY]
    }
    fn supports_hessian(&self, _kind: HessianKind) -> bool {
        true
    }
    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        let q = self.evaluate_q(state, &[0.0], HessianKind::Exact)?;
        Ok(ValueEvaluation {
            value: q.value,
            action: vec![0.0],
            gradient: q.gradient,
        })
    }
    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        _hessian: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure> {
        let (t, s, a) = (&self.theta, state[0], action[0]);
        let e = (t[0] * s).exp();
        let gradient = vec![
            s * e,
            t[2] * a + t[1].cos() * s * a,
            t[1] * a,
            2.0 * t[3] * a * a,
        ];
        let mut h = vec![0.0; 16];
        h[0] = s * s * e;
        h[4 + 1] = -t[1].sin() * s * a;
        h[4 + 2] = a;
        h[2 * 4 + 1] = a;
        h[3 * 4 + 3] = 2.0 * a * a;
        Ok(QEvaluation {
            value: Self::q(t, s, a),
            gradient,
            hessian: h,
        })
    }
}

#[test]
fn reduced_derivatives_match_finite_differences() {
    // theta = (phi0, phi1, phi1, phi2): t1 and t2 are one parameter.
    let tie = vec![0, 1, 1, 2];
    let inner = Curved {
        theta: vec![0.3, 0.7, 0.5, -1.1],
    };
    let mut q = TiedParameters::new(inner, tie.clone()).unwrap();
    // starts from the group means
    assert_eq!(q.parameters(), &[0.3, 0.6, -1.1]);
    assert_eq!(q.inner().parameters(), &[0.3, 0.6, 0.6, -1.1]);
    let phi = [0.2, -0.4, 0.9];
    q.set_parameters(&phi).unwrap();
    let (s, a) = (0.8, -1.3);
    let e = q.evaluate_q(&[s], &[a], HessianKind::Exact).unwrap();
    let f = |p: &[f64]| Curved::q(&[p[0], p[1], p[1], p[2]], s, a);
    let h = 1e-5;
    for i in 0..3 {
        let (mut up, mut dn) = (phi.to_vec(), phi.to_vec());
        up[i] += h;
        dn[i] -= h;
        let fd = (f(&up) - f(&dn)) / (2.0 * h);
        assert!(
            (e.gradient[i] - fd).abs() < 1e-8,
            "grad {i}: {} vs {fd}",
            e.gradient[i]
        );
        for j in 0..3 {
            let g = |p: &[f64]| {
                let mut c = Curved {
                    theta: vec![0.0; 4],
                };
                let t = [p[0], p[1], p[1], p[2]];
                c.set_parameters(&t).unwrap();
                let full = c
                    .evaluate_q(&[s], &[a], HessianKind::Exact)
                    .unwrap()
                    .gradient;
                // reduced gradient entry j
                (0..4)
                    .filter(|&k| tie[k] == j)
                    .map(|k| full[k])
                    .sum::<f64>()
            };
            let fd = (g(&up) - g(&dn)) / (2.0 * h);
            assert!(
                (e.hessian[i * 3 + j] - fd).abs() < 1e-7,
                "hess {i},{j}: {} vs {fd}",
                e.hessian[i * 3 + j]
            );
        }
    }
    // V likewise reduces its gradient
    let v = q.evaluate_v(&[s]).unwrap();
    assert_eq!(v.gradient.len(), 3);
    assert_eq!(
        q.expand(&[1.0, 2.0, 3.0]).unwrap(),
        vec![1.0, 2.0, 2.0, 3.0]
    );
}

#[test]
fn the_identity_tie_learns_bit_for_bit_like_the_plain_learner() {
    let lqr = problem(1e-2);
    let truth = lqr.true_parameters().unwrap();
    let theta0 = initial_theta(&truth);
    let mut plain = learner(&theta0, 5, true);
    let settings = plain.settings().clone();
    let q = QuadraticQ::new(2, 1, 0.9, &theta0).unwrap();
    let wrapped = TiedParameters::identity(q).unwrap();
    let constraints = wrapped.reduce_constraints(&settings.constraints).unwrap();
    assert_eq!(constraints, settings.constraints);
    let mut tied = Learner::new(
        wrapped,
        LearnerSettings {
            constraints,
            ..settings
        },
    )
    .unwrap();
    let noise = Noise::Fixed(lqr.noise_sigma_points().unwrap());
    let a = run(&mut plain, &lqr, 9, 3, 25, &noise, 0);
    let b = run(&mut tied, &lqr, 9, 3, 25, &noise, 0);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.theta_after, y.theta_after);
    }
    assert_eq!(plain.theta(), tied.theta());
}

#[test]
fn constraints_map_to_reduced_indices_unless_tied() {
    let inner = Curved {
        theta: vec![0.3, 0.7, 0.5, 1.1],
    };
    let q = TiedParameters::new(inner, vec![0, 1, 1, 2]).unwrap();
    let ok = StepConstraints {
        psd_blocks: vec![PsdBlock {
            size: 1,
            indices: vec![3],
        }],
        nonnegative: vec![0],
    };
    let r = q.reduce_constraints(&ok).unwrap();
    assert_eq!(r.psd_blocks[0].indices, vec![2]);
    assert_eq!(r.nonnegative, vec![0]);
    let tied = StepConstraints {
        psd_blocks: Vec::new(),
        nonnegative: vec![2],
    };
    assert!(matches!(
        q.reduce_constraints(&tied),
        Err(ParameterError::Rejected(_))
    ));
    let out_of_range = StepConstraints {
        psd_blocks: Vec::new(),
        nonnegative: vec![7],
    };
    assert!(q.reduce_constraints(&out_of_range).is_err());
}

#[test]
fn bad_tie_maps_are_errors() {
    let c = || Curved {
        theta: vec![0.0; 4],
    };
    assert!(matches!(
        TiedParameters::new(c(), vec![0, 1, 2]),
        Err(ParameterError::WrongLength {
            expected: 4,
            found: 3
        })
    ));
    // reduced parameter 2 stands for nothing
    assert!(matches!(
        TiedParameters::new(c(), vec![0, 1, 3, 3]),
        Err(ParameterError::Rejected(_))
    ));
    let mut q = TiedParameters::new(c(), vec![0, 0, 1, 1]).unwrap();
    assert!(q.set_parameters(&[1.0, f64::NAN]).is_err());
    assert!(q.set_parameters(&[1.0]).is_err());
    assert_eq!(q.parameters(), &[0.0, 0.0]);
}
