//! The reusable solver workspace: validation, the solve driver (main iteration plus
//! restoration phase), the solution, and the final KKT system for sensitivities.
//!
//! # The final KKT system
//!
//! After a solve that ended at a finite iterate, [`Solver::solve_kkt`] solves, in the
//! original variables and constraints,
//!
//! ```text
//!     [ H + Sigma_x    J'   ] [ dx      ]   [ r_x ]
//!     [ J             -D_g  ] [ dlambda ] = [ r_g ]
//! ```
//!
//! at the final iterate, where `H = hess f + sum_i lambda_i hess g_i` (IPOPT sign),
//! `Sigma_x = z_l/(x - x_l) + z_u/(x_u - x)` (terms only for finite bounds),
//! `D_g[i] = 1/Sigma_s[i]` with `Sigma_s = v_l/(s - g_l) + v_u/(g_u - s)` on inequality
//! rows and `D_g[i] = 0` on equality rows. Fixed variables are not unknowns (their
//! `dx` is 0 and their `r_x` is ignored); rows with two infinite bounds are not in the
//! system (their `dlambda` is 0). No inertia-correction term is present. At the robot's
//! converged points `K` has entries up to `1e17` and many (near) zero diagonal entries
//! (covariance entries and states next to equality rows), so the final system is
//! factorised on its own (`final_system`): symmetric Ruiz equilibration `S K S` with
//! power-of-two scales, and the iteration's up-looking `L D L^T` with a pivot pair for
//! every free variable without bounds (1x1 or 2x2 pivots by Bunch and Kaufman's test;
//! symbolic structure built once), exact with no perturbed pivot. Each solve is checked
//! against the exact matrix and refined only when above the tolerance. Solves report the
//! normwise backward error of the equilibrated system,
//! `||S (b - K x)|| / (||S b|| + ||S K S|| ||S^-1 x||)`; on the robot's robust OCP the
//! first solve reaches about `1e-16` (`tests/solver_robust_ocp.rs`).
//! [`Solver::solve_kkt_columns`] solves many right-hand sides at once (row-major),
//! [`Solver::solve_kkt`] one.
//! [`Solver::final_kkt_matrix`] exposes that exact matrix.

use std::io::Write;
use std::time::Instant;

use super::final_system::{Columns, FinalSystem, SparseColumns};
use super::ipm::{Ipm, Output, RestoCheck, RunCtx, RunEnd};
use super::kkt::{NONE, inf_norm};
use super::problem::Nlp;
use super::resto::{RestoData, RestoNlp};
use super::settings::{MuStrategy, PivotPairs, Settings};
use super::types::{IterationObserver, Solution, SolverError, Statistics, Status, WarmStart};

/// The exact final KKT matrix, lower triangle in compressed sparse columns.
///
/// Unknown `t < free_variables.len()` is `dx[free_variables[t]]`, unknown
/// `free_variables.len() + k` is `dlambda[active_rows[k]]`. Column `c` holds the rows
/// `row_idx[col_ptr[c]..col_ptr[c + 1]]` (sorted, `>= c`) with `values` alongside; the
/// matrix is symmetric, so the upper triangle is the transpose.
#[derive(Debug, Clone, Copy)]
pub struct KktMatrixRef<'a> {
    /// Dimension `n_free + m_active`.
    pub dim: usize,
    /// Column pointers (length `dim + 1`).
    pub col_ptr: &'a [usize],
    /// Row indices.
    pub row_idx: &'a [usize],
    /// Values.
    pub values: &'a [f64],
    /// Original indices of the free (non-fixed) variables, in order.
    pub free_variables: &'a [usize],
    /// Original indices of the constraint rows in the system, in order.
    pub active_rows: &'a [usize],
}

impl KktMatrixRef<'_> {
    /// `out = K v` in the reduced numbering (both of length `dim`).
    ///
    /// # Panics
    /// If a length differs from `dim`.
    pub fn multiply(&self, v: &[f64], out: &mut [f64]) {
        assert_eq!(v.len(), self.dim);
        assert_eq!(out.len(), self.dim);
        super::kkt::sym_lower_mul(self.col_ptr, self.row_idx, self.values, v, out);
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FinalKkt {
    Unavailable,
    /// The last solve ran with `Settings::final_kkt = false`.
    NotRequested,
    Pending,
    Factored,
}

/// Interior-point solver workspace for one problem structure.
///
/// [`Solver::new`] allocates everything (the KKT pattern, the AMD ordering and symbolic
/// factorisation, all iterate vectors, the restoration problem's workspace). A later
/// [`Solver::solve`] on a problem with the same structure and the same classification
/// of variables (fixed or not) and rows (some finite bound or none) does not allocate;
/// if that classification changes, the workspace is rebuilt (this allocates).
pub struct Solver {
    settings: Settings,
    resto_settings: Settings,
    n: usize,
    m: usize,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
    scratch_r: Vec<usize>,
    scratch_c: Vec<usize>,
    x_l: Vec<f64>,
    x_u: Vec<f64>,
    g_l: Vec<f64>,
    g_u: Vec<f64>,
    outer: Ipm,
    /// The outer workspace of the other pivot-pair mode, kept when the settings switch
    /// modes (the closed loop's cold and warm solves), so that a switch back reuses its
    /// symbolic analysis instead of rebuilding it; dropped when the classification of
    /// variables and rows changes.
    spare_outer: Option<(PivotPairs, Ipm)>,
    inner: Ipm,
    resto: RestoData,
    r_jac_rows: Vec<usize>,
    r_jac_cols: Vec<usize>,
    r_hess_rows: Vec<usize>,
    r_hess_cols: Vec<usize>,
    solution: Solution,
    final_kkt: FinalKkt,
    final_system: FinalSystem,
    log: Option<Box<dyn Write>>,
    observer: Option<Box<dyn IterationObserver>>,
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solver")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("kkt_dim", &self.outer.kkt.dim)
            .field("kkt_nnz", &self.outer.kkt.nnz())
            .field("factor_nnz", &self.outer.kkt.factor_nnz())
            .finish()
    }
}

fn check_bounds(x_l: &[f64], x_u: &[f64], g_l: &[f64], g_u: &[f64]) -> Result<(), SolverError> {
    for j in 0..x_l.len() {
        if x_l[j].is_nan() || x_u[j].is_nan() || x_l[j] > x_u[j] {
            return Err(SolverError::InconsistentVariableBounds {
                index: j,
                lower: x_l[j],
                upper: x_u[j],
            });
        }
    }
    for i in 0..g_l.len() {
        if g_l[i].is_nan() || g_u[i].is_nan() || g_l[i] > g_u[i] {
            return Err(SolverError::InconsistentConstraintBounds {
                index: i,
                lower: g_l[i],
                upper: g_u[i],
            });
        }
    }
    Ok(())
}

fn resto_settings_from(s: &Settings) -> Settings {
    let mut r = s.clone();
    r.mu_strategy = MuStrategy::Monotone;
    r.mu_target = 0.0;
    r
}

impl Solver {
    /// Builds the workspace from the problem's structure and bounds.
    ///
    /// # Errors
    /// Invalid settings, structure indices out of range or in the upper triangle of the
    /// Hessian, inconsistent bounds, or a failed symbolic analysis.
    pub fn new<P: Nlp + ?Sized>(problem: &P, settings: Settings) -> Result<Self, SolverError> {
        settings.validate()?;
        let n = problem.num_variables();
        let m = problem.num_constraints();
        let nj = problem.jacobian_nnz();
        let nh = problem.hessian_nnz();
        let mut jac_rows = vec![0; nj];
        let mut jac_cols = vec![0; nj];
        problem.jacobian_structure(&mut jac_rows, &mut jac_cols);
        let mut hess_rows = vec![0; nh];
        let mut hess_cols = vec![0; nh];
        problem.hessian_structure(&mut hess_rows, &mut hess_cols);
        for e in 0..nj {
            if jac_rows[e] >= m || jac_cols[e] >= n {
                return Err(SolverError::JacobianIndexOutOfRange {
                    entry: e,
                    row: jac_rows[e],
                    col: jac_cols[e],
                    m,
                    n,
                });
            }
        }
        for e in 0..nh {
            if hess_rows[e] >= n || hess_cols[e] >= n {
                return Err(SolverError::HessianIndexOutOfRange {
                    entry: e,
                    row: hess_rows[e],
                    col: hess_cols[e],
                    n,
                });
            }
            if hess_cols[e] > hess_rows[e] {
                return Err(SolverError::HessianUpperTriangle {
                    entry: e,
                    row: hess_rows[e],
                    col: hess_cols[e],
                });
            }
        }
        let mut x_l = vec![0.0; n];
        let mut x_u = vec![0.0; n];
        let mut g_l = vec![0.0; m];
        let mut g_u = vec![0.0; m];
        problem.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
        check_bounds(&x_l, &x_u, &g_l, &g_u)?;
        let outer = Ipm::new(
            n,
            m,
            &jac_rows,
            &jac_cols,
            &hess_rows,
            &hess_cols,
            &x_l,
            &x_u,
            &g_l,
            &g_u,
            settings.max_iter,
            settings.pivot_pairs,
        )?;
        let (mut resto, rjr, rjc, rhr, rhc) = RestoData::new(
            n,
            m,
            &outer.row_act,
            &jac_rows,
            &jac_cols,
            &hess_rows,
            &hess_cols,
        );
        resto.set_bounds(&x_l, &x_u, &g_l, &g_u);
        let inner = Ipm::new(
            resto.n_total(),
            m,
            &rjr,
            &rjc,
            &rhr,
            &rhc,
            &resto.x_l,
            &resto.x_u,
            &resto.g_l,
            &resto.g_u,
            settings.max_iter,
            PivotPairs::Off,
        )?;
        let final_system = outer.final_system();
        Ok(Self {
            resto_settings: resto_settings_from(&settings),
            settings,
            n,
            m,
            scratch_r: vec![0; nj.max(nh)],
            scratch_c: vec![0; nj.max(nh)],
            jac_rows,
            jac_cols,
            hess_rows,
            hess_cols,
            x_l,
            x_u,
            g_l,
            g_u,
            outer,
            spare_outer: None,
            inner,
            resto,
            r_jac_rows: rjr,
            r_jac_cols: rjc,
            r_hess_rows: rhr,
            r_hess_cols: rhc,
            solution: Solution::empty(n, m),
            final_kkt: FinalKkt::Unavailable,
            final_system,
            log: None,
            observer: None,
        })
    }

    /// The current settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Replaces the settings (used from the next solve on).
    ///
    /// # Errors
    /// [`SolverError::InvalidSetting`] from [`Settings::validate`].
    pub fn set_settings(&mut self, settings: Settings) -> Result<(), SolverError> {
        settings.validate()?;
        let previous = self.settings.pivot_pairs;
        let switch = settings.pivot_pairs != previous;
        self.resto_settings = resto_settings_from(&settings);
        self.settings = settings;
        if switch {
            // The degeneracy verdicts and the equilibration carry over, so that a
            // workspace's solves do not depend on how often the pairing was switched.
            let memory = self.memory();
            let wanted = self.settings.pivot_pairs;
            match self.spare_outer.take() {
                // Only the outer workspace's factorisation depends on the pairing: the
                // restoration workspace never pairs, and the final system pairs every
                // unbounded variable whatever the mode.
                Some((mode, ipm)) if mode == wanted => {
                    let current = std::mem::replace(&mut self.outer, ipm);
                    self.spare_outer = Some((previous, current));
                }
                _ => {
                    let current = self.build_outer(wanted)?;
                    let current = std::mem::replace(&mut self.outer, current);
                    self.spare_outer = Some((previous, current));
                }
            }
            self.restore_memory(&memory)?;
        }
        Ok(())
    }

    /// Installs the writer of the iteration log (written when `print_level >= 1`).
    pub fn set_log_writer(&mut self, writer: Option<Box<dyn Write>>) {
        self.log = writer;
    }

    /// Installs an observer called once per iteration (also with `print_level == 0`).
    pub fn set_observer(&mut self, observer: Option<Box<dyn IterationObserver>>) {
        self.observer = observer;
    }

    /// The result of the last solve.
    pub fn solution(&self) -> &Solution {
        &self.solution
    }

    /// A fresh outer workspace for the current structure and bounds with `pivot_pairs`.
    fn build_outer(&self, pivot_pairs: PivotPairs) -> Result<Ipm, SolverError> {
        Ipm::new(
            self.n,
            self.m,
            &self.jac_rows,
            &self.jac_cols,
            &self.hess_rows,
            &self.hess_cols,
            &self.x_l,
            &self.x_u,
            &self.g_l,
            &self.g_u,
            self.settings.max_iter,
            pivot_pairs,
        )
    }

    fn rebuild(&mut self) -> Result<(), SolverError> {
        // A new classification: the other mode's workspace no longer fits.
        self.spare_outer = None;
        self.outer = self.build_outer(self.settings.pivot_pairs)?;
        let s = &self.settings;
        let (mut resto, rjr, rjc, rhr, rhc) = RestoData::new(
            self.n,
            self.m,
            &self.outer.row_act,
            &self.jac_rows,
            &self.jac_cols,
            &self.hess_rows,
            &self.hess_cols,
        );
        resto.set_bounds(&self.x_l, &self.x_u, &self.g_l, &self.g_u);
        self.inner = Ipm::new(
            resto.n_total(),
            self.m,
            &rjr,
            &rjc,
            &rhr,
            &rhc,
            &resto.x_l,
            &resto.x_u,
            &resto.g_l,
            &resto.g_u,
            s.max_iter,
            PivotPairs::Off,
        )?;
        self.resto = resto;
        self.final_system = self.outer.final_system();
        self.r_jac_rows = rjr;
        self.r_jac_cols = rjc;
        self.r_hess_rows = rhr;
        self.r_hess_cols = rhc;
        Ok(())
    }

    fn check_structure<P: Nlp + ?Sized>(&mut self, problem: &P) -> Result<(), SolverError> {
        if problem.num_variables() != self.n {
            return Err(SolverError::DimensionMismatch {
                what: "number of variables",
                expected: self.n,
                got: problem.num_variables(),
            });
        }
        if problem.num_constraints() != self.m {
            return Err(SolverError::DimensionMismatch {
                what: "number of constraints",
                expected: self.m,
                got: problem.num_constraints(),
            });
        }
        let nj = self.jac_rows.len();
        let nh = self.hess_rows.len();
        if problem.jacobian_nnz() != nj {
            return Err(SolverError::StructureChanged {
                what: "jacobian_nnz",
            });
        }
        if problem.hessian_nnz() != nh {
            return Err(SolverError::StructureChanged {
                what: "hessian_nnz",
            });
        }
        problem.jacobian_structure(&mut self.scratch_r[..nj], &mut self.scratch_c[..nj]);
        if self.scratch_r[..nj] != self.jac_rows[..] || self.scratch_c[..nj] != self.jac_cols[..] {
            return Err(SolverError::StructureChanged {
                what: "jacobian_structure",
            });
        }
        problem.hessian_structure(&mut self.scratch_r[..nh], &mut self.scratch_c[..nh]);
        if self.scratch_r[..nh] != self.hess_rows[..] || self.scratch_c[..nh] != self.hess_cols[..]
        {
            return Err(SolverError::StructureChanged {
                what: "hessian_structure",
            });
        }
        Ok(())
    }

    /// Solves the problem from its initial point, or from `warm_start`.
    ///
    /// With a warm start and `warm_start_init_point = true` the primal and dual values
    /// are used (bound push `warm_start_bound_push`, multipliers at least
    /// `warm_start_mult_bound_push`), and the barrier starts at `mu_init` (set it small,
    /// e.g. 1e-6, for a warm start). With `warm_start_init_point = false` only `x` is used.
    ///
    /// # Errors
    /// A changed structure, inconsistent bounds or wrong warm-start lengths. How the
    /// iteration ended is [`Solution::status`], not an error.
    pub fn solve<P: Nlp + ?Sized>(
        &mut self,
        problem: &mut P,
        warm_start: Option<&WarmStart>,
    ) -> Result<&Solution, SolverError> {
        let start = Instant::now();
        self.check_structure(problem)?;
        problem.bounds(&mut self.x_l, &mut self.x_u, &mut self.g_l, &mut self.g_u);
        check_bounds(&self.x_l, &self.x_u, &self.g_l, &self.g_u)?;
        if let Some(w) = warm_start {
            let n = self.n;
            let m = self.m;
            if w.x.len() != n {
                return Err(SolverError::WarmStartLength {
                    field: "x",
                    expected: n,
                    got: w.x.len(),
                });
            }
            if self.settings.warm_start_init_point {
                if w.lambda.len() != m {
                    return Err(SolverError::WarmStartLength {
                        field: "lambda",
                        expected: m,
                        got: w.lambda.len(),
                    });
                }
                if w.z_l.len() != n {
                    return Err(SolverError::WarmStartLength {
                        field: "z_l",
                        expected: n,
                        got: w.z_l.len(),
                    });
                }
                if w.z_u.len() != n {
                    return Err(SolverError::WarmStartLength {
                        field: "z_u",
                        expected: n,
                        got: w.z_u.len(),
                    });
                }
            }
        }
        if !self
            .outer
            .same_classification(&self.x_l, &self.x_u, &self.g_l, &self.g_u)
        {
            self.rebuild()?;
        }
        self.final_kkt = FinalKkt::Unavailable;
        self.outer.kkt.use_ref = false;
        self.outer.kkt.componentwise = false;
        self.outer
            .set_bounds(&self.x_l, &self.x_u, &self.g_l, &self.g_u);
        self.resto
            .set_bounds(&self.x_l, &self.x_u, &self.g_l, &self.g_u);
        self.resto.rho = self.settings.resto_penalty_parameter;
        self.inner.set_bounds(
            &self.resto.x_l,
            &self.resto.x_u,
            &self.resto.g_l,
            &self.resto.g_u,
        );
        self.inner.is_resto = true;
        self.outer.is_resto = false;
        self.outer.stats = Statistics::default();
        self.inner.stats = Statistics::default();

        // initial primal point
        match warm_start {
            Some(w) => self.outer.x_full.copy_from_slice(&w.x),
            None => problem.initial_point(&mut self.outer.x_full),
        }
        for j in 0..self.n {
            if self.outer.col_free[j] == NONE {
                self.outer.x_full[j] = self.x_l[j];
            }
        }
        for (jf, &j) in self.outer.xf.iter().enumerate() {
            let v = self.outer.x_full[j];
            self.outer.x[jf] = if v.is_finite() { v } else { 0.0 };
        }
        let warm_duals = match warm_start {
            Some(w) if self.settings.warm_start_init_point => {
                Some((&w.lambda[..], &w.z_l[..], &w.z_u[..]))
            }
            _ => None,
        };
        let set = &self.settings;
        let mut ctx = RunCtx {
            start,
            iter: 0,
            out: Output {
                log: if set.print_level > 0 {
                    self.log.as_deref_mut()
                } else {
                    None
                },
                observer: self.observer.as_deref_mut(),
                print_level: set.print_level,
                header_due: 0,
            },
        };
        let prob: &mut dyn Nlp = &mut Adapter(problem);
        let status = match self.outer.initialize(prob, set, warm_duals) {
            Err(st) => st,
            Ok(()) => {
                self.outer.reset_state(set.mu_init, set);
                loop {
                    match self.outer.run(prob, set, &mut ctx, None) {
                        RunEnd::Finished(st) => break st,
                        RunEnd::RestoSuccess => break Status::RestorationFailed,
                        RunEnd::NeedRestoration => {
                            match restoration(
                                &mut self.outer,
                                &mut self.inner,
                                &mut self.resto,
                                RestoStructure {
                                    jac_rows: &self.r_jac_rows,
                                    jac_cols: &self.r_jac_cols,
                                    hess_rows: &self.r_hess_rows,
                                    hess_cols: &self.r_hess_cols,
                                },
                                set,
                                &self.resto_settings,
                                prob,
                                &mut ctx,
                            ) {
                                Ok(()) => continue,
                                Err(st) => break st,
                            }
                        }
                    }
                }
            }
        };
        let iterations = ctx.iter;
        // final KKT system needs the Hessian at the final iterate
        let finite = self.outer.x.iter().all(|v| v.is_finite()) && self.outer.f.is_finite();
        if !self.settings.final_kkt {
            self.final_kkt = FinalKkt::NotRequested;
        } else if finite && status != Status::InvalidNumber && self.outer.evaluate_hessian(prob) {
            self.final_kkt = FinalKkt::Pending;
        }
        self.fill_solution(status, iterations, start);
        Ok(&self.solution)
    }

    fn fill_solution(&mut self, status: Status, iterations: usize, start: Instant) {
        let o = &mut self.outer;
        o.load_full(false);
        let sol = &mut self.solution;
        sol.status = status;
        sol.x.copy_from_slice(&o.x_full);
        sol.objective = o.f;
        sol.g.copy_from_slice(&o.g_full);
        sol.lambda.fill(0.0);
        for (k, &i) in o.act.iter().enumerate() {
            sol.lambda[i] = o.y[k];
        }
        sol.z_l.fill(0.0);
        sol.z_u.fill(0.0);
        for (jf, &j) in o.xf.iter().enumerate() {
            sol.z_l[j] = o.zl[jf];
            sol.z_u[j] = o.zu[jf];
        }
        // fixed variables: multipliers closing grad f + J' lambda - z_l + z_u = 0
        if o.nf < o.n {
            for j in 0..o.n {
                if o.col_free[j] == NONE {
                    sol.z_l[j] = o.grad_full[j];
                }
            }
            for p in 0..self.jac_rows.len() {
                let j = self.jac_cols[p];
                if o.col_free[j] == NONE {
                    sol.z_l[j] += o.jac_vals[p] * sol.lambda[self.jac_rows[p]];
                }
            }
            for j in 0..o.n {
                if o.col_free[j] == NONE {
                    let r = sol.z_l[j];
                    sol.z_l[j] = r.max(0.0);
                    sol.z_u[j] = (-r).max(0.0);
                }
            }
        }
        sol.mu = o.mu;
        sol.constr_viol = o.constr_viol();
        sol.dual_inf = o.dual_inf();
        let (a, b) = (o.stats, self.inner.stats);
        let mut st = Statistics {
            iterations,
            restoration_iterations: b.iterations,
            restoration_calls: a.restoration_calls,
            objective_evaluations: a.objective_evaluations + b.objective_evaluations,
            gradient_evaluations: a.gradient_evaluations + b.gradient_evaluations,
            constraint_evaluations: a.constraint_evaluations + b.constraint_evaluations,
            jacobian_evaluations: a.jacobian_evaluations + b.jacobian_evaluations,
            hessian_evaluations: a.hessian_evaluations + b.hessian_evaluations,
            factorizations: a.factorizations + b.factorizations,
            inertia_corrections: a.inertia_corrections + b.inertia_corrections,
            time_evaluation: a.time_evaluation + b.time_evaluation,
            time_factorization: a.time_factorization + b.time_factorization,
            time_other: 0.0,
            time_total: start.elapsed().as_secs_f64(),
        };
        st.time_other = (st.time_total - st.time_evaluation - st.time_factorization).max(0.0);
        sol.statistics = st;
    }

    fn prepare_final_kkt(&mut self) -> Result<(), SolverError> {
        match self.final_kkt {
            FinalKkt::Unavailable => Err(SolverError::KktUnavailable("no finite final iterate")),
            FinalKkt::NotRequested => Err(SolverError::KktUnavailable(
                "the solve ran with Settings::final_kkt = false",
            )),
            FinalKkt::Factored => Ok(()),
            FinalKkt::Pending => {
                let o = &mut self.outer;
                o.assemble(true, true, 0.0, 0.0);
                // The exact values into `ref_values` (no regularisation here).
                o.kkt.regularize_constraint_block(o.nf, 0.0);
                // The equilibrated matrix S K S, factorised with pivot pairs
                // (module docs of `final_system`).
                if !self.final_system.factor(&mut o.kkt) {
                    self.final_kkt = FinalKkt::Unavailable;
                    return Err(SolverError::KktUnavailable("final KKT matrix is singular"));
                }
                self.final_kkt = FinalKkt::Factored;
                Ok(())
            }
        }
    }

    /// Assembles and factorises the final KKT system now (even if it is factorised
    /// already). [`Solver::solve_kkt`] does this on its first call after a solve; call
    /// this to choose when the work happens, or to time it.
    ///
    /// # Errors
    /// As [`Solver::solve_kkt`].
    pub fn factor_final_kkt(&mut self) -> Result<(), SolverError> {
        if self.final_kkt == FinalKkt::Factored {
            self.final_kkt = FinalKkt::Pending;
        }
        self.prepare_final_kkt()
    }

    /// Solves the final KKT system (see the module documentation) in place:
    /// on entry `r_x` (length `n`) and `r_g` (length `m`) hold the right-hand side, on
    /// return `dx` and `dlambda`. Returns the backward error reached,
    /// `||S (b - K x)||_inf / (||S b||_inf + ||S K S||_inf ||S^-1 x||_inf)` in the reduced
    /// numbering, `S` the symmetric equilibration of `K` (module documentation).
    ///
    /// The first call after a solve factorises the matrix (no allocation).
    ///
    /// # Errors
    /// [`SolverError::KktUnavailable`] when no finite final iterate exists or the
    /// matrix is singular; [`SolverError::DimensionMismatch`] for wrong lengths.
    pub fn solve_kkt(&mut self, r_x: &mut [f64], r_g: &mut [f64]) -> Result<f64, SolverError> {
        self.solve_kkt_columns(r_x, r_g, 1, 1e-14)
    }

    /// Solves the final KKT system for `ncols` right-hand sides at once, in place and
    /// row-major: entry `(j, c)` of `r_x` (`n x ncols`) is `r_x[j * ncols + c]`, likewise
    /// `r_g` (`m x ncols`). Returns the worst backward error over the columns (as
    /// [`Solver::solve_kkt`], which uses `tolerance = 1e-14`); the columns are refined
    /// together until every error is at most `tolerance` or the worst stops improving.
    ///
    /// Allocates only when `ncols` (or the structure) grows beyond an earlier call.
    ///
    /// # Errors
    /// As [`Solver::solve_kkt`].
    pub fn solve_kkt_columns(
        &mut self,
        r_x: &mut [f64],
        r_g: &mut [f64],
        ncols: usize,
        tolerance: f64,
    ) -> Result<f64, SolverError> {
        if r_x.len() != self.n * ncols {
            return Err(SolverError::DimensionMismatch {
                what: "r_x",
                expected: self.n * ncols,
                got: r_x.len(),
            });
        }
        if r_g.len() != self.m * ncols {
            return Err(SolverError::DimensionMismatch {
                what: "r_g",
                expected: self.m * ncols,
                got: r_g.len(),
            });
        }
        self.prepare_final_kkt()?;
        if ncols == 0 {
            return Ok(0.0);
        }
        let o = &self.outer;
        let nc = ncols;
        let rel = self.final_system.solve(
            &o.kkt,
            Columns {
                x: r_x,
                g: r_g,
                free: &o.xf,
                active: &o.act,
                nc,
            },
            10,
            tolerance,
        );
        // Fixed variables and rows outside the system: zero.
        for (j, &f) in o.col_free.iter().enumerate() {
            if f == NONE {
                r_x[j * nc..(j + 1) * nc].fill(0.0);
            }
        }
        for (i, &a) in o.row_act.iter().enumerate() {
            if a == NONE {
                r_g[i * nc..(i + 1) * nc].fill(0.0);
            }
        }
        if !rel.is_finite() {
            return Err(SolverError::KktUnavailable("final KKT solve is not finite"));
        }
        Ok(rel)
    }

    /// The Schur complement `B' K^-1 B` of the final KKT matrix `K` for `ncols` sparse
    /// columns `B = [B_x; B_g]`, given as triplets `(variable, column, value)` in `b_x`
    /// and `(constraint row, column, value)` in `b_g` (duplicates summed), written into
    /// `out` (`ncols x ncols`, row-major, exactly symmetric). Entries in the rows of fixed
    /// variables and of rows outside the system are left out, as the solves leave those
    /// rows' solutions zero.
    ///
    /// This takes the forward solve of the factor alone (`W' D^-1 W`, `W = L^-1 P S B`,
    /// module documentation of the final system), half the triangular solves of
    /// [`Solver::solve_kkt_columns`] and no residual per column. Returns the backward
    /// error of one combination of the columns with fixed pseudo-random signs, its
    /// solution completed from the columns' forward solves and measured as
    /// [`Solver::solve_kkt`] measures a column: a check of these columns together, not of
    /// each column. Callers that need more solve the columns.
    ///
    /// Before any of it, the factor's growth `g` predicts the backward error as
    /// `eps g` (module documentation of the final system): when that exceeds
    /// `max_error`, nothing is computed, `out` is left as it is and `eps g` is
    /// returned. Callers compare the result with `max_error` either way.
    ///
    /// Allocates only when `ncols` (or the structure) grows beyond an earlier call.
    ///
    /// # Errors
    /// As [`Solver::solve_kkt`], and [`SolverError::ColumnEntryOutOfRange`] for an
    /// entry outside the blocks; [`SolverError::KktUnavailable`] also when a value of
    /// the result is not finite.
    pub fn kkt_schur_complement(
        &mut self,
        b_x: &[(usize, usize, f64)],
        b_g: &[(usize, usize, f64)],
        ncols: usize,
        out: &mut [f64],
        max_error: f64,
    ) -> Result<f64, SolverError> {
        if out.len() != ncols * ncols {
            return Err(SolverError::DimensionMismatch {
                what: "out",
                expected: ncols * ncols,
                got: out.len(),
            });
        }
        for (what, entries, rows) in [("b_x", b_x, self.n), ("b_g", b_g, self.m)] {
            if let Some((entry, &(row, col, _))) = entries
                .iter()
                .enumerate()
                .find(|(_, e)| e.0 >= rows || e.1 >= ncols)
            {
                return Err(SolverError::ColumnEntryOutOfRange {
                    what,
                    entry,
                    row,
                    col,
                    rows,
                    ncols,
                });
            }
        }
        self.prepare_final_kkt()?;
        let o = &self.outer;
        let err = self.final_system.schur(
            &o.kkt,
            SparseColumns {
                x: b_x,
                g: b_g,
                col_free: &o.col_free,
                row_act: &o.row_act,
                nf: o.nf,
                nc: ncols,
            },
            out,
            max_error,
        );
        if !err.is_finite() {
            return Err(SolverError::KktUnavailable(
                "the final KKT system's Schur complement is not finite",
            ));
        }
        Ok(err)
    }

    /// The exact final KKT matrix (see the module documentation and [`KktMatrixRef`]).
    ///
    /// # Errors
    /// As [`Solver::solve_kkt`].
    pub fn final_kkt_matrix(&mut self) -> Result<KktMatrixRef<'_>, SolverError> {
        self.prepare_final_kkt()?;
        let o = &self.outer;
        Ok(KktMatrixRef {
            dim: o.kkt.dim,
            col_ptr: &o.kkt.col_ptr,
            row_idx: &o.kkt.row_idx,
            values: &o.kkt.ref_values,
            free_variables: &o.xf,
            active_rows: &o.act,
        })
    }
}

/// Forwards a sized or unsized problem as `dyn Nlp`.
struct Adapter<'a, P: Nlp + ?Sized>(&'a mut P);

impl<P: Nlp + ?Sized> Nlp for Adapter<'_, P> {
    fn num_variables(&self) -> usize {
        self.0.num_variables()
    }
    fn num_constraints(&self) -> usize {
        self.0.num_constraints()
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        self.0.bounds(x_l, x_u, g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.0.initial_point(x)
    }
    fn jacobian_nnz(&self) -> usize {
        self.0.jacobian_nnz()
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.0.jacobian_structure(rows, cols)
    }
    fn hessian_nnz(&self) -> usize {
        self.0.hessian_nnz()
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.0.hessian_structure(rows, cols)
    }
    fn objective(&mut self, x: &[f64]) -> super::problem::EvalResult<f64> {
        self.0.objective(x)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> super::problem::EvalResult<()> {
        self.0.gradient(x, grad)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> super::problem::EvalResult<()> {
        self.0.constraints(x, g)
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> super::problem::EvalResult<()> {
        self.0.jacobian_values(x, values)
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> super::problem::EvalResult<()> {
        self.0.hessian_values(x, obj_factor, lambda, values)
    }
}

struct RestoStructure<'a> {
    jac_rows: &'a [usize],
    jac_cols: &'a [usize],
    hess_rows: &'a [usize],
    hess_cols: &'a [usize],
}

/// Runs the restoration phase from the outer iterate; on success the outer iterate is
/// replaced by the restored point (with least-squares `y`).
#[allow(clippy::too_many_arguments)]
fn restoration(
    outer: &mut Ipm,
    inner: &mut Ipm,
    data: &mut RestoData,
    st: RestoStructure<'_>,
    set: &Settings,
    rset: &Settings,
    prob: &mut dyn Nlp,
    ctx: &mut RunCtx<'_>,
) -> Result<(), Status> {
    outer.stats.restoration_calls += 1;
    let theta_start = outer.theta();
    if outer.ma == 0 || theta_start <= f64::MIN_POSITIVE {
        return Err(Status::RestorationFailed);
    }
    outer.augment_filter_current();
    outer.load_full(false);
    data.x_r.copy_from_slice(&outer.x_full);
    for j in 0..data.n {
        data.d_r[j] = (1.0 / data.x_r[j].abs()).min(1.0);
    }
    let mu_r = outer.mu.max(inf_norm(&outer.cres)).min(1e3);
    data.zeta = mu_r.sqrt();
    let rho = data.rho;
    let nfo = outer.nf;
    let ma = outer.ma;
    inner.x[..nfo].copy_from_slice(&outer.x);
    for k in 0..ma {
        let c = outer.cres[k];
        let a = (mu_r - rho * c) / (2.0 * rho);
        let nn = a + (a * a + mu_r * c / (2.0 * rho)).sqrt();
        let nn = nn.max(1e-12 * mu_r.max(1.0));
        inner.x[nfo + k] = c + nn;
        inner.x[nfo + ma + k] = nn;
    }
    // p = c + n can underflow to 0 by cancellation: keep it strictly positive
    for k in 0..ma {
        if inner.x[nfo + k].is_nan() || inner.x[nfo + k] <= 0.0 {
            inner.x[nfo + k] = 1e-12 * mu_r.max(1.0);
        }
    }
    inner.s.copy_from_slice(&outer.s);
    inner.y.fill(0.0);
    for j in 0..nfo {
        inner.zl[j] = outer.zl[j].min(rho);
        inner.zu[j] = outer.zu[j].min(rho);
    }
    for t in nfo..inner.nf {
        inner.zl[t] = mu_r / inner.x[t];
        inner.zu[t] = 0.0;
    }
    for k in 0..ma {
        inner.vl[k] = outer.vl[k].min(rho);
        inner.vu[k] = outer.vu[k].min(rho);
    }
    let iters_before = inner.stats.iterations;
    let end = {
        let mut rp = RestoNlp {
            orig: prob,
            d: data,
            jac_rows: st.jac_rows,
            jac_cols: st.jac_cols,
            hess_rows: st.hess_rows,
            hess_cols: st.hess_cols,
        };
        if !inner.evaluate_current(&mut rp) {
            return Err(Status::RestorationFailed);
        }
        inner.reset_state(mu_r, rset);
        let check = RestoCheck {
            outer,
            f_orig: &data.f_orig,
            inf_pr_start: inf_norm(&outer.cres),
        };
        inner.run(&mut rp, rset, ctx, Some(&check))
    };
    outer.stats.restoration_iterations += inner.stats.iterations - iters_before;
    match end {
        RunEnd::RestoSuccess => {
            outer.accept_restored_point(&inner.x[..nfo], &inner.s, set);
            if !outer.evaluate_current(prob) {
                return Err(Status::InvalidNumber);
            }
            outer.y.fill(0.0);
            if set.constr_mult_reset_threshold > 0.0 {
                outer.least_squares_y(set.constr_mult_reset_threshold, set);
            }
            outer.after_restoration();
            Ok(())
        }
        RunEnd::Finished(s) => {
            let mut viol: f64 = 0.0;
            for k in 0..ma {
                viol = viol.max((inner.cres[k] + inner.x[nfo + k] - inner.x[nfo + ma + k]).abs());
            }
            take_resto_iterate(outer, inner, prob);
            match s {
                Status::Solved
                | Status::SolvedToAcceptableLevel
                | Status::SearchDirectionTooSmall => {
                    if viol > set.constr_viol_tol {
                        Err(Status::LocalInfeasibility)
                    } else {
                        Err(Status::RestorationFailed)
                    }
                }
                Status::MaxIterations | Status::MaxWallTime | Status::InvalidNumber => Err(s),
                _ => Err(Status::RestorationFailed),
            }
        }
        RunEnd::NeedRestoration => {
            take_resto_iterate(outer, inner, prob);
            Err(Status::RestorationFailed)
        }
    }
}

/// After a failed restoration phase the solution is the last restoration iterate, as in
/// IPOPT (its original components `x`, `s`, `y` and bound multipliers): for a
/// `LocalInfeasibility` verdict that is the stationary point of the infeasibility, not
/// the point where the restoration phase started. The outer iterate is left unchanged
/// when the original problem cannot be evaluated there.
fn take_resto_iterate(outer: &mut Ipm, inner: &Ipm, prob: &mut dyn Nlp) {
    let nfo = outer.nf;
    let ma = outer.ma;
    if !inner.x[..nfo].iter().chain(&inner.s).all(|v| v.is_finite()) {
        return;
    }
    if !outer.move_to_point(&inner.x[..nfo], &inner.s, prob) {
        return;
    }
    outer.y.copy_from_slice(&inner.y[..ma]);
    outer.zl.copy_from_slice(&inner.zl[..nfo]);
    outer.zu.copy_from_slice(&inner.zu[..nfo]);
    outer.vl.copy_from_slice(&inner.vl[..ma]);
    outer.vu.copy_from_slice(&inner.vu[..ma]);
}

/// IPOPT's verdict on the structural degeneracy of the Hessian block, kept by a
/// [`Solver`] across the solves of one structure (see [`SolverMemory`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HessianDegeneracy {
    /// Not decided yet.
    NotYetDetermined,
    /// A matrix was regular at `delta_w = 0`.
    NotDegenerate,
    /// Enough matrices were singular at `delta_w = 0`: later ones skip that attempt.
    Degenerate,
}

/// What a [`Solver`] carries from one solve to the next besides the problem's structure
/// and the settings: the structural-degeneracy verdicts of the main and the restoration
/// iteration, and the Ruiz iterate the equilibration of the next final KKT system starts
/// from. A workspace of the same structure given this memory ([`Solver::restore_memory`])
/// solves and factorises the next problems bit for bit as the one it came from (e.g.
/// after a checkpoint). The verdicts only save factorisations; the Ruiz iterate changes
/// the equilibration, hence the rounding of later sensitivities.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverMemory {
    /// The main iteration's verdict.
    pub degeneracy: HessianDegeneracy,
    /// The main iteration's count of matrices singular at `delta_w = 0` so far.
    pub singular_matrices: usize,
    /// The restoration iteration's verdict.
    pub restoration_degeneracy: HessianDegeneracy,
    /// The restoration iteration's count.
    pub restoration_singular_matrices: usize,
    /// The main iteration's verdict on the constraint block (IPOPT's `jac_degenerate`:
    /// matrices singular at `delta_c = 0` and regular with `delta_c > 0`).
    pub jacobian_degeneracy: HessianDegeneracy,
    /// The main iteration's count of such matrices so far.
    pub jacobian_singular_matrices: usize,
    /// The restoration iteration's constraint-block verdict.
    pub restoration_jacobian_degeneracy: HessianDegeneracy,
    /// Its count.
    pub restoration_jacobian_singular_matrices: usize,
    /// The Ruiz iterate of the final KKT system (one entry per unknown of it).
    pub equilibration: Vec<f64>,
}

impl Solver {
    /// The workspace's memory of earlier solves ([`SolverMemory`]).
    pub fn memory(&self) -> SolverMemory {
        let (degeneracy, singular_matrices) = self.outer.degeneracy_memory();
        let (restoration_degeneracy, restoration_singular_matrices) =
            self.inner.degeneracy_memory();
        let (jacobian_degeneracy, jacobian_singular_matrices) =
            self.outer.jacobian_degeneracy_memory();
        let (restoration_jacobian_degeneracy, restoration_jacobian_singular_matrices) =
            self.inner.jacobian_degeneracy_memory();
        SolverMemory {
            degeneracy,
            singular_matrices,
            restoration_degeneracy,
            restoration_singular_matrices,
            jacobian_degeneracy,
            jacobian_singular_matrices,
            restoration_jacobian_degeneracy,
            restoration_jacobian_singular_matrices,
            equilibration: self.final_system.ruiz_memory().to_vec(),
        }
    }

    /// Puts a [`Solver::memory`] of a workspace of the same structure into this one
    /// (allocation-free).
    ///
    /// # Errors
    /// [`SolverError::DimensionMismatch`] when the equilibration does not have the final
    /// KKT system's dimension, or [`SolverError::InvalidSetting`] (field
    /// `equilibration`, with the entry) when an entry of it is not positive and finite;
    /// nothing is changed then.
    pub fn restore_memory(&mut self, memory: &SolverMemory) -> Result<(), SolverError> {
        let dim = self.final_system.ruiz_memory().len();
        if memory.equilibration.len() != dim {
            return Err(SolverError::DimensionMismatch {
                what: "equilibration",
                expected: dim,
                got: memory.equilibration.len(),
            });
        }
        if let Some(&bad) = memory
            .equilibration
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0))
        {
            return Err(SolverError::InvalidSetting {
                field: "equilibration",
                value: bad,
            });
        }
        self.final_system.restore_ruiz_memory(&memory.equilibration);
        self.outer
            .restore_degeneracy_memory(memory.degeneracy, memory.singular_matrices);
        self.inner.restore_degeneracy_memory(
            memory.restoration_degeneracy,
            memory.restoration_singular_matrices,
        );
        self.outer.restore_jacobian_degeneracy_memory(
            memory.jacobian_degeneracy,
            memory.jacobian_singular_matrices,
        );
        self.inner.restore_jacobian_degeneracy_memory(
            memory.restoration_jacobian_degeneracy,
            memory.restoration_jacobian_singular_matrices,
        );
        Ok(())
    }
}
