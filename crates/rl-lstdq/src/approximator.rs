//! The parameterised Q-function approximator that the learner drives.
//!
//! An approximator with parameters `theta in R^p` offers, for a state `s in R^n` and an
//! action `a in R^m`,
//!
//! ```text
//!   V_theta(s)    = min_a Q_theta(s, a),   pi_theta(s) = argmin_a Q_theta(s, a),
//!   grad_theta V_theta(s),
//!   Q_theta(s, a), grad_theta Q_theta(s, a), H(Q)(s, a) ~ d2 Q_theta(s, a) / d theta2,
//! ```
//!
//! where the Hessian is either the exact total second derivative
//! ([`HessianKind::Exact`]) or an approximation the approximator defines
//! ([`HessianKind::Approximate`], e.g. the paper's `d2 Lagrangian / d theta2` of an MPC
//! scheme that ignores the dependence of the primal-dual solution on `theta`).
//! Costs are minimised: `Q` is a cost-to-go, `L` a stage cost.
//!
//! Evaluations can fail (an MPC solve that does not converge): that is an outcome, an
//! [`EvaluationFailure`], and the learner drops the transition and counts it.

use crate::error::ParameterError;

/// Which Hessian of `Q` in `theta` the learner asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum HessianKind {
    /// The exact total second derivative `d2 Q / d theta2`.
    #[default]
    Exact,
    /// The approximator's approximation (e.g. the Hessian of the Lagrangian at fixed
    /// primal-dual solution).
    Approximate,
}

/// `V(s)`, the policy action and `grad_theta V(s)`.
#[derive(Debug, Clone, PartialEq)]
pub struct ValueEvaluation {
    /// `V_theta(s)`.
    pub value: f64,
    /// `pi_theta(s)` (length `m`).
    pub action: Vec<f64>,
    /// `grad_theta V_theta(s)` (length `p`).
    pub gradient: Vec<f64>,
}

/// `Q(s, a)`, `grad_theta Q(s, a)` and a Hessian in `theta`.
#[derive(Debug, Clone, PartialEq)]
pub struct QEvaluation {
    /// `Q_theta(s, a)`.
    pub value: f64,
    /// `grad_theta Q_theta(s, a)` (length `p`).
    pub gradient: Vec<f64>,
    /// `H(Q)(s, a)`, row-major `p x p`, of the kind requested.
    pub hessian: Vec<f64>,
}

/// A failed evaluation of `V` or `Q`: an outcome, not an error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EvaluationFailure {
    /// Human-readable reason (e.g. the solver's status).
    pub reason: String,
}

impl EvaluationFailure {
    /// A failure with the given reason.
    pub fn new(reason: impl Into<String>) -> Self {
        Self {
            reason: reason.into(),
        }
    }
}

impl std::fmt::Display for EvaluationFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

/// A parameterised Q-function approximator.
///
/// States and actions are `&[f64]` of lengths [`state_dim`](Self::state_dim) and
/// [`action_dim`](Self::action_dim). Methods take `&mut self` so that an implementation
/// may keep warm starts; for bit-for-bit reproducibility with parallel evaluation an
/// evaluation must depend only on `theta` and its arguments.
pub trait QApproximator {
    /// Number of parameters `p`.
    fn num_parameters(&self) -> usize;
    /// State dimension `n`.
    fn state_dim(&self) -> usize;
    /// Action dimension `m`.
    fn action_dim(&self) -> usize;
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
    /// Whether [`evaluate_q`](Self::evaluate_q) can deliver this Hessian.
    fn supports_hessian(&self, kind: HessianKind) -> bool;
    /// `V(s)`, `pi(s)` and `grad_theta V(s)`.
    ///
    /// # Errors
    /// An [`EvaluationFailure`] when the evaluation fails (a solve that did not converge).
    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure>;
    /// `Q(s, a)`, `grad_theta Q(s, a)` and the requested Hessian.
    ///
    /// # Errors
    /// An [`EvaluationFailure`] when the evaluation fails.
    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        hessian: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure>;
}

/// Checks a parameter vector's length and finiteness (a helper for implementations).
///
/// # Errors
/// [`ParameterError::WrongLength`] or [`ParameterError::NonFinite`].
pub fn check_parameters(theta: &[f64], expected: usize) -> Result<(), ParameterError> {
    if theta.len() != expected {
        return Err(ParameterError::WrongLength {
            expected,
            found: theta.len(),
        });
    }
    match theta.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(ParameterError::NonFinite {
            index,
            value: theta[index],
        }),
        None => Ok(()),
    }
}
