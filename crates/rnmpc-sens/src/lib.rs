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
//! `rnmpc_ocp::nlp::Solver::solve_kkt`). The `p` right-hand sides `-M` are solved as one
//! row-major block by the solver's own factorisation of the equilibrated `K`, refined
//! against the exact `K` (`Solver::solve_kkt_columns`); the exact Hessian is then
//! `L_theta,theta + M' (dz*/dtheta)`, accumulated row by row over the non-zeros of `M`.
//! The last form above shows it is symmetric; it is symmetrised against rounding.
//! `L_theta,theta` alone is the paper's approximation of the Hessian.
//!
//! [`SensitivityWorkspace`] keeps the buffers (solution point, parameter derivatives,
//! right-hand sides) across calls of the same structure, so that a warm call allocates
//! nothing; [`compute`] is the one-off form.
//!
//! The problem supplies its parameter derivatives through [`ParametricNlp`];
//! [`robust_ocp`] implements it for the robust NMPC of `rnmpc-ocp`.
#![deny(missing_docs)]

pub mod kkt;
pub mod robust_ocp;
pub mod sensitivity;

pub use sensitivity::{
    KKT_RESIDUAL_LIMIT, KktSource, ParameterDerivatives, ParametricNlp, RowSensitivity,
    SensitivityError, SensitivityOptions, SensitivityResult, SensitivityWorkspace, compute,
};
