//! `rl-lstdq`: second-order least-squares temporal-difference Q-learning.
//!
//! For a parameterised action-value function `Q_theta` and transitions
//! `(s_i, a_i, L_i, s_{i+1})`, the temporal-difference error and its gradient are
//!
//! ```text
//!   delta_i      = L_i + gamma V_theta(s_{i+1}) - Q_theta(s_i, a_i),
//!   grad delta_i = gamma grad V_theta(s_{i+1}) - grad Q_theta(s_i, a_i),
//! ```
//!
//! and a batch gives the Newton system of `mean(delta grad Q) = 0`:
//!
//! ```text
//!   A = mean(delta_i H(Q_i) + grad Q_i grad delta_i'),   b = mean(delta_i grad Q_i),
//!   F = -alpha A^+ b,
//! ```
//!
//! with `A^+` a regularised inverse ([`newton`]), followed by the constrained step
//!
//! ```text
//!   min_d 0.5 ||d||^2 - F'd   s.t.  Lambda(theta + d) PSD,  theta_i + d_i >= 0 (i in I),
//! ```
//!
//! solved with clarabel ([`projection`]). Modules:
//!
//! * [`approximator`]: the [`QApproximator`] trait (`Q`, `V`, the policy, gradients, a
//!   Hessian in `theta`; failures are outcomes).
//! * [`batch`]: the accumulation of `A` and `b`.
//! * [`newton`]: `F` with a truncated-SVD pseudo-inverse (default) or Levenberg-Marquardt,
//!   and the conditioning of `A`.
//! * [`projection`]: the SDP projection of the step.
//! * [`exploration`]: seeded, clipped Gaussian exploration.
//! * [`learner`]: the driver ([`Learner`]) around an approximator.
//! * [`tied`]: learning in fewer parameters than the approximator has
//!   ([`TiedParameters`], e.g. a symmetric weight matrix).
//! * [`lqr`]: a discrete LQR with a quadratic approximator, whose true Q-function is
//!   known in closed form.
//!
//! This crate knows nothing of robots or of MPC: it learns through whatever
//! approximator supplies `Q`, `V` and their derivatives.
#![deny(missing_docs)]

pub mod approximator;
pub mod baseline;
pub mod batch;
mod dense;
pub mod dpg;
pub mod error;
pub mod exploration;
pub mod learner;
pub mod lqr;
pub mod newton;
pub mod policy;
pub mod projection;
pub mod tied;

pub use approximator::{
    EvaluationFailure, HessianKind, QApproximator, QEvaluation, ValueEvaluation,
};
pub use baseline::{StateFeatures, WithBaseline};
pub use dpg::{DpgLearner, DpgRecordOutcome, DpgSettings, DpgUpdateReport, GradientKind};
pub use error::{LstdqError, ParameterError};
pub use exploration::GaussianExploration;
pub use learner::{
    DropReason, EvaluatedTransition, Learner, LearnerSettings, LearnerState, RecordOutcome,
    Transition, UpdateReport, ValueCache, evaluate_transition, evaluate_transitions_parallel,
};
pub use newton::{Conditioning, NewtonStep, Regularisation, newton_step};
pub use policy::{PolicyApproximator, PolicyEvaluation};
pub use projection::{
    ProjectionFallback, ProjectionOutcome, ProjectionReport, ProjectionSettings, PsdBlock,
    SdpStatus, StepConstraints, StepNorm, project_step,
};
pub use tied::{TiedParameters, symmetric_block_tie};
