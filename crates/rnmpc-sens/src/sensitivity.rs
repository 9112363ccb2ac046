//! The sensitivity computation (see the crate docs for the equations).

use rnmpc_ocp::nlp::{Nlp, Solution, Solver, SolverError};

use crate::final_system::FinalSystem;
use crate::kkt::OwnKkt;

/// The derivatives of a problem with respect to its `p` parameters at `(x, lambda)`.
///
/// Sparse blocks are triplets; duplicates are summed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParameterDerivatives {
    /// `dL/dtheta` (length `p`).
    pub gradient: Vec<f64>,
    /// `d2L/dtheta2`, dense row-major `p x p`.
    pub hessian: Vec<f64>,
    /// `d2L/(dx dtheta)` as `(variable, parameter, value)`.
    pub mixed: Vec<(usize, usize, f64)>,
    /// `dg/dtheta` as `(row, parameter, value)`.
    pub constraints: Vec<(usize, usize, f64)>,
}

/// An NLP whose objective and constraints depend on parameters `theta` (its bounds do
/// not).
pub trait ParametricNlp: Nlp {
    /// Number of parameters `p`.
    fn num_parameters(&self) -> usize;

    /// `dL/dtheta` at `(x, lambda)`, `L = f + lambda' g`, into `gradient` (length `p`).
    fn parameter_gradient(&self, x: &[f64], lambda: &[f64], gradient: &mut [f64]);

    /// All parameter derivatives at `(x, lambda)`.
    fn parameter_derivatives(&self, x: &[f64], lambda: &[f64], out: &mut ParameterDerivatives);
}

/// The largest backward error of the solver's final KKT solve accepted for the
/// sensitivities; above it they switch to the equilibrated LU of [`crate::kkt`]. The error
/// is the one [`FinalSystem::solve_columns`] reports: normwise, of the symmetrically
/// equilibrated system, `||S (b - K v)|| / (||S b|| + ||S K S|| ||S^-1 v||)`.
pub const KKT_RESIDUAL_LIMIT: f64 = 1e-10;

/// The backward error the refinement of the solver's final KKT solve aims at (it stops
/// there, or when a step no longer halves the error).
const KKT_REFINEMENT_TARGET: f64 = 1e-12;

/// What to compute (`dV/dtheta` always).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensitivityOptions {
    /// The paper's Hessian `d2L/dtheta2`.
    pub paper_hessian: bool,
    /// The primal-dual sensitivity `dz*/dtheta` (`dx_dtheta`, `dlambda_dtheta`).
    pub primal_dual: bool,
    /// The exact Hessian `d2V/dtheta2` (implies `paper_hessian`, which it contains).
    /// Without `primal_dual` it is the Schur complement of the final KKT system
    /// ([`FinalSystem::schur_complement`]), about half the work of the columns of
    /// `dz*/dtheta`; with it, it is assembled from those columns.
    pub exact_hessian: bool,
    /// Keep the final KKT system for the sensitivities of a few variables
    /// ([`SensitivityWorkspace::rows_into`], e.g. a policy's first input), which solve
    /// one column per variable instead of one per parameter.
    pub rows: bool,
}

impl SensitivityOptions {
    /// The gradient only (the cheapest: first derivatives of the stage functions).
    pub const GRADIENT: Self = Self {
        paper_hessian: false,
        primal_dual: false,
        exact_hessian: false,
        rows: false,
    };

    /// The gradient and both Hessians, without `dz*/dtheta` (what second-order LSTDQ
    /// needs of `Q`).
    pub const HESSIAN: Self = Self {
        paper_hessian: true,
        primal_dual: false,
        exact_hessian: true,
        rows: false,
    };

    /// Whether these options need the solver's final KKT system.
    pub fn needs_final_system(&self) -> bool {
        self.primal_dual || self.exact_hessian || self.rows
    }
}

impl Default for SensitivityOptions {
    /// Everything.
    fn default() -> Self {
        Self {
            paper_hessian: true,
            primal_dual: true,
            exact_hessian: true,
            rows: true,
        }
    }
}

/// Sensitivities of one solution.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensitivityResult {
    /// `V = f(x*)`.
    pub value: f64,
    /// `dV/dtheta` (length `p`).
    pub gradient: Vec<f64>,
    /// The paper's Hessian `d2L/dtheta2`, row-major `p x p` (empty unless requested).
    pub paper_hessian: Vec<f64>,
    /// The exact Hessian `d2V/dtheta2`, row-major `p x p` (empty unless requested).
    pub exact_hessian: Vec<f64>,
    /// `dx*/dtheta`, row-major `n x p` (empty unless requested).
    pub dx_dtheta: Vec<f64>,
    /// `dlambda*/dtheta`, row-major `m x p` (empty unless requested).
    pub dlambda_dtheta: Vec<f64>,
    /// The worst relative residual of the KKT solves.
    pub kkt_residual: f64,
    /// Which factorisation the KKT solves used.
    pub kkt_source: KktSource,
    /// The exact Hessian came from the Schur complement of the final KKT system
    /// ([`FinalSystem::schur_complement`]; `kkt_residual` is then its check's backward
    /// error), not from the columns of `dz*/dtheta`.
    pub schur_complement: bool,
}

/// The factorisation behind the sensitivities.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum KktSource {
    /// The solver's own final LDL^T factorisation.
    #[default]
    Solver,
    /// The independent equilibrated LU of [`crate::kkt`].
    Equilibrated,
}

impl SensitivityResult {
    /// Row `i` of `dx*/dtheta` (the sensitivity of variable `i`).
    pub fn dx_row(&self, i: usize) -> &[f64] {
        let p = self.gradient.len();
        &self.dx_dtheta[i * p..(i + 1) * p]
    }
}

/// The sensitivities of selected variables ([`SensitivityWorkspace::rows_into`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RowSensitivity {
    /// `dx_i*/dtheta` of each selected variable `i`, row-major `r x p`.
    pub dx_dtheta: Vec<f64>,
    /// `dx_i*/dc_j` of each selected variable `i` and selected constraint row `j`, where
    /// `c_j` is a constant the row subtracts (`g_j(x) - c_j`, e.g. an initial state
    /// `x_0 - s`), row-major `r x q`.
    pub dx_drhs: Vec<f64>,
    /// The backward error of the KKT solves.
    pub kkt_residual: f64,
    /// Which factorisation solved them.
    pub kkt_source: KktSource,
}

/// Why sensitivities could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SensitivityError {
    /// The solve did not succeed; its sensitivities mean nothing.
    #[error("the solve ended with status {0:?}; no sensitivities")]
    NotConverged(rnmpc_ocp::nlp::Status),
    /// The final KKT system could not be used.
    #[error(transparent)]
    Kkt(#[from] SolverError),
    /// The final KKT matrix is singular (also for the fallback factorisation).
    #[error("the final KKT matrix is singular")]
    Singular,
}

/// Sensitivities of the solver's last solution of `problem` (a fresh
/// [`SensitivityWorkspace`]; reuse one for repeated calls).
///
/// # Errors
/// [`SensitivityError::NotConverged`] for a failed solve, [`SensitivityError::Kkt`] when
/// the final KKT matrix is unavailable or singular.
pub fn compute<P: ParametricNlp + ?Sized>(
    solver: &mut Solver,
    problem: &mut P,
    options: SensitivityOptions,
) -> Result<SensitivityResult, SensitivityError> {
    let mut out = SensitivityResult::default();
    SensitivityWorkspace::new().compute_into(solver, problem, options, &mut out)?;
    Ok(out)
}

/// Buffers reused across [`SensitivityWorkspace::compute_into`] calls: the solution
/// point, the parameter derivatives and the fallback factorisation. With the same
/// problem structure and a result whose vectors already have their sizes, a call does
/// not allocate (unless it falls back to the LU of [`crate::kkt`]).
#[derive(Debug, Default)]
pub struct SensitivityWorkspace {
    x: Vec<f64>,
    lambda: Vec<f64>,
    derivatives: ParameterDerivatives,
    rhs_x: Vec<f64>,
    rhs_g: Vec<f64>,
    /// `B' K^-1 B` of the Schur-complement path (`p x p`).
    schur: Vec<f64>,
    /// Skip the final system's factorisation and use the LU of [`crate::kkt`] directly.
    own_kkt_only: bool,
    /// The factorisation of the solver's final KKT system, kept across calls.
    final_system: FinalSystem,
}

/// `v` resized to `len` and zeroed (allocates only when it grows).
fn zeroed(v: &mut Vec<f64>, len: usize) {
    v.clear();
    v.resize(len, 0.0);
}

impl SensitivityWorkspace {
    /// The sensitivities of the variables `variables` of the solver's last solution of
    /// `problem`: `dx_i*/dtheta` and `dx_i*/dc_j` for the constants `c_j` subtracted by
    /// the rows `rhs_rows` (see [`RowSensitivity`]), by the adjoint of the final KKT
    /// system. `K` is symmetric, so with `Y = K^-1 [E; 0]` (`E` the unit columns of the
    /// selected variables, `r` solves instead of `p`)
    ///
    /// ```text
    ///   dx_i/dtheta = -Y_i' [L_x,theta ; g_theta],     dx_i/dc_j = (Y_i)_{g_j},
    /// ```
    ///
    /// the second because `d(g_j - c_j)/dc_j = -1`. The solve needs the final KKT system
    /// (a solve with [`SensitivityOptions::needs_final_system`]); when it is unavailable
    /// or inaccurate, the equilibrated LU of [`crate::kkt`] solves instead.
    ///
    /// # Errors
    /// As [`compute`]; an index out of range is [`SensitivityError::Kkt`] with
    /// [`SolverError::DimensionMismatch`].
    pub fn rows_into<P: ParametricNlp + ?Sized>(
        &mut self,
        solver: &mut Solver,
        problem: &mut P,
        variables: &[usize],
        rhs_rows: &[usize],
        out: &mut RowSensitivity,
    ) -> Result<(), SensitivityError> {
        let solution: &Solution = solver.solution();
        if !solution.status.is_success() {
            return Err(SensitivityError::NotConverged(solution.status));
        }
        let (n, m, p) = (
            problem.num_variables(),
            problem.num_constraints(),
            problem.num_parameters(),
        );
        let r = variables.len();
        if let Some(&bad) = variables
            .iter()
            .find(|&&i| i >= n)
            .or_else(|| rhs_rows.iter().find(|&&j| j >= m))
        {
            return Err(SensitivityError::Kkt(SolverError::DimensionMismatch {
                what: "selected variable or row index",
                expected: n.max(m),
                got: bad,
            }));
        }
        self.x.clone_from(&solution.x);
        self.lambda.clone_from(&solution.lambda);
        problem.parameter_derivatives(&self.x, &self.lambda, &mut self.derivatives);
        zeroed(&mut self.rhs_x, n * r);
        zeroed(&mut self.rhs_g, m * r);
        for (c, &i) in variables.iter().enumerate() {
            self.rhs_x[i * r + c] = 1.0;
        }
        out.kkt_source = KktSource::Solver;
        let first = if self.own_kkt_only {
            Err(SolverError::KktUnavailable("not requested"))
        } else {
            self.final_system.solve_columns(
                solver,
                &mut self.rhs_x,
                &mut self.rhs_g,
                r,
                KKT_REFINEMENT_TARGET,
            )
        };
        out.kkt_residual = match first {
            Ok(res) if res <= KKT_RESIDUAL_LIMIT => res,
            Ok(_) | Err(SolverError::KktUnavailable(_)) => {
                let k =
                    OwnKkt::new(problem, solver.solution()).ok_or(SensitivityError::Singular)?;
                out.kkt_source = KktSource::Equilibrated;
                let (mut cx, mut cg) = (vec![0.0; n], vec![0.0; m]);
                let mut worst = 0.0f64;
                for (c, &i) in variables.iter().enumerate() {
                    cx.fill(0.0);
                    cg.fill(0.0);
                    cx[i] = 1.0;
                    worst = worst.max(k.solve(&mut cx, &mut cg));
                    for j in 0..n {
                        self.rhs_x[j * r + c] = cx[j];
                    }
                    for j in 0..m {
                        self.rhs_g[j * r + c] = cg[j];
                    }
                }
                worst
            }
            Err(other) => return Err(other.into()),
        };
        let (yx, yg) = (&self.rhs_x, &self.rhs_g);
        zeroed(&mut out.dx_dtheta, r * p);
        for &(j, t, v) in &self.derivatives.mixed {
            for c in 0..r {
                out.dx_dtheta[c * p + t] -= yx[j * r + c] * v;
            }
        }
        for &(row, t, v) in &self.derivatives.constraints {
            for c in 0..r {
                out.dx_dtheta[c * p + t] -= yg[row * r + c] * v;
            }
        }
        let q = rhs_rows.len();
        zeroed(&mut out.dx_drhs, r * q);
        for c in 0..r {
            for (k, &row) in rhs_rows.iter().enumerate() {
                out.dx_drhs[c * q + k] = yg[row * r + c];
            }
        }
        Ok(())
    }

    /// An empty workspace (buffers are sized by the first call).
    pub fn new() -> Self {
        Self::default()
    }

    /// The factorisation of the solver's final KKT system that the sensitivities use
    /// (for solves of one's own, and for its equilibration's memory).
    pub fn final_system(&mut self) -> &mut FinalSystem {
        &mut self.final_system
    }

    /// [`SensitivityWorkspace::final_system`], read-only (e.g. for its equilibration).
    pub fn final_system_ref(&self) -> &FinalSystem {
        &self.final_system
    }

    /// Which factorisation solves for `dz*/dtheta`: [`KktSource::Solver`] (the default:
    /// the solver's own, with the LU of [`crate::kkt`] as the fallback) or
    /// [`KktSource::Equilibrated`] (that LU only, e.g. to cross-check).
    pub fn set_kkt_source(&mut self, source: KktSource) {
        self.own_kkt_only = source == KktSource::Equilibrated;
    }

    /// Sensitivities of the solver's last solution of `problem`, written into `out`
    /// (its vectors are resized; fields not requested are left empty).
    ///
    /// `dz*/dtheta` solves the final KKT system for the `p` right-hand sides
    /// `-[L_x,theta ; g_theta]` at once ([`FinalSystem::solve_columns`], the solver's own
    /// factorisation of the equilibrated matrix, refined against the exact one). If that
    /// factorisation is unavailable or its backward error exceeds [`KKT_RESIDUAL_LIMIT`],
    /// the equilibrated LU of [`crate::kkt`] solves them instead.
    ///
    /// The exact Hessian without `dz*/dtheta` (`primal_dual` off) is
    /// `L_theta,theta - B' K^-1 B`, `B = [L_x,theta ; g_theta]`, by
    /// [`FinalSystem::schur_complement`]. When its check's backward error exceeds
    /// [`KKT_RESIDUAL_LIMIT`], when the factor's growth predicts that it would (then the
    /// complement is not even computed), or when the factorisation is unavailable, the
    /// columns are solved as above (refined, or by the LU) and the Hessian assembled from
    /// them; [`SensitivityResult::schur_complement`] tells which.
    ///
    /// # Errors
    /// As [`compute`].
    pub fn compute_into<P: ParametricNlp + ?Sized>(
        &mut self,
        solver: &mut Solver,
        problem: &mut P,
        options: SensitivityOptions,
        out: &mut SensitivityResult,
    ) -> Result<(), SensitivityError> {
        let solution: &Solution = solver.solution();
        if !solution.status.is_success() {
            return Err(SensitivityError::NotConverged(solution.status));
        }
        self.x.clone_from(&solution.x);
        self.lambda.clone_from(&solution.lambda);
        let (x, lambda) = (&self.x, &self.lambda);
        out.value = solution.objective;
        let (n, m, p) = (
            problem.num_variables(),
            problem.num_constraints(),
            problem.num_parameters(),
        );
        let want_dz = options.primal_dual || options.exact_hessian;
        out.kkt_residual = 0.0;
        out.kkt_source = KktSource::Solver;
        out.schur_complement = false;
        out.exact_hessian.clear();
        out.dx_dtheta.clear();
        out.dlambda_dtheta.clear();
        if !want_dz && !options.paper_hessian {
            zeroed(&mut out.gradient, p);
            out.paper_hessian.clear();
            problem.parameter_gradient(x, lambda, &mut out.gradient);
            return Ok(());
        }
        let d = &mut self.derivatives;
        problem.parameter_derivatives(x, lambda, d);
        out.gradient.clone_from(&d.gradient);
        out.paper_hessian.clone_from(&d.hessian);
        if !want_dz {
            return Ok(());
        }
        if options.exact_hessian && !options.primal_dual && !self.own_kkt_only {
            // (every entry is written: no zeroing)
            self.schur.resize(p * p, 0.0);
            let limit = KKT_RESIDUAL_LIMIT;
            match self.final_system.schur_complement(
                solver,
                &d.mixed,
                &d.constraints,
                p,
                &mut self.schur,
                limit,
            ) {
                Ok(err) if err <= KKT_RESIDUAL_LIMIT => {
                    // d2V = L_tt + B' dz = L_tt - B' K^-1 B.
                    let (h, lt, sc) = (&mut out.exact_hessian, &d.hessian, &self.schur);
                    h.resize(p * p, 0.0);
                    for a in 0..p {
                        for b in 0..=a {
                            let v = 0.5 * (lt[a * p + b] + lt[b * p + a]) - sc[a * p + b];
                            h[a * p + b] = v;
                            h[b * p + a] = v;
                        }
                    }
                    out.kkt_residual = err;
                    out.schur_complement = true;
                    return Ok(());
                }
                // inaccurate or unavailable here: the columns below
                Ok(_) | Err(SolverError::KktUnavailable(_)) => {}
                Err(other) => return Err(other.into()),
            }
        }
        // Right-hand sides, one column per parameter, row-major (n x p and m x p, the
        // layout of dx_dtheta and dlambda_dtheta): -[L_x,theta ; g_theta].
        let (dx, dl) = (&mut out.dx_dtheta, &mut out.dlambda_dtheta);
        zeroed(dx, n * p);
        zeroed(dl, m * p);
        for &(i, t, v) in &d.mixed {
            dx[i * p + t] -= v;
        }
        for &(r, t, v) in &d.constraints {
            dl[r * p + t] -= v;
        }
        let first = if self.own_kkt_only {
            Err(SolverError::KktUnavailable("not requested"))
        } else {
            self.final_system
                .solve_columns(solver, dx, dl, p, KKT_REFINEMENT_TARGET)
        };
        out.kkt_residual = match first {
            Ok(r) if r <= KKT_RESIDUAL_LIMIT => r,
            Ok(_) | Err(SolverError::KktUnavailable(_)) => {
                // The solver's factorisation is missing or inaccurate here: an
                // equilibrated LU of the same matrix instead, column by column.
                let k =
                    OwnKkt::new(problem, solver.solution()).ok_or(SensitivityError::Singular)?;
                out.kkt_source = KktSource::Equilibrated;
                zeroed(&mut self.rhs_x, n);
                zeroed(&mut self.rhs_g, m);
                let (cx, cg) = (&mut self.rhs_x, &mut self.rhs_g);
                let mut worst = 0.0f64;
                for t in 0..p {
                    cx.fill(0.0);
                    cg.fill(0.0);
                    for &(i, tt, v) in &d.mixed {
                        if tt == t {
                            cx[i] -= v;
                        }
                    }
                    for &(r, tt, v) in &d.constraints {
                        if tt == t {
                            cg[r] -= v;
                        }
                    }
                    worst = worst.max(k.solve(cx, cg));
                    for i in 0..n {
                        dx[i * p + t] = cx[i];
                    }
                    for r in 0..m {
                        dl[r * p + t] = cg[r];
                    }
                }
                worst
            }
            Err(other) => return Err(other.into()),
        };
        if options.exact_hessian {
            // d2V = L_tt + L_tx dx + g_t' dlambda, row t += v * (row i of dz).
            let h = &mut out.exact_hessian;
            h.clone_from(&d.hessian);
            for &(i, t, v) in &d.mixed {
                for (hs, z) in h[t * p..(t + 1) * p]
                    .iter_mut()
                    .zip(&dx[i * p..(i + 1) * p])
                {
                    *hs += v * z;
                }
            }
            for &(r, t, v) in &d.constraints {
                for (hs, z) in h[t * p..(t + 1) * p]
                    .iter_mut()
                    .zip(&dl[r * p..(r + 1) * p])
                {
                    *hs += v * z;
                }
            }
            for a in 0..p {
                for b in a + 1..p {
                    let avg = 0.5 * (h[a * p + b] + h[b * p + a]);
                    h[a * p + b] = avg;
                    h[b * p + a] = avg;
                }
            }
        }
        if !options.primal_dual {
            // solved only for the Hessian (the Schur complement's fallback)
            out.dx_dtheta.clear();
            out.dlambda_dtheta.clear();
        }
        Ok(())
    }
}
