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
//! `rnmpc_ocp::nlp::Solver::final_kkt`). The `p` right-hand sides `-M` are solved as one
//! row-major block by an `L D L^T` with pivot pairs of the equilibrated `K`, refined
//! against the exact `K` ([`FinalSystem::solve_columns`]); the exact Hessian is then
//! `L_theta,theta + M' (dz*/dtheta)`, accumulated row by row over the non-zeros of `M`.
//! The last form above shows it is symmetric; it is symmetrised against rounding.
//! `L_theta,theta` alone is the paper's approximation of the Hessian.
//!
//! [`SensitivityWorkspace`] keeps the buffers (solution point, parameter derivatives,
//! right-hand sides, the [`FinalSystem`] factorisation) across calls of the same
//! structure, so that a warm call allocates nothing; [`compute`] is the one-off form.
//!
//! The parts:
//! - [`final_system`]: the final KKT system's equilibration, its `L D L^T` with pivot
//!   pairs, multi-column solves and the Schur complement `M' K^-1 M`;
//! - [`kkt`]: an independent assembly of the same system with an equilibrated sparse LU,
//!   the fallback and cross-check;
//! - [`sensitivity`]: the equations above, the options and the results;
//! - [`robust_ocp`]: [`ParametricNlp`] for the robust NMPC of `rnmpc-ocp`.
//!
//! The problem supplies its parameter derivatives through [`ParametricNlp`], as it
//! supplies its gradient and Hessian through `rnmpc_ocp::nlp::Nlp`: they are closed forms
//! of its own stage functions (for the robust NMPC, in the OCP's transcription).
#![deny(missing_docs)]

pub mod final_system;
pub mod kkt;
pub mod robust_ocp;
pub mod sensitivity;

pub use final_system::FinalSystem;
pub use sensitivity::{
    KKT_RESIDUAL_LIMIT, KktSource, ParameterDerivatives, ParametricNlp, RowSensitivity,
    SensitivityError, SensitivityOptions, SensitivityResult, SensitivityWorkspace, compute,
};
