//! Outcomes, errors, results and per-iteration records of the interior-point solver.
//!
//! A [`Solution`] holds the primal point `x`, the constraint values `g(x)`, the
//! multipliers with IPOPT's signs (`grad f + J' lambda - z_l + z_u = 0`, `z_l, z_u >= 0`)
//! and the [`Statistics`] of the run; the [`Status`] says how the run ended. Misuse (bad
//! settings, inconsistent problem data) is a [`SolverError`], never a status.

/// How a solve ended (modelled on IPOPT's `SolverReturn`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Status {
    /// `E_0 <= tol` and the unscaled tolerances hold.
    Solved,
    /// The acceptable-level test held for `acceptable_iter` consecutive iterations.
    SolvedToAcceptableLevel,
    /// `max_iter` iterations were done.
    MaxIterations,
    /// `max_wall_time` was exceeded.
    MaxWallTime,
    /// The restoration phase converged to a stationary point of the l1 infeasibility
    /// with a non-zero infeasibility: the problem is (locally) infeasible.
    LocalInfeasibility,
    /// The restoration phase could not find an acceptable point.
    RestorationFailed,
    /// A callback failed or returned a non-finite value at an accepted point.
    InvalidNumber,
    /// The Newton system could not be solved, even with the largest regularisation.
    ErrorInStepComputation,
    /// `||x||_inf` exceeded `diverging_iterates_tol`.
    DivergingIterates,
    /// The search direction became negligibly small for many iterations while the
    /// iterate was not optimal.
    SearchDirectionTooSmall,
}

impl Status {
    /// True for [`Status::Solved`] and [`Status::SolvedToAcceptableLevel`].
    pub fn is_success(self) -> bool {
        matches!(self, Status::Solved | Status::SolvedToAcceptableLevel)
    }
}

/// Misuse of the solver or inconsistent problem data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolverError {
    /// A setting is out of range.
    #[error("setting `{field}` has an invalid value {value}")]
    InvalidSetting {
        /// Name of the offending field of [`super::Settings`].
        field: &'static str,
        /// Its value (integers and booleans converted to `f64`).
        value: f64,
    },
    /// A length does not match the problem's dimensions.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What has the wrong length.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A Jacobian structure index lies outside `m x n`.
    #[error("jacobian entry {entry} has index ({row}, {col}) outside the {m} x {n} matrix")]
    JacobianIndexOutOfRange {
        /// Position in the stated structure.
        entry: usize,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
        /// Number of constraints.
        m: usize,
        /// Number of variables.
        n: usize,
    },
    /// A Hessian structure index lies outside `n x n`.
    #[error("hessian entry {entry} has index ({row}, {col}) outside the {n} x {n} matrix")]
    HessianIndexOutOfRange {
        /// Position in the stated structure.
        entry: usize,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
        /// Number of variables.
        n: usize,
    },
    /// An entry of sparse right-hand-side columns lies outside `rows x ncols`.
    #[error("{what} entry {entry} has index ({row}, {col}) outside the {rows} x {ncols} block")]
    ColumnEntryOutOfRange {
        /// Which block (`"b_x"` or `"b_g"`).
        what: &'static str,
        /// Position in the triplets.
        entry: usize,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
        /// Number of rows of the block.
        rows: usize,
        /// Number of columns.
        ncols: usize,
    },
    /// A Hessian structure entry lies in the strict upper triangle.
    #[error("hessian entry {entry} at ({row}, {col}) is in the strict upper triangle")]
    HessianUpperTriangle {
        /// Position in the stated structure.
        entry: usize,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
    },
    /// A variable has `x_l > x_u` (or a NaN bound).
    #[error("variable {index} has inconsistent bounds {lower} > {upper}")]
    InconsistentVariableBounds {
        /// Variable index.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A constraint has `g_l > g_u` (or a NaN bound).
    #[error("constraint {index} has inconsistent bounds {lower} > {upper}")]
    InconsistentConstraintBounds {
        /// Constraint index.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A warm start has a vector of the wrong length.
    #[error("warm start vector `{field}` has length {got}, expected {expected}")]
    WarmStartLength {
        /// Which vector.
        field: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The problem's dimensions or sparsity structure differ from the one the workspace
    /// was built for.
    #[error("the problem's structure differs from the workspace's: {what}")]
    StructureChanged {
        /// What differs.
        what: &'static str,
    },
    /// The sparse symbolic analysis failed (out of memory or index overflow).
    #[error("sparse symbolic factorisation failed: {0}")]
    SymbolicFactorization(String),
    /// No solve has produced a final iterate yet, or the final KKT matrix is singular.
    #[error("final KKT system unavailable: {0}")]
    KktUnavailable(&'static str),
}

/// Counters and timers of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Statistics {
    /// Iterations of the main algorithm, restoration iterations included.
    pub iterations: usize,
    /// Iterations spent in the restoration phase.
    pub restoration_iterations: usize,
    /// Number of times the restoration phase was entered.
    pub restoration_calls: usize,
    /// Objective evaluations.
    pub objective_evaluations: usize,
    /// Gradient evaluations.
    pub gradient_evaluations: usize,
    /// Constraint evaluations.
    pub constraint_evaluations: usize,
    /// Jacobian evaluations.
    pub jacobian_evaluations: usize,
    /// Hessian evaluations.
    pub hessian_evaluations: usize,
    /// Numeric factorisations of the KKT matrix.
    pub factorizations: usize,
    /// Factorisations rejected because of wrong inertia or singularity (each triggers
    /// a larger `delta_w` or a `delta_c`).
    pub inertia_corrections: usize,
    /// Wall time spent in the problem's callbacks, seconds.
    pub time_evaluation: f64,
    /// Wall time spent in numeric factorisations and triangular solves, seconds.
    pub time_factorization: f64,
    /// Remaining wall time of the solve, seconds.
    pub time_other: f64,
    /// Total wall time of the solve, seconds.
    pub time_total: f64,
}

/// Result of a solve, owned by the [`super::Solver`] and overwritten by the next solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// How the solve ended.
    pub status: Status,
    /// Final primal point (length `n`).
    pub x: Vec<f64>,
    /// Objective `f(x)`.
    pub objective: f64,
    /// Constraint values `g(x)` (length `m`).
    pub g: Vec<f64>,
    /// Constraint multipliers, IPOPT's sign: `grad f + J' lambda - z_l + z_u = 0`
    /// (length `m`).
    pub lambda: Vec<f64>,
    /// Multipliers of the lower variable bounds, `>= 0` (length `n`; 0 for absent
    /// bounds; for fixed variables the value that closes the stationarity equation).
    pub z_l: Vec<f64>,
    /// Multipliers of the upper variable bounds, `>= 0` (length `n`).
    pub z_u: Vec<f64>,
    /// Barrier parameter at the end.
    pub mu: f64,
    /// Unscaled constraint violation `max_i dist(g_i(x), [g_l_i, g_u_i])` at the end.
    pub constr_viol: f64,
    /// Unscaled dual infeasibility `||grad L||_inf` at the end.
    pub dual_inf: f64,
    /// Counters and timers.
    pub statistics: Statistics,
}

impl Solution {
    pub(crate) fn empty(n: usize, m: usize) -> Self {
        Self {
            status: Status::MaxIterations,
            x: vec![0.0; n],
            objective: f64::NAN,
            g: vec![0.0; m],
            lambda: vec![0.0; m],
            z_l: vec![0.0; n],
            z_u: vec![0.0; n],
            mu: 0.0,
            constr_viol: f64::NAN,
            dual_inf: f64::NAN,
            statistics: Statistics::default(),
        }
    }
}

/// A primal-dual starting point (usually a previous [`Solution`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WarmStart {
    /// Primal point (length `n`).
    pub x: Vec<f64>,
    /// Constraint multipliers (length `m`), used with `warm_start_init_point`.
    pub lambda: Vec<f64>,
    /// Lower bound multipliers (length `n`), used with `warm_start_init_point`.
    pub z_l: Vec<f64>,
    /// Upper bound multipliers (length `n`), used with `warm_start_init_point`.
    pub z_u: Vec<f64>,
}

impl WarmStart {
    /// Copies the primal and dual point of a solution.
    pub fn from_solution(solution: &Solution) -> Self {
        Self {
            x: solution.x.clone(),
            lambda: solution.lambda.clone(),
            z_l: solution.z_l.clone(),
            z_u: solution.z_u.clone(),
        }
    }

    /// Overwrites `self` with a solution's point without reallocating when the lengths
    /// already match.
    pub fn copy_from_solution(&mut self, solution: &Solution) {
        self.x.clone_from(&solution.x);
        self.lambda.clone_from(&solution.lambda);
        self.z_l.clone_from(&solution.z_l);
        self.z_u.clone_from(&solution.z_u);
    }
}

/// One line of the iteration log, handed to an [`IterationObserver`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IterationInfo {
    /// Iteration counter (restoration iterations included).
    pub iter: usize,
    /// True inside the restoration phase (IPOPT marks these with `r`).
    pub restoration: bool,
    /// Objective of the original problem at the iterate (in restoration: of the
    /// restoration problem).
    pub objective: f64,
    /// Constraint violation `||c||_inf` (`inf_pr`).
    pub inf_pr: f64,
    /// Dual infeasibility `||grad L||_inf` (`inf_du`).
    pub inf_du: f64,
    /// Barrier parameter.
    pub mu: f64,
    /// Max-norm of the primal step (`||d||`), 0 at iteration 0.
    pub d_norm: f64,
    /// Hessian regularisation `delta_w` of the step (`lg(rg)`), 0 if none.
    pub regularization: f64,
    /// Dual step length.
    pub alpha_du: f64,
    /// Primal step length.
    pub alpha_pr: f64,
    /// Number of backtracking trials of the line search (`ls`).
    pub ls_trials: usize,
    /// A second-order correction was accepted.
    pub soc: bool,
}

/// Called once per iteration, e.g. to record traces.
pub trait IterationObserver {
    /// Receives the record of one iteration.
    fn observe(&mut self, info: &IterationInfo);
}

impl<F: FnMut(&IterationInfo)> IterationObserver for F {
    fn observe(&mut self, info: &IterationInfo) {
        self(info)
    }
}
