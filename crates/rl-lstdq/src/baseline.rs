//! A state-only baseline added to a Q-function approximator.
//!
//! With features `chi(s) in R^q` and weights `c`,
//!
//! ```text
//!   Q'(s, a) = Q_theta(s, a) + c' chi(s),    V'(s) = V_theta(s) + c' chi(s),
//! ```
//!
//! so the policy is that of `Q_theta` (the baseline does not depend on `a`), while the
//! TD fit can place the level of the cost-to-go, and its variation over the state
//! space, in `c` instead of distorting `theta`. An MPC's `Q_theta` predicts `N` stages,
//! the true cost-to-go sums about `1 / (1 - gamma)` of them: without a baseline the fit
//! of `mean(delta grad Q) = 0` moves whatever parameters raise the MPC's value (cost
//! weights, covariances) to make up the difference, whether or not that changes the
//! policy for the better. The parameters are `(theta, c)`: `p + q` entries, `theta`
//! first; `grad_c Q' = chi(s)`, and the Hessian's `c` rows and columns are zero.
//! [`crate::LearnerSettings::exact_parameters`] solves `c` exactly at every update.

use crate::approximator::{
    EvaluationFailure, HessianKind, QApproximator, QEvaluation, ValueEvaluation, check_parameters,
};
use crate::error::ParameterError;

/// Features of a state for a [`WithBaseline`] approximator.
pub trait StateFeatures {
    /// Number of features `q`.
    fn num_features(&self) -> usize;
    /// `chi(s)` into `out` (length `q`).
    fn features(&self, state: &[f64], out: &mut [f64]);
}

/// `Q_theta + c' chi(s)` (see the module documentation).
#[derive(Debug, Clone)]
pub struct WithBaseline<A, F> {
    inner: A,
    features: F,
    /// `(theta, c)`.
    parameters: Vec<f64>,
}

impl<A: QApproximator, F: StateFeatures> WithBaseline<A, F> {
    /// `inner` with the baseline of `features`, weights `c = 0`.
    pub fn new(inner: A, features: F) -> Self {
        let mut parameters = inner.parameters().to_vec();
        parameters.resize(inner.num_parameters() + features.num_features(), 0.0);
        Self {
            inner,
            features,
            parameters,
        }
    }

    /// The wrapped approximator.
    pub fn inner(&self) -> &A {
        &self.inner
    }

    /// The wrapped approximator, mutably (setting its parameters directly bypasses the
    /// wrapper's copy: use [`QApproximator::set_parameters`]).
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.inner
    }

    /// Number of baseline weights `q`.
    pub fn num_baseline(&self) -> usize {
        self.features.num_features()
    }

    /// The indices of the baseline weights in the parameter vector (`p..p + q`).
    pub fn baseline_indices(&self) -> std::ops::Range<usize> {
        let p = self.inner.num_parameters();
        p..p + self.features.num_features()
    }

    /// The wrapped approximator's part of `v` (its first `p` entries).
    pub fn split<'v>(&self, v: &'v [f64]) -> &'v [f64] {
        &v[..self.inner.num_parameters().min(v.len())]
    }

    fn baseline(&self, state: &[f64]) -> (f64, Vec<f64>) {
        let q = self.features.num_features();
        let mut chi = vec![0.0; q];
        self.features.features(state, &mut chi);
        let p = self.inner.num_parameters();
        let value = chi
            .iter()
            .zip(&self.parameters[p..])
            .map(|(a, b)| a * b)
            .sum();
        (value, chi)
    }
}

impl<A: QApproximator, F: StateFeatures> QApproximator for WithBaseline<A, F> {
    fn num_parameters(&self) -> usize {
        self.parameters.len()
    }

    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }

    fn parameters(&self) -> &[f64] {
        &self.parameters
    }

    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError> {
        check_parameters(theta, self.parameters.len())?;
        let p = self.inner.num_parameters();
        self.inner.set_parameters(&theta[..p])?;
        self.parameters.copy_from_slice(theta);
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
        self.inner.supports_hessian(kind)
    }

    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        let mut v = self.inner.evaluate_v(state)?;
        let (b, chi) = self.baseline(state);
        v.value += b;
        v.gradient.extend_from_slice(&chi);
        Ok(v)
    }

    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        hessian: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure> {
        let mut e = self.inner.evaluate_q(state, action, hessian)?;
        let (b, chi) = self.baseline(state);
        let p = self.inner.num_parameters();
        let n = self.parameters.len();
        e.value += b;
        e.gradient.extend_from_slice(&chi);
        let mut h = vec![0.0; n * n];
        for i in 0..p.min(e.hessian.len() / p.max(1)) {
            h[i * n..i * n + p].copy_from_slice(&e.hessian[i * p..(i + 1) * p]);
        }
        e.hessian = h;
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::{LqrProblem, QuadraticQ};

    struct Quadratic;
    impl StateFeatures for Quadratic {
        fn num_features(&self) -> usize {
            2
        }
        fn features(&self, state: &[f64], out: &mut [f64]) {
            out[0] = 1.0;
            out[1] = state[0] * state[0];
        }
    }

    #[test]
    fn adds_the_baseline_to_values_and_gradients_only() {
        let lqr = LqrProblem::new(1, 1, &[0.9], &[0.5], &[1.0], &[0.1], &[0.0], 0.9).unwrap();
        let theta = lqr.true_parameters().unwrap();
        let inner = QuadraticQ::new(1, 1, 0.9, &theta).unwrap();
        let mut plain = inner.clone();
        let mut q = WithBaseline::new(inner, Quadratic);
        let p = plain.num_parameters();
        assert_eq!(q.num_parameters(), p + 2);
        assert_eq!(q.baseline_indices(), p..p + 2);
        let mut theta = q.parameters().to_vec();
        theta[p] = 2.0;
        theta[p + 1] = -0.5;
        q.set_parameters(&theta).unwrap();
        let (s, a) = ([1.5], [-0.3]);
        let e = q.evaluate_q(&s, &a, HessianKind::Exact).unwrap();
        let r = plain.evaluate_q(&s, &a, HessianKind::Exact).unwrap();
        assert!((e.value - (r.value + 2.0 - 0.5 * 2.25)).abs() < 1e-12);
        assert_eq!(&e.gradient[..p], &r.gradient[..]);
        assert_eq!(&e.gradient[p..], &[1.0, 2.25]);
        let n = p + 2;
        for i in 0..n {
            for j in 0..n {
                let want = if i < p && j < p {
                    r.hessian[i * p + j]
                } else {
                    0.0
                };
                assert_eq!(e.hessian[i * n + j], want);
            }
        }
        let v = q.evaluate_v(&s).unwrap();
        let w = plain.evaluate_v(&s).unwrap();
        assert_eq!(v.action, w.action, "the policy is the inner one");
        assert!((v.value - (w.value + 2.0 - 1.125)).abs() < 1e-12);
        assert!(q.set_parameters(&theta[..p]).is_err());
    }
}
