//! The parameterised deterministic policy that the policy-gradient learner drives.
//!
//! An approximator with parameters `theta in R^p` offers, for a state `s in R^n`,
//!
//! ```text
//!   pi_theta(s) in R^m,    d pi_theta(s) / d theta  (m x p),    chi(s) in R^q,
//! ```
//!
//! where `chi(s)` are the features of the critic's value baseline `V_v(s) = v' chi(s)`
//! (e.g. a constant and the approximator's own value estimate). Costs are minimised.
//! An evaluation can fail (an MPC solve that does not converge): that is an outcome, an
//! [`EvaluationFailure`], and the learner drops the transition and counts it.

use crate::approximator::EvaluationFailure;
use crate::error::ParameterError;

/// `pi(s)`, its Jacobian in `theta` and the baseline features at one state.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyEvaluation {
    /// `pi_theta(s)` (length `m`).
    pub action: Vec<f64>,
    /// `d pi_theta(s) / d theta`, row-major `m x p`.
    pub jacobian: Vec<f64>,
    /// `chi(s)`, the baseline features (length `q`).
    pub value_features: Vec<f64>,
}

/// A parameterised deterministic policy with parameter sensitivities.
///
/// Methods take `&mut self` so that an implementation may keep warm starts; for
/// reproducible runs an evaluation must depend only on `theta` and its arguments (and on
/// the warm start history, deterministically).
pub trait PolicyApproximator {
    /// Number of parameters `p`.
    fn num_parameters(&self) -> usize;
    /// State dimension `n`.
    fn state_dim(&self) -> usize;
    /// Action dimension `m`.
    fn action_dim(&self) -> usize;
    /// Number of baseline features `q`.
    fn num_value_features(&self) -> usize;
    /// Current parameters `theta` (length `p`).
    fn parameters(&self) -> &[f64];
    /// Replaces `theta`.
    ///
    /// # Errors
    /// A wrong length, a non-finite entry, or any parameter the approximator rejects;
    /// `theta` is left unchanged then.
    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError>;
    /// Discount factor `gamma` in `(0, 1]`.
    fn discount(&self) -> f64;
    /// Lower action bounds (length `m`, `-inf` allowed), used to clip exploration.
    fn action_lower_bounds(&self) -> &[f64];
    /// Upper action bounds (length `m`, `+inf` allowed), used to clip exploration.
    fn action_upper_bounds(&self) -> &[f64];
    /// `pi(s)`, `d pi / d theta` and `chi(s)`.
    ///
    /// # Errors
    /// An [`EvaluationFailure`] when the evaluation fails.
    fn evaluate_policy(&mut self, state: &[f64]) -> Result<PolicyEvaluation, EvaluationFailure>;
    /// Number of noise features `r` (default 0).
    fn num_noise_features(&self) -> usize {
        0
    }
    /// Features `nu(s, a, s+)` of a transition's noise: functions of the observed
    /// transition that are independent of the exploration given `s` (e.g. the
    /// disturbance that explains `s+` under a model, and its products with features of
    /// `s`). The critic uses them as control variates: they explain the part of the TD
    /// error that the plant's disturbance causes, which lowers the variance of `w`
    /// without biasing it. Written into `out` (length [`num_noise_features`]); the
    /// default writes nothing.
    ///
    /// [`num_noise_features`]: PolicyApproximator::num_noise_features
    fn noise_features(&self, state: &[f64], action: &[f64], next_state: &[f64], out: &mut [f64]) {
        let _ = (state, action, next_state, out);
    }
}
