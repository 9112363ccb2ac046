//! The reusable solver workspace: validation, the solve driver (main iteration plus
//! restoration phase), the solution, and the final KKT system for sensitivities.
//!
//! # The final KKT system
//!
//! After a solve that ended at a finite iterate, [`Solver::final_kkt`] gives, in the
//! original variables and constraints, the exact matrix of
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
//! system (their `dlambda` is 0). No inertia-correction term is present. The matrix is
//! assembled on the first call after a solve (no allocation) and comes with what a
//! factorisation of it needs: the maps between the system's unknowns and the problem's
//! variables and rows, which unknowns have no finite bound and which rows are equalities
//! (the pivot pairs of [`PivotPairLdlt`](super::PivotPairLdlt)), and stamps that tell
//! when the pattern or the values changed. The sensitivity crate (`rnmpc-sens`)
//! equilibrates, factorises and solves it.

use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use super::ipm::{Ipm, Output, RestoStructure, RunCtx, RunEnd, restoration};
use super::kkt::NONE;
use super::problem::{INFINITE_BOUND, Nlp, Stages};
use super::resto::RestoData;
use super::settings::{LinearSolverKind, MuStrategy, NlpScalingMethod, PivotPairs, Settings};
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

/// The marker of [`FinalKkt::free_index`] and [`FinalKkt::active_index`] for a variable
/// or row that is not an unknown of the final KKT system.
pub const NOT_IN_SYSTEM: usize = NONE;

/// The exact final KKT system of the last solve ([`Solver::final_kkt`]).
#[derive(Debug, Clone, Copy)]
pub struct FinalKkt<'a> {
    /// The matrix (lower triangle, exact values) and its unknowns.
    pub matrix: KktMatrixRef<'a>,
    /// Number of variables `n` of the problem.
    pub n_variables: usize,
    /// Number of constraint rows `m` of the problem.
    pub n_constraints: usize,
    /// The unknown of each variable (`n` entries; [`NOT_IN_SYSTEM`] for fixed ones).
    pub free_index: &'a [usize],
    /// The unknown of each constraint row minus the number of free variables (`m`
    /// entries; [`NOT_IN_SYSTEM`] for rows outside the system).
    pub active_index: &'a [usize],
    /// Per free variable (in the order of `matrix.free_variables`): no finite bound.
    pub unbounded: &'a [bool],
    /// Per row in the system (in the order of `matrix.active_rows`): equal bounds.
    pub equality: &'a [bool],
    /// Changes whenever the pattern, the maps or the flags above change (a stamp
    /// unique across every solver of the process).
    pub structure: u64,
    /// Changes whenever the values change: one stamp per assembly, unique across every
    /// solver of the process.
    pub version: u64,
}

/// A stamp unique across the process (for [`FinalKkt::structure`] and
/// [`FinalKkt::version`]).
fn next_stamp() -> u64 {
    static STAMP: AtomicU64 = AtomicU64::new(1);
    STAMP.fetch_add(1, Ordering::Relaxed)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FinalState {
    Unavailable,
    /// The last solve ran with `Settings::final_kkt = false`.
    NotRequested,
    Pending,
    /// Assembled, with this version stamp.
    Assembled(u64),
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
    spare_outer: Option<((PivotPairs, LinearSolverKind), Ipm)>,
    /// The problem's stages ([`Nlp::stages`]), for the stagewise backend.
    stages: Option<Stages>,
    /// The scaling of the current solve ([`Settings::nlp_scaling_method`]).
    scaling: Scaling,
    /// The Hessian's multipliers of the scaled problem.
    hess_lam: Vec<f64>,
    inner: Ipm,
    resto: RestoData,
    r_jac_rows: Vec<usize>,
    r_jac_cols: Vec<usize>,
    r_hess_rows: Vec<usize>,
    r_hess_cols: Vec<usize>,
    solution: Solution,
    final_kkt: FinalState,
    /// Per free variable of the outer workspace: no finite bound (pivot pairs of the
    /// final system).
    final_unbounded: Vec<bool>,
    /// Per active row of the outer workspace: equal bounds.
    final_equality: Vec<bool>,
    /// [`FinalKkt::structure`] of the outer workspace.
    structure: u64,
    log: Option<Box<dyn Write>>,
    observer: Option<Box<dyn IterationObserver>>,
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Solver")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("kkt_dim", &self.outer.kkt_size().0)
            .field("kkt_nnz", &self.outer.kkt_size().1)
            .field("factor_nnz", &self.outer.kkt_size().2)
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
        let stages = problem.stages();
        if let Some(st) = &stages {
            for (what, got, expected) in [
                ("the stages of the variables", st.variable.len(), n),
                ("the stages of the constraints", st.constraint.len(), m),
            ] {
                if got != expected {
                    return Err(SolverError::DimensionMismatch {
                        what,
                        expected,
                        got,
                    });
                }
            }
        } else if matches!(
            settings.linear_solver,
            LinearSolverKind::Stagewise | LinearSolverKind::Riccati
        ) {
            return Err(SolverError::SymbolicFactorization(format!(
                "the {:?} linear solver needs a problem that declares its stages",
                settings.linear_solver
            )));
        }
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
            stages.as_ref().map(|st| (st, settings.linear_solver)),
        )?;
        let (mut resto, rjr, rjc, rhr, rhc) = RestoData::new(
            n,
            m,
            outer.row_act(),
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
            None,
        )?;
        let (final_unbounded, final_equality) = outer.final_pairing();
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
            stages,
            scaling: Scaling::new(n, m, nj),
            hess_lam: vec![0.0; m],
            inner,
            resto,
            r_jac_rows: rjr,
            r_jac_cols: rjc,
            r_hess_rows: rhr,
            r_hess_cols: rhc,
            solution: Solution::empty(n, m),
            final_kkt: FinalState::Unavailable,
            final_unbounded,
            final_equality,
            structure: next_stamp(),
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
        if self.stages.is_none()
            && matches!(
                settings.linear_solver,
                LinearSolverKind::Stagewise | LinearSolverKind::Riccati
            )
        {
            return Err(SolverError::SymbolicFactorization(format!(
                "the {:?} linear solver needs a problem that declares its stages",
                settings.linear_solver
            )));
        }
        let previous = (self.settings.pivot_pairs, self.settings.linear_solver);
        let wanted = (settings.pivot_pairs, settings.linear_solver);
        let switch = wanted != previous;
        self.resto_settings = resto_settings_from(&settings);
        self.settings = settings;
        if switch {
            // The degeneracy verdicts carry over, so that a
            // workspace's solves do not depend on how often the pairing was switched.
            let memory = self.memory();
            match self.spare_outer.take() {
                // Only the outer workspace's factorisation depends on the pairing and the
                // backend: the restoration workspace never pairs and is never staged, and
                // the final system pairs every unbounded variable whatever the mode.
                Some((mode, ipm)) if mode == wanted => {
                    let current = std::mem::replace(&mut self.outer, ipm);
                    self.spare_outer = Some((previous, current));
                }
                _ => {
                    let current = self.build_outer()?;
                    let current = std::mem::replace(&mut self.outer, current);
                    self.spare_outer = Some((previous, current));
                }
            }
            self.restore_memory(&memory);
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

    /// A fresh outer workspace for the current structure and bounds, with the pivot
    /// pairs and the backend of the settings.
    fn build_outer(&self) -> Result<Ipm, SolverError> {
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
            self.settings.pivot_pairs,
            self.stages
                .as_ref()
                .map(|st| (st, self.settings.linear_solver)),
        )
    }

    /// Whether the outer workspace factorises its Newton matrix stage by stage
    /// ([`LinearSolverKind`]).
    pub fn uses_stagewise_backend(&self) -> bool {
        self.outer.uses_stagewise_backend()
    }

    /// The backend that factorises the outer workspace's Newton matrix:
    /// [`LinearSolverKind::Sparse`], [`LinearSolverKind::Stagewise`] or
    /// [`LinearSolverKind::Riccati`] (what [`LinearSolverKind::Auto`] chose).
    pub fn linear_solver_in_use(&self) -> LinearSolverKind {
        self.outer.linear_solver_in_use()
    }

    /// The factorisations of the outer workspace that the Riccati backend handed to its
    /// sparse fallback (a zero pivot, a regularised equality row), since the workspace
    /// was built.
    pub fn riccati_fallbacks(&self) -> usize {
        self.outer.riccati_fallbacks()
    }

    fn rebuild(&mut self) -> Result<(), SolverError> {
        // A new classification: the other mode's workspace no longer fits.
        self.spare_outer = None;
        self.outer = self.build_outer()?;
        let s = &self.settings;
        let (mut resto, rjr, rjc, rhr, rhc) = RestoData::new(
            self.n,
            self.m,
            self.outer.row_act(),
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
            None,
        )?;
        self.resto = resto;
        (self.final_unbounded, self.final_equality) = self.outer.final_pairing();
        self.structure = next_stamp();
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
        self.final_kkt = FinalState::Unavailable;
        self.scaling.compute(
            problem,
            &self.settings,
            warm_start.map(|w| &w.x[..]),
            &self.jac_rows,
            (&self.g_l, &self.g_u),
        );
        let (g_l, g_u) = self.scaling.bounds(&self.g_l, &self.g_u);
        self.outer.set_bounds(&self.x_l, &self.x_u, g_l, g_u);
        self.resto.set_bounds(&self.x_l, &self.x_u, g_l, g_u);
        self.resto.rho = self.settings.resto_penalty_parameter;
        self.inner.set_bounds(
            &self.resto.x_l,
            &self.resto.x_u,
            &self.resto.g_l,
            &self.resto.g_u,
        );
        self.inner.begin_solve(true);
        self.outer.begin_solve(false);

        // initial primal point
        self.outer.set_start(|x| match warm_start {
            Some(w) => x.copy_from_slice(&w.x),
            None => problem.initial_point(x),
        });
        let warm_duals = match warm_start {
            Some(w) if self.settings.warm_start_init_point => {
                self.scaling.scale_duals(&w.lambda, &w.z_l, &w.z_u);
                Some(self.scaling.duals(&w.lambda, &w.z_l, &w.z_u))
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
        let (sf, d) = self.scaling.factors();
        let prob: &mut dyn Nlp = &mut Adapter {
            problem,
            sf,
            d,
            jac_rows: &self.jac_rows,
            lam: &mut self.hess_lam,
        };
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
        let finite = self.outer.finite_iterate();
        if !self.settings.final_kkt {
            self.final_kkt = FinalState::NotRequested;
        } else if finite && status != Status::InvalidNumber && self.outer.evaluate_hessian(prob) {
            self.final_kkt = FinalState::Pending;
        }
        self.fill_solution(status, iterations, start);
        self.scaling.unscale(&mut self.solution);
        Ok(&self.solution)
    }

    fn fill_solution(&mut self, status: Status, iterations: usize, start: Instant) {
        let sol = &mut self.solution;
        self.outer
            .write_solution(sol, &self.jac_rows, &self.jac_cols);
        sol.status = status;
        let (a, b) = (self.outer.statistics(), self.inner.statistics());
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

    /// The structure of the final KKT system ([`FinalKkt`] with `version` 0 and values
    /// that mean nothing): available before any solve, for workspaces built from it.
    pub fn final_kkt_structure(&self) -> FinalKkt<'_> {
        self.final_view(0)
    }

    fn final_view(&self, version: u64) -> FinalKkt<'_> {
        let (matrix, free_index, active_index) = self.outer.final_matrix();
        FinalKkt {
            matrix,
            n_variables: self.n,
            n_constraints: self.m,
            free_index,
            active_index,
            unbounded: &self.final_unbounded,
            equality: &self.final_equality,
            structure: self.structure,
            version,
        }
    }

    /// The exact final KKT system of the last solve (module documentation), assembled
    /// on the first call after the solve (no allocation).
    ///
    /// # Errors
    /// [`SolverError::KktUnavailable`] when the last solve ended without a finite final
    /// iterate (or its Hessian could not be evaluated), or ran with
    /// [`Settings::final_kkt`] off.
    pub fn final_kkt(&mut self) -> Result<FinalKkt<'_>, SolverError> {
        let version = match self.final_kkt {
            FinalState::Unavailable => {
                return Err(SolverError::KktUnavailable("no finite final iterate"));
            }
            FinalState::NotRequested => {
                return Err(SolverError::KktUnavailable(
                    "the solve ran with Settings::final_kkt = false",
                ));
            }
            FinalState::Assembled(version) => version,
            FinalState::Pending => {
                self.outer.assemble_exact_kkt();
                if self.scaling.active {
                    let (sf, d) = self.scaling.factors();
                    self.outer.unscale_exact_kkt(sf, d);
                }
                let version = next_stamp();
                self.final_kkt = FinalState::Assembled(version);
                version
            }
        };
        Ok(self.final_view(version))
    }
}

/// Forwards a sized or unsized problem as `dyn Nlp`.
/// The problem as the iteration sees it: objective times `sf`, constraint row `i` times
/// `d[i]` (no factors: `d` empty), the Hessian's multipliers scaled alike into `lam`.
struct Adapter<'a, P: Nlp + ?Sized> {
    problem: &'a mut P,
    sf: f64,
    d: &'a [f64],
    jac_rows: &'a [usize],
    lam: &'a mut [f64],
}

impl<P: Nlp + ?Sized> Nlp for Adapter<'_, P> {
    fn num_variables(&self) -> usize {
        self.problem.num_variables()
    }
    fn num_constraints(&self) -> usize {
        self.problem.num_constraints()
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        self.problem.bounds(x_l, x_u, g_l, g_u)
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.problem.initial_point(x)
    }
    fn jacobian_nnz(&self) -> usize {
        self.problem.jacobian_nnz()
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.problem.jacobian_structure(rows, cols)
    }
    fn hessian_nnz(&self) -> usize {
        self.problem.hessian_nnz()
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.problem.hessian_structure(rows, cols)
    }
    fn objective(&mut self, x: &[f64]) -> super::problem::EvalResult<f64> {
        Ok(self.sf * self.problem.objective(x)?)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> super::problem::EvalResult<()> {
        self.problem.gradient(x, grad)?;
        if self.sf != 1.0 {
            for v in grad.iter_mut() {
                *v *= self.sf;
            }
        }
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> super::problem::EvalResult<()> {
        self.problem.constraints(x, g)?;
        for (v, &d) in g.iter_mut().zip(self.d) {
            *v *= d;
        }
        Ok(())
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> super::problem::EvalResult<()> {
        self.problem.jacobian_values(x, values)?;
        if !self.d.is_empty() {
            for (v, &r) in values.iter_mut().zip(self.jac_rows) {
                *v *= self.d[r];
            }
        }
        Ok(())
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> super::problem::EvalResult<()> {
        if self.d.is_empty() {
            return self
                .problem
                .hessian_values(x, obj_factor * self.sf, lambda, values);
        }
        for ((l, &v), &d) in self.lam.iter_mut().zip(lambda).zip(self.d) {
            *l = v * d;
        }
        self.problem
            .hessian_values(x, obj_factor * self.sf, self.lam, values)
    }
    fn stages(&self) -> Option<Stages> {
        self.problem.stages()
    }
}

/// The scaling of one solve ([`Settings::nlp_scaling_method`]): the factors, the scaled
/// bounds and warm-start duals, and the buffers of the evaluations at the start, all
/// allocated once.
#[derive(Debug)]
struct Scaling {
    /// Whether any factor differs from 1.
    active: bool,
    /// Whether any row's factor differs from 1.
    rows_scaled: bool,
    /// The objective's factor.
    sf: f64,
    /// The rows' factors (all 1 unless gradient-based).
    d: Vec<f64>,
    /// Scaled constraint bounds.
    g_l: Vec<f64>,
    g_u: Vec<f64>,
    /// Scaled warm-start duals.
    lambda: Vec<f64>,
    z_l: Vec<f64>,
    z_u: Vec<f64>,
    /// The rows' gradient norms at the start.
    norms: Vec<f64>,
    /// The starting point and its gradient and Jacobian.
    x0: Vec<f64>,
    grad: Vec<f64>,
    jac: Vec<f64>,
}

impl Scaling {
    fn new(n: usize, m: usize, nj: usize) -> Self {
        Self {
            active: false,
            rows_scaled: false,
            sf: 1.0,
            d: vec![1.0; m],
            g_l: vec![0.0; m],
            g_u: vec![0.0; m],
            lambda: vec![0.0; m],
            z_l: vec![0.0; n],
            z_u: vec![0.0; n],
            norms: vec![0.0; m],
            x0: vec![0.0; n],
            grad: vec![0.0; n],
            jac: vec![0.0; nj],
        }
    }

    /// The factors for a solve from `x0` (the warm start's point, or the problem's
    /// initial point). A gradient or Jacobian that cannot be evaluated there, or is not
    /// finite, leaves the factors at 1 (the iteration then reports the problem).
    fn compute<P: Nlp + ?Sized>(
        &mut self,
        problem: &mut P,
        set: &Settings,
        x0: Option<&[f64]>,
        jac_rows: &[usize],
        bounds: (&[f64], &[f64]),
    ) {
        self.sf = 1.0;
        self.d.fill(1.0);
        if set.nlp_scaling_method == NlpScalingMethod::GradientBased {
            match x0 {
                Some(x) => self.x0.copy_from_slice(x),
                None => problem.initial_point(&mut self.x0),
            }
            let factor = |norm: f64| {
                if norm.is_finite() && norm > set.nlp_scaling_max_gradient {
                    (set.nlp_scaling_max_gradient / norm).max(set.nlp_scaling_min_value)
                } else {
                    1.0
                }
            };
            if problem.gradient(&self.x0, &mut self.grad).is_ok() {
                self.sf = factor(self.grad.iter().fold(0.0f64, |m, v| m.max(v.abs())));
            }
            if !self.d.is_empty() && problem.jacobian_values(&self.x0, &mut self.jac).is_ok() {
                // the rows' max-norms in d, then their factors
                let norms = &mut self.norms;
                norms.fill(0.0);
                for (&r, &v) in jac_rows.iter().zip(&self.jac) {
                    norms[r] = norms[r].max(v.abs());
                }
                for (d, &norm) in self.d.iter_mut().zip(norms.iter()) {
                    *d = factor(norm);
                }
            }
        }
        self.sf *= set.obj_scaling_factor;
        self.rows_scaled = self.d.iter().any(|&d| d != 1.0);
        self.active = self.sf != 1.0 || self.rows_scaled;
        if !self.active {
            return;
        }
        let (g_l, g_u) = bounds;
        for i in 0..self.d.len() {
            let d = self.d[i];
            let scale = |b: f64| if b.abs() < INFINITE_BOUND { b * d } else { b };
            self.g_l[i] = scale(g_l[i]);
            self.g_u[i] = scale(g_u[i]);
        }
    }

    /// The constraint bounds of the scaled problem.
    fn bounds<'a>(&'a self, g_l: &'a [f64], g_u: &'a [f64]) -> (&'a [f64], &'a [f64]) {
        if self.active {
            (&self.g_l, &self.g_u)
        } else {
            (g_l, g_u)
        }
    }

    /// A warm start's duals for the scaled problem, `lambda_i sf / d_i` and `z sf`, into
    /// the buffers ([`Scaling::duals`] hands them out).
    fn scale_duals(&mut self, lambda: &[f64], z_l: &[f64], z_u: &[f64]) {
        if !self.active {
            return;
        }
        for ((s, &v), &d) in self.lambda.iter_mut().zip(lambda).zip(&self.d) {
            *s = v * self.sf / d;
        }
        for (s, &v) in self.z_l.iter_mut().zip(z_l) {
            *s = v * self.sf;
        }
        for (s, &v) in self.z_u.iter_mut().zip(z_u) {
            *s = v * self.sf;
        }
    }

    /// The warm start's duals of the scaled problem (after [`Scaling::scale_duals`]).
    fn duals<'a>(
        &'a self,
        lambda: &'a [f64],
        z_l: &'a [f64],
        z_u: &'a [f64],
    ) -> (&'a [f64], &'a [f64], &'a [f64]) {
        if self.active {
            (&self.lambda, &self.z_l, &self.z_u)
        } else {
            (lambda, z_l, z_u)
        }
    }

    /// The objective's factor and the rows' factors (empty when all are 1), for the
    /// [`Adapter`].
    fn factors(&self) -> (f64, &[f64]) {
        (self.sf, if self.rows_scaled { &self.d } else { &[] })
    }

    /// The solution of the scaled problem in the problem's own terms.
    fn unscale(&self, sol: &mut Solution) {
        if !self.active {
            return;
        }
        sol.objective /= self.sf;
        for ((g, l), &d) in sol.g.iter_mut().zip(sol.lambda.iter_mut()).zip(&self.d) {
            *g /= d;
            *l *= d / self.sf;
        }
        for z in sol.z_l.iter_mut().chain(sol.z_u.iter_mut()) {
            *z /= self.sf;
        }
    }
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
/// iteration. A workspace of the same structure given this memory
/// ([`Solver::restore_memory`]) solves and factorises the next problems bit for bit as
/// the one it came from (e.g. after a checkpoint); the verdicts only save
/// factorisations.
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
        }
    }

    /// Puts a [`Solver::memory`] of a workspace of the same structure into this one
    /// (allocation-free).
    pub fn restore_memory(&mut self, memory: &SolverMemory) {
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
    }
}
