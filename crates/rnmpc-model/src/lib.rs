//! `rnmpc-model`: what a (robust) NMPC needs to know about a model, and its derivatives.
//!
//! A model is written **once**, generic over a [`Scalar`] type, and every derivative the
//! optimiser and the sensitivity analysis need comes from forward-mode automatic
//! differentiation (the `num-dual` crate) by evaluating the same code on dual numbers:
//!
//! * [`Dynamics`]: discrete dynamics with a disturbance, `x+ = f(x, u, d)`;
//!   [`ContinuousDynamics`] plus the [`Rk4`] combinator give one.
//! * [`StageCost`] `l(x, u; r)`, [`TerminalCost`] `T(x; r)` (with the stage's reference
//!   `r`), and [`InequalityConstraints`] `h(x, u) <= 0`.
//! * [`ad`]: gradients, Jacobians and Hessians of anything written over [`Scalar`]; these
//!   routines are themselves generic over the scalar, so they nest: the Hessian of a
//!   function that uses `df/dx` (third derivatives of `f`) is one call
//!   ([`covariance`] is the case robust MPC needs).
//! * [`jet`]: second-order jets in a few directions, for models whose Jacobians' first
//!   and second derivatives are wanted in one pass (the closed-form Hessian of the OCP).
//! * [`unicycle`], [`tracking`], [`obstacles`]: the wheeled mobile robot's model, the
//!   quadratic tracking cost and the elliptic obstacle constraints of the reproduction.
//!
//! Nothing here knows about solvers.
#![deny(missing_docs)]

pub mod ad;
pub mod covariance;
pub mod jet;
pub mod linalg;
pub mod model;
pub mod obstacles;
pub mod rk4;
pub mod scalar;
pub mod special;
pub mod tracking;
pub mod unicycle;

pub use model::{
    ContinuousDynamics, Dims, DimsKernel, Dynamics, FixedDims, InequalityConstraints, RuntimeDims,
    StageCost, StageDims, TerminalCost,
};
pub use rk4::{Rk4, rk4_step};
pub use scalar::Scalar;
