//! `rnmpc-sens`: parametric sensitivities of an NLP solution.
//!
//! For `min_x f(x; theta) s.t. g_l <= g(x; theta) <= g_u, x_l <= x <= x_u` (bounds not
//! depending on `theta`), with Lagrangian `L = f + lambda' g` and a primal-dual solution
//! `z* = (x*, lambda*)` of the interior-point solver:
//!
//! ```text
//!   dV/dtheta   = L_theta(x*, lambda*; theta)                      (envelope theorem)
//!   K dz*/dtheta = -[L_x,theta ; g_theta]                          (implicit functions)
//!   d2V/dtheta2 = L_theta,theta + [L_theta,x  g_theta'] dz*/dtheta
//!               = L_theta,theta - M' K^-1 M,     M = [L_x,theta ; g_theta],
//! ```
//!
//! where `K = [[H + Sigma_x, J'], [J, -D_g]]` is the barrier KKT matrix at the solver's
//! final iterate (bound multipliers and slacks eliminated; see
//! `rnmpc_ocp::nlp::Solver::solve_kkt`), which is factorised once and reused for every
//! right-hand side. The last form shows the exact Hessian is symmetric; it is computed
//! that way and symmetrised against rounding. `L_theta,theta` alone is the paper's
//! approximation of the Hessian.
//!
//! The problem supplies its parameter derivatives through [`ParametricNlp`];
//! [`robust_ocp`] implements it for the robust NMPC of `rnmpc-ocp`.
#![deny(missing_docs)]

pub mod kkt;
pub mod robust_ocp;
pub mod sensitivity;

pub use sensitivity::{
    KktSource, ParameterDerivatives, ParametricNlp, SensitivityError, SensitivityOptions,
    SensitivityResult, compute,
};
