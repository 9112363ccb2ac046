//! The user-facing nonlinear program, in IPOPT's shape.
//!
//! The solver treats
//!
//! ```text
//!     min_x  f(x)
//!     s.t.   g_l <= g(x) <= g_u,
//!            x_l <= x    <= x_u,
//! ```
//!
//! with `f: R^n -> R`, `g: R^n -> R^m`. Infinite bounds (`f64::INFINITY`,
//! `f64::NEG_INFINITY`, or any value beyond [`INFINITE_BOUND`] in magnitude) mean no bound;
//! `g_l[i] == g_u[i]` makes row `i` an equality and `x_l[j] == x_u[j]` fixes variable `j`
//! (a fixed variable is removed from the linear systems, as IPOPT's
//! `fixed_variable_treatment = make_parameter` does).
//!
//! The Lagrangian has IPOPT's sign convention,
//!
//! ```text
//!     L(x, lambda) = sigma_f f(x) + lambda' g(x),
//! ```
//!
//! and the bound multipliers `z_l, z_u >= 0` satisfy
//! `grad f + J' lambda - z_l + z_u = 0` at a solution.
//!
//! Sparsity patterns are stated **once** (row and column indices of the constraint Jacobian
//! and of the lower triangle of the Lagrangian Hessian); afterwards every evaluation writes
//! values only, into slices the solver owns, in the order of the stated pattern. Duplicate
//! index pairs are allowed and their values are summed. Evaluation callbacks may fail
//! (a domain error, a non-finite intermediate): they return [`EvalError`] and the solver
//! reacts (it shortens the step, or ends with an `InvalidNumber` status).

/// Bounds at or beyond this magnitude are treated as infinite (IPOPT's
/// `nlp_upper_bound_inf` / `nlp_lower_bound_inf`).
pub const INFINITE_BOUND: f64 = 1e19;

/// A user callback could not evaluate at the given point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EvalError;

impl std::fmt::Display for EvalError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the problem's callback could not evaluate at this point")
    }
}

impl std::error::Error for EvalError {}

/// Result of an evaluation callback.
pub type EvalResult<T> = Result<T, EvalError>;

/// A smooth nonlinear program with sparse first and second derivatives.
///
/// Structure queries (`num_*`, `bounds`, `*_structure`, `*_nnz`) must return the same
/// answers for the whole life of a solver workspace built from the problem. Evaluations
/// take `&mut self` so that an implementation may keep caches or scratch buffers; they must
/// not allocate if the caller wants an allocation-free solve.
pub trait Nlp {
    /// Number of variables `n`.
    fn num_variables(&self) -> usize;

    /// Number of constraints `m`.
    fn num_constraints(&self) -> usize;

    /// Writes the variable bounds `x_l, x_u` (length `n`) and constraint bounds `g_l, g_u`
    /// (length `m`).
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]);

    /// Writes the default starting point (length `n`).
    fn initial_point(&self, x: &mut [f64]);

    /// Number of stated entries of the constraint Jacobian.
    fn jacobian_nnz(&self) -> usize;

    /// Writes the (row, column) indices of the Jacobian entries, `row < m`, `col < n`.
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]);

    /// Number of stated entries of the lower triangle of the Lagrangian Hessian.
    fn hessian_nnz(&self) -> usize;

    /// Writes the (row, column) indices of the Hessian entries, lower triangle:
    /// `col <= row < n`.
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]);

    /// Objective value `f(x)`.
    ///
    /// # Errors
    /// [`EvalError`] when `f` cannot be evaluated at `x`.
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64>;

    /// Objective gradient, written into `grad` (length `n`).
    ///
    /// # Errors
    /// [`EvalError`] when the gradient cannot be evaluated at `x`.
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()>;

    /// Constraint values, written into `g` (length `m`).
    ///
    /// # Errors
    /// [`EvalError`] when `g` cannot be evaluated at `x`.
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()>;

    /// Jacobian values in the order of [`Nlp::jacobian_structure`].
    ///
    /// # Errors
    /// [`EvalError`] when the Jacobian cannot be evaluated at `x`.
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> EvalResult<()>;

    /// Values of the lower triangle of `obj_factor * hess f(x) + sum_i lambda_i hess g_i(x)`
    /// in the order of [`Nlp::hessian_structure`].
    ///
    /// # Errors
    /// [`EvalError`] when the Hessian cannot be evaluated at `x`.
    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> EvalResult<()>;

    /// The stages of a problem shaped like an optimal control problem, or `None` (the
    /// default). With stages, [`LinearSolverKind::Riccati`](super::LinearSolverKind),
    /// `Stagewise` or `Auto` factorises the Newton matrix stage by stage, in time linear
    /// in their number.
    ///
    /// Like the other structure queries this must not change during a workspace's life.
    fn stages(&self) -> Option<Stages> {
        None
    }
}

/// The stage of each variable and of each constraint row of a problem
/// ([`Nlp::stages`]). For the stagewise factorisation every Jacobian and Hessian entry
/// must join a variable and a row (or two variables) of the same stage or of adjacent
/// stages (stage numbers that differ by one); an OCP puts `x_k, u_k` and the rows of
/// stage `k` in stage `k`, and the dynamics row that defines `x_{k+1}` in stage `k + 1`
/// with the state it defines.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stages {
    /// Stage of each variable (length `n`).
    pub variable: Vec<usize>,
    /// Stage of each constraint row (length `m`).
    pub constraint: Vec<usize>,
}

impl<P: Nlp + ?Sized> Nlp for &mut P {
    fn num_variables(&self) -> usize {
        (**self).num_variables()
    }
    fn num_constraints(&self) -> usize {
        (**self).num_constraints()
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        (**self).bounds(x_l, x_u, g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        (**self).initial_point(x)
    }
    fn jacobian_nnz(&self) -> usize {
        (**self).jacobian_nnz()
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        (**self).jacobian_structure(rows, cols)
    }
    fn hessian_nnz(&self) -> usize {
        (**self).hessian_nnz()
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        (**self).hessian_structure(rows, cols)
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        (**self).objective(x)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()> {
        (**self).gradient(x, grad)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        (**self).constraints(x, g)
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> EvalResult<()> {
        (**self).jacobian_values(x, values)
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> EvalResult<()> {
        (**self).hessian_values(x, obj_factor, lambda, values)
    }
    fn stages(&self) -> Option<Stages> {
        (**self).stages()
    }
}
