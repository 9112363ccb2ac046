//! A rank-deficient `A` (a redundant parameterisation, like the robot's antisymmetric
//! part of `M`): the pseudo-inverse leaves the unseen direction alone and still recovers
//! the Q-function; Levenberg-Marquardt converges too; a failed SDP falls back.

mod common;
use common::*;
use rl_lstdq::lqr::QuadraticQ;
use rl_lstdq::{
    EvaluationFailure, HessianKind, Learner, LearnerSettings, ParameterError, ProjectionFallback,
    ProjectionOutcome, ProjectionSettings, PsdBlock, QApproximator, QEvaluation, Regularisation,
    SdpStatus, StepConstraints, ValueEvaluation, project_step,
};

/// `QuadraticQ` with the constant split in two: `c = theta_6 + theta_7`.
#[derive(Debug, Clone)]
struct Redundant {
    inner: QuadraticQ,
    theta: Vec<f64>,
}

impl Redundant {
    fn new(theta: &[f64]) -> Self {
        let mut inner_theta = theta[..7].to_vec();
        inner_theta[6] += theta[7];
        Self {
            inner: QuadraticQ::new(2, 1, 0.9, &inner_theta).unwrap(),
            theta: theta.to_vec(),
        }
    }
    fn widen(g: &[f64]) -> Vec<f64> {
        let mut w = g.to_vec();
        w.push(g[6]);
        w
    }
}

impl QApproximator for Redundant {
    fn num_parameters(&self) -> usize {
        8
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn parameters(&self) -> &[f64] {
        &self.theta
    }
    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError> {
        rl_lstdq::approximator::check_parameters(theta, 8)?;
        let mut inner_theta = theta[..7].to_vec();
        inner_theta[6] += theta[7];
        self.inner.set_parameters(&inner_theta)?;
        self.theta = theta.to_vec();
        Ok(())
    }
    fn discount(&self) -> f64 {
        self.inner.discount()
    }
    fn action_lower_bounds(&self) -> &[f64] {
        self.inner.action_lower_bounds()
    }
    fn action_upper_bounds(&self) -> &[f64] {
        self.inner.action_upper_bounds()
    }
    fn supports_hessian(&self, kind: HessianKind) -> bool {
        kind == HessianKind::Exact
    }
    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        let v = self.inner.evaluate_v(state)?;
        Ok(ValueEvaluation {
            gradient: Self::widen(&v.gradient),
            ..v
        })
    }
    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        hessian: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure> {
        let q = self.inner.evaluate_q(state, action, hessian)?;
        Ok(QEvaluation {
            value: q.value,
            gradient: Self::widen(&q.gradient),
            hessian: vec![0.0; 64],
        })
    }
}

fn run_redundant(
    regularisation: Regularisation,
    updates: usize,
) -> (Vec<f64>, Vec<f64>, Vec<rl_lstdq::UpdateReport>) {
    let lqr = problem(1e-2);
    let truth = lqr.true_parameters().unwrap();
    let mut theta0 = initial_theta(&truth);
    theta0[6] = 0.5;
    theta0.push(-0.25);
    let settings = LearnerSettings {
        exploration_std: vec![1.0],
        seed: 9,
        regularisation,
        ..LearnerSettings::default()
    };
    let mut l = Learner::new(Redundant::new(&theta0), settings).unwrap();
    let noise = Noise::Fixed(lqr.noise_sigma_points().unwrap());
    let mut rng = rng(31);
    let mut reports = Vec::new();
    for _ in 0..updates {
        for (s, a, c, s1) in collect_redundant(&mut l, &lqr, &mut rng, &noise) {
            l.record(&rl_lstdq::Transition {
                state: &s,
                action: &a,
                cost: c,
                next_state: &s1,
            })
            .unwrap();
        }
        reports.push(l.update().unwrap());
    }
    (l.theta().to_vec(), truth, reports)
}

fn collect_redundant(
    l: &mut Learner<Redundant>,
    lqr: &rl_lstdq::lqr::LqrProblem,
    rng: &mut rand_chacha::ChaCha20Rng,
    noise: &Noise,
) -> Vec<OwnedTransition> {
    use rand::RngExt;
    let Noise::Fixed(ws) = noise else {
        unreachable!()
    };
    let mut out = Vec::new();
    for _ in 0..25 {
        let x: Vec<f64> = (0..2)
            .map(|_| rng.sample::<f64, _>(rand_distr::StandardNormal))
            .collect();
        let mut a = vec![0.0];
        l.act(&x, &mut a).unwrap().unwrap();
        let cost = lqr.stage_cost(&x, &a).unwrap();
        for w in ws {
            out.push((
                x.clone(),
                a.clone(),
                cost,
                lqr.next_state(&x, &a, w).unwrap(),
            ));
        }
    }
    out
}

#[test]
fn pseudo_inverse_ignores_the_unseen_direction() {
    let (theta, truth, reports) = run_redundant(Regularisation::default(), 8);
    for r in &reports {
        assert_eq!(
            r.conditioning.numerical_rank, 7,
            "{:?}",
            r.conditioning.singular_values
        );
        assert_eq!(r.conditioning.directions_used, 7);
        assert!(r.conditioning.condition_number > 1e12);
    }
    assert!(max_abs_diff(&theta[..6], &truth[..6]) < 1e-6);
    assert!((theta[6] + theta[7] - truth[6]).abs() < 1e-6);
    // The null direction (1, -1) of (theta_6, theta_7) got no step.
    assert!(
        (theta[6] - theta[7] - 0.75).abs() < 1e-9,
        "{} {}",
        theta[6],
        theta[7]
    );
}

#[test]
fn levenberg_marquardt_converges_on_the_singular_problem() {
    let (theta, truth, _) = run_redundant(Regularisation::LevenbergMarquardt { lambda: 1e-7 }, 12);
    assert!(max_abs_diff(&theta[..6], &truth[..6]) < 1e-6);
    assert!((theta[6] + theta[7] - truth[6]).abs() < 1e-6);
    assert!((theta[6] - theta[7] - 0.75).abs() < 1e-6);
}

#[test]
fn failed_sdp_is_an_outcome_with_a_fallback() {
    let c = StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(2, 0)],
        nonnegative: vec![3],
    };
    let theta = [1.0, 0.0, 1.0, 0.5];
    let step = [-3.0, 0.5, 0.0, -1.0];
    let one_iter = ProjectionSettings {
        max_iter: 1,
        ..ProjectionSettings::default()
    };
    let rep = project_step(&theta, &step, &c, &one_iter).unwrap();
    assert_eq!(rep.sdp_status, SdpStatus::MaxIterations);
    let ProjectionOutcome::FallbackScaled { scale } = rep.outcome else {
        panic!("{:?}", rep.outcome)
    };
    // theta_3 + t (-1) >= 0 -> t <= 0.5; det [[1-3t, 0.5t], [0.5t, 1]] >= 0 -> t <= 0.3246.
    let t_psd = (-3.0 + (9.0f64 + 1.0).sqrt()) / 0.5;
    assert!((scale - t_psd).abs() < 1e-12, "{scale} vs {t_psd}");
    assert!(rep.min_eigenvalue_after.unwrap() >= 0.0 && rep.min_nonnegative_after.unwrap() >= 0.0);
    let no_step = ProjectionSettings {
        fallback: ProjectionFallback::NoStep,
        ..one_iter
    };
    let rep = project_step(&theta, &step, &c, &no_step).unwrap();
    assert_eq!(rep.outcome, ProjectionOutcome::FallbackNoStep);
    assert_eq!(rep.step_after, vec![0.0; 4]);
    // From an infeasible theta the scaled fallback cannot start: no step.
    let rep = project_step(&[-1.0, 0.0, 1.0, 0.5], &step, &c, &one_iter).unwrap();
    assert_eq!(rep.outcome, ProjectionOutcome::FallbackNoStep);
    // With enough iterations the same problem is solved.
    let rep = project_step(&theta, &step, &c, &ProjectionSettings::default()).unwrap();
    assert_eq!(
        (rep.outcome, rep.sdp_status),
        (ProjectionOutcome::Projected, SdpStatus::Solved)
    );
}
