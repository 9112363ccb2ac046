//! The primal-dual interior-point iteration (Waechter and Biegler 2006), in IPOPT's parts.
//!
//! Inequalities get slacks, `g(x) - s = 0` with `d_l <= s <= d_u`; equalities stay
//! `c(x) = g(x) - g_l = 0`; fixed variables are removed. For barrier parameter `mu` the
//! iteration applies Newton's method to the perturbed KKT conditions
//!
//! ```text
//!     grad f + J' y - z_l + z_u = 0,        -y_d - v_l + v_u = 0,
//!     c(x) = 0,  d(x) - s = 0,
//!     (x - x_l) z_l = mu,  (x_u - x) z_u = mu,  (s - d_l) v_l = mu,  (d_u - s) v_u = mu.
//! ```
//!
//! One iteration ([`Ipm::run`], in this file) reads, part by part:
//!
//! 0. [`bounds`]: the bounds of the free variables and of the slacks, one
//!    [`BoundSet`] type each, with every loop over the finite bounds
//!    (barrier terms and slopes, fraction to the boundary, multiplier steps and the
//!    complementarity products);
//! 1. [`iterate`]: the iterate `(x, s, y, z_l, z_u, v_l, v_u)`, the problem's functions
//!    and derivatives evaluated at it, its initialisation, and the optimality errors
//!    (scaled dual infeasibility, primal infeasibility, complementarity) that stop the
//!    iteration;
//! 2. [`barrier`]: the barrier parameter's update, monotone (Fiacco-McCormick) or
//!    adaptive with the probing (Mehrotra) or the quality-function oracle (IPOPT's
//!    `MuUpdate` / `MuOracle`);
//! 3. [`direction`]: the Newton direction from the reduced KKT system and the recovery of
//!    the slack and bound-multiplier steps;
//! 4. [`inertia`]: the inertia correction of that system (IPOPT's perturbation handler:
//!    `delta_w`, `delta_c`, and the verdicts on structural degeneracy);
//! 5. [`line_search`]: the fraction-to-the-boundary rule, the filter line search on
//!    `(theta, phi)` with the second-order correction, and the step's acceptance;
//! 6. [`restoration`](mod@restoration): what the restoration phase ([`super::resto`]) needs of this
//!    iterate: the test of a restored point against the outer filter, and the return to
//!    the outer problem.
//!
//! 7. [`solution`]: what the driver ([`super::Solver`]) sets and reads of the workspace:
//!    the start, the solution in the problem's numbering, the exact final KKT matrix.
//!
//! The workspace [`Ipm`] holds the classification of variables and rows (free and fixed
//! variables, active rows, equality rows, pivot pairs), the KKT matrix and every vector
//! of the iteration, allocated once per problem structure: a warm solve allocates
//! nothing. Its fields are private to this module and its parts; the driver goes
//! through methods.

use std::time::Instant;

use super::kkt::{KktMatrix, NONE, inf_norm};
use super::linear_solver::{Backend, FactorOutcome, Staged};
use super::problem::{INFINITE_BOUND, Nlp, Stages};
use super::settings::{
    AdaptiveMuOracle, BoundMultInitMethod, LinearSolverKind, MuStrategy, PivotPairs, Settings,
};
use super::types::{IterationInfo, IterationObserver, SolverError, Statistics, Status};

mod barrier;
mod bounds;
mod direction;
mod inertia;
mod iterate;
mod line_search;
mod restoration;
mod solution;

pub(crate) use restoration::{RestoStructure, restoration};

use barrier::ADAPT_NUM_REFS;
use bounds::BoundSet;
use direction::KAPPA_D;
use inertia::Degeneracy;

/// Sink of the iteration log and the observer, shared by the main and restoration runs.
pub(crate) struct Output<'a> {
    pub log: Option<&'a mut (dyn std::io::Write + 'static)>,
    pub observer: Option<&'a mut (dyn IterationObserver + 'static)>,
    pub print_level: u8,
    pub header_due: usize,
}

impl Output<'_> {
    fn emit(&mut self, info: &IterationInfo) {
        if let Some(o) = self.observer.as_deref_mut() {
            o.observe(info);
        }
        if self.print_level == 0 {
            return;
        }
        if let Some(w) = self.log.as_deref_mut() {
            if self.header_due == 0 {
                let _ = writeln!(
                    w,
                    "iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) alpha_du alpha_pr  ls"
                );
                self.header_due = 10;
            }
            self.header_due -= 1;
            let rg = if info.regularization > 0.0 {
                info.regularization.log10()
            } else {
                f64::NAN
            };
            let _ = write!(
                w,
                "{:4}{} {:14.7e} {:8.2e} {:8.2e} {:6.1} {:8.2e} ",
                info.iter,
                if info.restoration { 'r' } else { ' ' },
                info.objective,
                info.inf_pr,
                info.inf_du,
                info.mu.log10(),
                info.d_norm,
            );
            if rg.is_nan() {
                let _ = write!(w, "{:>6} ", "-");
            } else {
                let _ = write!(w, "{:6.1} ", rg);
            }
            let _ = writeln!(
                w,
                "{:8.2e} {:8.2e} {:3}{}",
                info.alpha_du,
                info.alpha_pr,
                info.ls_trials,
                if info.soc { "s" } else { "" }
            );
        }
    }
}

/// State shared by one outer solve and its restoration runs.
pub(crate) struct RunCtx<'a> {
    pub start: Instant,
    pub iter: usize,
    pub out: Output<'a>,
}

/// What the restoration run checks after each of its iterations.
pub(crate) struct RestoCheck<'a> {
    /// The outer workspace (filter, bounds, mu).
    pub outer: &'a Ipm,
    /// Objective of the original problem at the last evaluated restoration point.
    pub f_orig: &'a std::cell::Cell<f64>,
    /// Max-norm infeasibility of the original problem when the restoration phase
    /// started (IPOPT's `orig_curr_inf_pr`).
    pub inf_pr_start: f64,
}

/// How a call of [`Ipm::run`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RunEnd {
    /// Termination with a status.
    Finished(Status),
    /// The step computation or line search failed: the caller must restore.
    NeedRestoration,
    /// (Restoration runs only) the point is acceptable to the outer problem.
    RestoSuccess,
}

/// Workspace and iterate of the interior-point method for one problem structure.
#[derive(Debug)]
pub(crate) struct Ipm {
    n: usize,
    m: usize,
    nf: usize,
    ma: usize,
    xf: Vec<usize>,
    act: Vec<usize>,
    col_free: Vec<usize>,
    row_act: Vec<usize>,
    x_l_full: Vec<f64>,
    x_u_full: Vec<f64>,
    g_l_full: Vec<f64>,
    g_u_full: Vec<f64>,
    /// Bounds of the free variables.
    xb: BoundSet,
    is_eq: Vec<bool>,
    /// `(free variable, active row)` pairs pivoted together (1x1 or 2x2): a variable
    /// without bounds and without a Hessian diagonal entry, and an equality row through
    /// it ([`structural_pairs`]). Part of the classification of the workspace.
    pivot_pairs: Vec<(usize, usize)>,
    /// Bounds of the slacks of the active rows (none on equality rows).
    sb: BoundSet,
    n_bounds: usize,
    jac_k: Vec<usize>,
    jac_j: Vec<usize>,
    kkt: KktMatrix<Backend>,
    // evaluations
    x_full: Vec<f64>,
    lam_full: Vec<f64>,
    f: f64,
    grad_full: Vec<f64>,
    g_full: Vec<f64>,
    jac_vals: Vec<f64>,
    hess_vals: Vec<f64>,
    grad: Vec<f64>,
    cres: Vec<f64>,
    jty: Vec<f64>,
    // iterate
    x: Vec<f64>,
    s: Vec<f64>,
    y: Vec<f64>,
    zl: Vec<f64>,
    zu: Vec<f64>,
    vl: Vec<f64>,
    vu: Vec<f64>,
    // trial
    x_t: Vec<f64>,
    s_t: Vec<f64>,
    f_t: f64,
    g_t: Vec<f64>,
    cres_t: Vec<f64>,
    // direction
    dx: Vec<f64>,
    ds: Vec<f64>,
    dy: Vec<f64>,
    dzl: Vec<f64>,
    dzu: Vec<f64>,
    dvl: Vec<f64>,
    dvu: Vec<f64>,
    dx_c: Vec<f64>,
    ds_c: Vec<f64>,
    dy_c: Vec<f64>,
    rx: Vec<f64>,
    rs: Vec<f64>,
    rg: Vec<f64>,
    c_soc: Vec<f64>,
    dfac: Vec<f64>,
    /// Affine-scaling and centring directions of the quality-function oracle, each laid
    /// out as `[dx, dzl, dzu | ds, dvl, dvu]` (`3 nf + 3 ma`).
    qf_aff: Vec<f64>,
    qf_cen: Vec<f64>,
    rhs: Vec<f64>,
    sol: Vec<f64>,
    // algorithmic state
    filter: Vec<(f64, f64)>,
    mu: f64,
    tau: f64,
    tau_min: f64,
    dw_last: f64,
    dw_cur: f64,
    dc_cur: f64,
    /// Backward error of the last refined solve.
    last_rel: f64,
    /// Kept across solves of this structure.
    hess_degenerate: Degeneracy,
    degen_iters: usize,
    jac_degenerate: Degeneracy,
    jac_degen_iters: usize,
    theta_max: f64,
    theta_min: f64,
    acceptable_count: usize,
    free_mode: bool,
    refs: [f64; ADAPT_NUM_REFS],
    n_refs: usize,
    mu_max: f64,
    tiny_steps: usize,
    force_mu_decrease: bool,
    last_alpha_pr: f64,
    last_alpha_du: f64,
    last_d_norm: f64,
    last_ls: usize,
    last_soc: bool,
    is_resto: bool,
    stats: Statistics,
}

fn finite_bound(v: f64) -> bool {
    v.is_finite() && v.abs() < INFINITE_BOUND
}

/// Two equal finite bounds: a fixed variable, or an equality row.
fn equal_bounds(l: f64, u: f64) -> bool {
    finite_bound(l) && finite_bound(u) && l == u
}

/// Pairs `(j, k)` of a free variable `j` whose diagonal of the KKT matrix is
/// structurally zero (no bounds, no Hessian diagonal entry) with an equality row `k`
/// that has an entry in column `j`, in the reduced numbering of `hess` and `jac`
/// (`jac` rows are `nf + k`). Each variable takes the lowest-numbered equality row not
/// yet taken (in a stage-major transcription: the row that defines it), in the order
/// of the variables. A pivot-free `L D L^T` meets an exact zero pivot on such a
/// variable in any order; the pair is pivoted together instead (a 1x1 or 2x2 pivot
/// chosen per factorisation, see `kkt.rs`), which is what lets `delta_w = 0` be tried
/// and accepted. With `zero_diagonal_only = false` every free variable without bounds
/// is a candidate ([`PivotPairs::Unbounded`]).
fn structural_pairs(
    nf: usize,
    ma: usize,
    hess: &[(usize, usize)],
    jac: &[(usize, usize)],
    unbounded: impl Fn(usize) -> bool,
    is_eq_row: impl Fn(usize) -> bool,
    zero_diagonal_only: bool,
) -> Vec<(usize, usize)> {
    let mut has_diag = vec![false; nf];
    for &(r, c) in hess {
        if r != NONE && r == c {
            has_diag[r] = true;
        }
    }
    let candidate: Vec<bool> = (0..nf)
        .map(|j| !(zero_diagonal_only && has_diag[j]) && unbounded(j))
        .collect();
    let mut rows_of: Vec<Vec<usize>> = vec![Vec::new(); nf];
    for &(r, c) in jac {
        if r != NONE && c != NONE && candidate[c] && is_eq_row(r - nf) {
            rows_of[c].push(r - nf);
        }
    }
    let mut taken = vec![false; ma];
    let mut pairs = Vec::new();
    for (j, rows) in rows_of.iter_mut().enumerate() {
        rows.sort_unstable();
        if let Some(&k) = rows.iter().find(|&&k| !taken[k]) {
            taken[k] = true;
            pairs.push((j, k));
        }
    }
    pairs
}

impl Ipm {
    /// The pivot pairing of the final KKT system for the current structure and bounds:
    /// per free variable whether it has no finite bound, per active row whether its
    /// bounds are equal ([`super::solver::FinalKkt`]).
    pub fn final_pairing(&self) -> (Vec<bool>, Vec<bool>) {
        let unbounded: Vec<bool> = self
            .xf
            .iter()
            .map(|&j| !finite_bound(self.x_l_full[j]) && !finite_bound(self.x_u_full[j]))
            .collect();
        let equality: Vec<bool> = self
            .act
            .iter()
            .map(|&i| equal_bounds(self.g_l_full[i], self.g_u_full[i]))
            .collect();
        (unbounded, equality)
    }

    /// Builds the workspace from explicit structure data. Bounds only classify
    /// variables (fixed or free) and rows (active or free); they are re-read by
    /// [`Ipm::set_bounds`] before each solve.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        n: usize,
        m: usize,
        jac_rows: &[usize],
        jac_cols: &[usize],
        hess_rows: &[usize],
        hess_cols: &[usize],
        x_l: &[f64],
        x_u: &[f64],
        g_l: &[f64],
        g_u: &[f64],
        max_iter: usize,
        pivot_pairs: PivotPairs,
        stages: Option<(&Stages, LinearSolverKind)>,
    ) -> Result<Self, SolverError> {
        let mut col_free = vec![NONE; n];
        let mut xf = Vec::new();
        for j in 0..n {
            if !equal_bounds(x_l[j], x_u[j]) {
                col_free[j] = xf.len();
                xf.push(j);
            }
        }
        let mut row_act = vec![NONE; m];
        let mut act = Vec::new();
        for i in 0..m {
            if finite_bound(g_l[i]) || finite_bound(g_u[i]) {
                row_act[i] = act.len();
                act.push(i);
            }
        }
        let nf = xf.len();
        let ma = act.len();
        let jac_k: Vec<usize> = jac_rows.iter().map(|&r| row_act[r]).collect();
        let jac_j: Vec<usize> = jac_cols.iter().map(|&c| col_free[c]).collect();
        let hess: Vec<(usize, usize)> = hess_rows
            .iter()
            .zip(hess_cols)
            .map(|(&r, &c)| (col_free[r], col_free[c]))
            .collect();
        let jac: Vec<(usize, usize)> = jac_k
            .iter()
            .zip(&jac_j)
            .map(|(&k, &j)| {
                if k == NONE || j == NONE {
                    (NONE, NONE)
                } else {
                    (nf + k, j)
                }
            })
            .collect();
        let is_eq_row = |k: usize| {
            let i = act[k];
            equal_bounds(g_l[i], g_u[i])
        };
        let unbounded = |jf: usize| {
            let j = xf[jf];
            !finite_bound(x_l[j]) && !finite_bound(x_u[j])
        };
        let pivot_pairs = if pivot_pairs == PivotPairs::Off {
            Vec::new()
        } else {
            let zero_diagonal_only = pivot_pairs == PivotPairs::ZeroDiagonal;
            structural_pairs(
                nf,
                ma,
                &hess,
                &jac,
                unbounded,
                is_eq_row,
                zero_diagonal_only,
            )
        };
        let kkt_pairs: Vec<(usize, usize)> =
            pivot_pairs.iter().map(|&(j, k)| (j, nf + k)).collect();
        let node_stage: Option<Vec<usize>> = stages.and_then(|(st, kind)| {
            (kind != LinearSolverKind::Sparse).then(|| {
                let vars = xf.iter().map(|&j| st.variable[j]);
                vars.chain(act.iter().map(|&i| st.constraint[i])).collect()
            })
        });
        let build = |staged: Option<Staged>| {
            let stage = staged.and_then(|b| node_stage.as_deref().map(|st| (st, b)));
            KktMatrix::new(nf + ma, nf, &hess, &jac, &kkt_pairs, stage)
        };
        let kkt = match stages.map(|(_, kind)| kind) {
            Some(LinearSolverKind::Stagewise) => build(Some(Staged::Blocks))?,
            Some(LinearSolverKind::Riccati) => build(Some(Staged::Riccati))?,
            Some(LinearSolverKind::Auto) => build(Some(Staged::Riccati))
                .or_else(|_| build(Some(Staged::Blocks)))
                .or_else(|_| build(None))?,
            _ => build(None)?,
        };
        let dim = nf + ma;
        let z = |len: usize| vec![0.0; len];
        Ok(Self {
            n,
            m,
            nf,
            ma,
            xf,
            act,
            col_free,
            row_act,
            x_l_full: x_l.to_vec(),
            x_u_full: x_u.to_vec(),
            g_l_full: g_l.to_vec(),
            g_u_full: g_u.to_vec(),
            xb: BoundSet::new(nf),
            is_eq: vec![false; ma],
            pivot_pairs,
            sb: BoundSet::new(ma),
            n_bounds: 0,
            jac_k,
            jac_j,
            kkt,
            x_full: z(n),
            lam_full: z(m),
            f: 0.0,
            grad_full: z(n),
            g_full: z(m),
            jac_vals: z(jac_rows.len()),
            hess_vals: z(hess_rows.len()),
            grad: z(nf),
            cres: z(ma),
            jty: z(nf),
            x: z(nf),
            s: z(ma),
            y: z(ma),
            zl: z(nf),
            zu: z(nf),
            vl: z(ma),
            vu: z(ma),
            x_t: z(nf),
            s_t: z(ma),
            f_t: 0.0,
            g_t: z(m),
            cres_t: z(ma),
            dx: z(nf),
            ds: z(ma),
            dy: z(ma),
            dzl: z(nf),
            dzu: z(nf),
            dvl: z(ma),
            dvu: z(ma),
            dx_c: z(nf),
            ds_c: z(ma),
            dy_c: z(ma),
            rx: z(nf),
            rs: z(ma),
            rg: z(ma),
            c_soc: z(ma),
            dfac: z(ma),
            qf_aff: z(3 * nf + 3 * ma),
            qf_cen: z(3 * nf + 3 * ma),
            rhs: z(dim),
            sol: z(dim),
            filter: Vec::with_capacity(max_iter + 16),
            mu: 0.1,
            tau: 0.99,
            tau_min: 0.99,
            dw_last: 0.0,
            dw_cur: 0.0,
            dc_cur: 0.0,
            last_rel: 0.0,
            hess_degenerate: Degeneracy::NotYetDetermined,
            degen_iters: 0,
            jac_degenerate: Degeneracy::NotYetDetermined,
            jac_degen_iters: 0,
            theta_max: 0.0,
            theta_min: 0.0,
            acceptable_count: 0,
            free_mode: true,
            refs: [0.0; ADAPT_NUM_REFS],
            n_refs: 0,
            mu_max: iterate::MU_MAX_DEFAULT,
            tiny_steps: 0,
            force_mu_decrease: false,
            last_alpha_pr: 0.0,
            last_alpha_du: 0.0,
            last_d_norm: 0.0,
            last_ls: 0,
            last_soc: false,
            is_resto: false,
            stats: Statistics::default(),
        })
    }

    /// True when the bounds keep the classification (fixed variables, active rows) of
    /// this workspace.
    pub fn same_classification(&self, x_l: &[f64], x_u: &[f64], g_l: &[f64], g_u: &[f64]) -> bool {
        (0..self.n).all(|j| {
            let fixed = equal_bounds(x_l[j], x_u[j]);
            fixed == (self.col_free[j] == NONE)
        }) && (0..self.m).all(|i| {
            let active = finite_bound(g_l[i]) || finite_bound(g_u[i]);
            active == (self.row_act[i] != NONE)
        }) && self.pivot_pairs.iter().all(|&(jf, k)| {
            let (j, i) = (self.xf[jf], self.act[k]);
            !finite_bound(x_l[j])
                && !finite_bound(x_u[j])
                && finite_bound(g_l[i])
                && g_l[i] == g_u[i]
        })
    }

    /// Copies the bounds (same classification assumed) into the reduced arrays.
    pub fn set_bounds(&mut self, x_l: &[f64], x_u: &[f64], g_l: &[f64], g_u: &[f64]) {
        self.x_l_full.copy_from_slice(x_l);
        self.x_u_full.copy_from_slice(x_u);
        self.g_l_full.copy_from_slice(g_l);
        self.g_u_full.copy_from_slice(g_u);
        for (jf, &j) in self.xf.iter().enumerate() {
            self.xb.has_lower[jf] = finite_bound(x_l[j]);
            self.xb.has_upper[jf] = finite_bound(x_u[j]);
            self.xb.lower[jf] = x_l[j];
            self.xb.upper[jf] = x_u[j];
        }
        for (k, &i) in self.act.iter().enumerate() {
            let (l, u) = (g_l[i], g_u[i]);
            let eq = equal_bounds(l, u);
            self.is_eq[k] = eq;
            self.sb.has_lower[k] = !eq && finite_bound(l);
            self.sb.has_upper[k] = !eq && finite_bound(u);
            self.sb.lower[k] = l;
            self.sb.upper[k] = u;
        }
        self.n_bounds = self.xb.count() + self.sb.count();
        for j in 0..self.n {
            if self.col_free[j] == NONE {
                self.x_full[j] = x_l[j];
            }
        }
    }

    // ------------------------------------------------------------------ evaluations

    /// Runs iterations from the current (evaluated) iterate.
    pub fn run(
        &mut self,
        prob: &mut dyn Nlp,
        set: &Settings,
        ctx: &mut RunCtx<'_>,
        resto: Option<&RestoCheck<'_>>,
    ) -> RunEnd {
        loop {
            let (dual, primal, compl, s_d, s_c) = self.errors(set.mu_target);
            let e0 = (dual / s_d).max(primal).max(compl / s_c);
            let info = IterationInfo {
                iter: ctx.iter,
                restoration: self.is_resto,
                objective: self.f,
                inf_pr: primal,
                inf_du: dual,
                mu: self.mu,
                d_norm: self.last_d_norm,
                regularization: self.dw_cur,
                alpha_du: self.last_alpha_du,
                alpha_pr: self.last_alpha_pr,
                ls_trials: self.last_ls,
                soc: self.last_soc,
            };
            ctx.out.emit(&info);

            if let Some(rc) = resto
                && self.resto_point_acceptable(rc, set)
            {
                return RunEnd::RestoSuccess;
            }
            let viol = self.constr_viol();
            if e0 <= set.tol
                && dual <= set.dual_inf_tol
                && viol <= set.constr_viol_tol
                && compl <= set.compl_inf_tol
            {
                return RunEnd::Finished(Status::Solved);
            }
            if set.acceptable_iter > 0
                && e0 <= set.acceptable_tol
                && dual <= set.acceptable_dual_inf_tol
                && viol <= set.acceptable_constr_viol_tol
                && compl <= set.acceptable_compl_inf_tol
            {
                self.acceptable_count += 1;
                if self.acceptable_count >= set.acceptable_iter {
                    return RunEnd::Finished(Status::SolvedToAcceptableLevel);
                }
            } else {
                self.acceptable_count = 0;
            }
            if ctx.iter >= set.max_iter {
                return RunEnd::Finished(Status::MaxIterations);
            }
            if ctx.start.elapsed().as_secs_f64() > set.max_wall_time {
                return RunEnd::Finished(Status::MaxWallTime);
            }
            if inf_norm(&self.x) > set.diverging_iterates_tol {
                return RunEnd::Finished(Status::DivergingIterates);
            }
            if self.tiny_steps >= 2 && self.mu <= self.mu_floor(set) * 1.0000001 {
                return RunEnd::Finished(if e0 <= set.acceptable_tol {
                    Status::SolvedToAcceptableLevel
                } else {
                    Status::SearchDirectionTooSmall
                });
            }
            if !self.eval_hess(prob, 1.0) {
                return RunEnd::Finished(Status::InvalidNumber);
            }
            if !self.factorize_with_correction() {
                return RunEnd::NeedRestoration;
            }
            let errors = barrier::Errors {
                dual,
                primal,
                s_d,
                s_c,
            };
            if !barrier::update_mu(self, set, errors) {
                return RunEnd::NeedRestoration;
            }
            if !self.compute_direction(self.mu, set, false) {
                return RunEnd::NeedRestoration;
            }
            if !self.line_search(prob, set) {
                return RunEnd::NeedRestoration;
            }
            ctx.iter += 1;
            self.stats.iterations += 1;
            if !self.eval_derivs(prob) {
                return RunEnd::Finished(Status::InvalidNumber);
            }
        }
    }
}
