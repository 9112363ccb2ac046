//! `rnmpc-sens`: sensitivities of a parametric NLP's solution.
//!
//! For `min_x f(x; theta) s.t. g(x; theta) in [g_l, g_u]`, with Lagrangian
//! `L = f + lambda' g` and a primal-dual solution `z* = (x*, lambda*)`:
//!
//! ```text
//!   dV/dtheta      = dL/dtheta (x*, lambda*; theta)                 (envelope theorem)
//!   dz*/dtheta     = -K^-1 dr/dtheta                                (implicit functions)
//!   d2V/dtheta2    = L_thth + L_thz dz*/dtheta                      (total derivative)
//! ```
//!
//! where `K` is the KKT matrix of the interior-point solver at the solution and `r` its
//! residual. The sensitivity computations reuse the solver's final factorisation of `K`.
//! This crate is filled by the robust-NMPC sensitivity work; it depends on `rnmpc-ocp`
//! only.
#![deny(missing_docs)]
