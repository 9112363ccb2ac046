//! A general sparse primal-dual interior-point NLP solver (IPOPT's class).
//!
//! Nothing here knows about MPC: [`Nlp`] is the problem, the solver works on any
//! implementation of it.

pub mod problem;

pub use problem::{EvalError, EvalResult, INFINITE_BOUND, Nlp};
