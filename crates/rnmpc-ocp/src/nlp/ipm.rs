//! The primal-dual interior-point iteration (Waechter and Biegler 2006).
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
//! Eliminating the bound multipliers and the slack step gives the reduced system
//!
//! ```text
//!     [ W + Sigma_x + delta_w I    J'                    ] [dx]   [ r_x ]
//!     [ J                         -(D_s + delta_c I)     ] [dy] = [ r_g ]
//! ```
//!
//! with `Sigma_x = Z_l/(X - X_l) + Z_u/(X_u - X)`, `D_s = 1/(Sigma_s + delta_w)` on
//! inequality rows and `0` on equality rows, `r_g = -c + r_s D_s` on inequality rows and
//! `ds = D_s (r_s + dy)`. Its inertia must be `(n_free, m_active, 0)`, otherwise
//! `delta_w` grows by IPOPT's rules (first 1e-4, then x100 / x8, decrease /3 on the next
//! iteration, bounds 1e-20 and 1e40) and a zero pivot triggers `delta_c = 1e-8 mu^0.25`.
//!
//! The step lengths obey the fraction-to-the-boundary rule with `tau = max(tau_min,
//! 1 - mu)`; the primal step is found by the filter line search on
//! `(theta, phi) = (||c(x), d(x) - s||_1, barrier objective)` with the switching
//! condition (`s_phi = 2.3`, `s_theta = 1.1`, `delta = 1`), Armijo condition
//! (`eta_phi = 1e-8`), sufficient-decrease margins (`gamma_theta = 1e-5`,
//! `gamma_phi = 1e-8`), up to `max_soc` second-order corrections (`kappa_soc = 0.99`) and
//! the `alpha_min` of equation (23) (`gamma_alpha = 0.05`). After a step the bound
//! multipliers are projected to `[mu/(kappa_sigma s), kappa_sigma mu/s]`. The barrier
//! objective includes IPOPT's damping `kappa_d mu (x - x_l)` (`kappa_d = 1e-5`) for
//! variables bounded on one side only. When the line search fails, the caller runs the
//! restoration phase ([`super::resto`]).

use std::time::Instant;

use super::final_system::FinalSystem;
use super::kkt::{FactorOutcome, KktMatrix, NONE, inf_norm};
use super::problem::{INFINITE_BOUND, Nlp};
use super::settings::{AdaptiveMuOracle, BoundMultInitMethod, MuStrategy, PivotPairs, Settings};
use super::types::{IterationInfo, IterationObserver, SolverError, Statistics, Status};

const KAPPA_D: f64 = 1e-5;
const S_MAX: f64 = 100.0;
const GAMMA_THETA: f64 = 1e-5;
const GAMMA_PHI: f64 = 1e-8;
const S_PHI: f64 = 2.3;
const S_THETA: f64 = 1.1;
const DELTA_SW: f64 = 1.0;
const ETA_PHI: f64 = 1e-8;
const GAMMA_ALPHA: f64 = 0.05;
const KAPPA_SOC: f64 = 0.99;
const DW_INIT: f64 = 1e-4;
const DW_MIN: f64 = 1e-20;
const DW_MAX: f64 = 1e40;
const KAPPA_W_PLUS_BAR: f64 = 100.0;
const KAPPA_W_PLUS: f64 = 8.0;
const KAPPA_W_MINUS: f64 = 1.0 / 3.0;
const DC_BAR: f64 = 1e-8;
/// IPOPT's `degen_iters_max`: matrices that must be singular at `delta_w = 0` before
/// the Hessian counts as structurally degenerate.
const DEGEN_ITERS_MAX: usize = 3;
const KAPPA_C: f64 = 0.25;
/// Normwise backward error at which the iterative refinement of a Newton solve stops
/// (IPOPT stops at a residual ratio of 1e-10, `residual_ratio_max`).
const REFINEMENT_TOL: f64 = 1e-10;
/// Normwise backward error above which a refined Newton solve counts as failed and the
/// matrix is refactorised with a larger `delta_w` (IPOPT's `residual_ratio_max`).
const PRETEND_SINGULAR_REL: f64 = 1e-10;
const OBJ_MAX_INC: f64 = 5.0;
const ADAPT_NUM_REFS: usize = 4;
const ADAPT_RED_FACT: f64 = 0.9999;
const ADAPT_MONO_INIT_FACTOR: f64 = 0.8;
const SIGMA_MAX: f64 = 100.0;
const MU_MAX_FACT: f64 = 1e3;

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

/// IPOPT's verdict on the structural degeneracy of the Hessian block (see
/// [`Ipm::factorize_with_correction`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Degeneracy {
    NotYetDetermined,
    NotDegenerate,
    Degenerate,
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
    pub n: usize,
    pub m: usize,
    pub nf: usize,
    pub ma: usize,
    pub xf: Vec<usize>,
    pub act: Vec<usize>,
    pub col_free: Vec<usize>,
    pub row_act: Vec<usize>,
    pub x_l_full: Vec<f64>,
    pub x_u_full: Vec<f64>,
    pub g_l_full: Vec<f64>,
    pub g_u_full: Vec<f64>,
    pub xl: Vec<f64>,
    pub xu: Vec<f64>,
    pub hl: Vec<bool>,
    pub hu: Vec<bool>,
    pub is_eq: Vec<bool>,
    /// `(free variable, active row)` pairs pivoted together (1x1 or 2x2): a variable
    /// without bounds and without a Hessian diagonal entry, and an equality row through
    /// it ([`structural_pairs`]). Part of the classification of the workspace.
    pub pivot_pairs: Vec<(usize, usize)>,
    pub dl: Vec<f64>,
    pub du: Vec<f64>,
    pub hdl: Vec<bool>,
    pub hdu: Vec<bool>,
    n_bounds: usize,
    pub jac_k: Vec<usize>,
    pub jac_j: Vec<usize>,
    pub kkt: KktMatrix,
    // evaluations
    pub x_full: Vec<f64>,
    pub lam_full: Vec<f64>,
    pub f: f64,
    pub grad_full: Vec<f64>,
    pub g_full: Vec<f64>,
    pub jac_vals: Vec<f64>,
    pub hess_vals: Vec<f64>,
    pub grad: Vec<f64>,
    pub cres: Vec<f64>,
    jty: Vec<f64>,
    // iterate
    pub x: Vec<f64>,
    pub s: Vec<f64>,
    pub y: Vec<f64>,
    pub zl: Vec<f64>,
    pub zu: Vec<f64>,
    pub vl: Vec<f64>,
    pub vu: Vec<f64>,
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
    pub filter: Vec<(f64, f64)>,
    pub mu: f64,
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
    pub is_resto: bool,
    pub stats: Statistics,
}

fn finite_bound(v: f64) -> bool {
    v.is_finite() && v.abs() < INFINITE_BOUND
}

/// Two equal finite bounds: a fixed variable, or an equality row.
fn equal_bounds(l: f64, u: f64) -> bool {
    finite_bound(l) && finite_bound(u) && l == u
}

/// Pushes `v` strictly inside `[l, u]` (IPOPT's bound_push / bound_frac rule).
fn push_inside(v: f64, l: f64, u: f64, hl: bool, hu: bool, push: f64, frac: f64) -> f64 {
    match (hl, hu) {
        (true, true) => {
            let pl = (push * l.abs().max(1.0)).min(frac * (u - l));
            let pu = (push * u.abs().max(1.0)).min(frac * (u - l));
            let lo = l + pl;
            let hi = u - pu;
            if lo >= hi {
                0.5 * (l + u)
            } else {
                v.clamp(lo, hi)
            }
        }
        (true, false) => v.max(l + push * l.abs().max(1.0)),
        (false, true) => v.min(u - push * u.abs().max(1.0)),
        (false, false) => v,
    }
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
    /// The final KKT system for the current structure and bounds: its pivot pairs match
    /// the free variables without finite bounds with equality rows (`final_system`).
    pub fn final_system(&self) -> FinalSystem {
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
        FinalSystem::new(&self.kkt, self.nf, &unbounded, &equality)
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
        let kkt = KktMatrix::new(nf + ma, nf, &hess, &jac, &kkt_pairs)?;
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
            xl: z(nf),
            xu: z(nf),
            hl: vec![false; nf],
            hu: vec![false; nf],
            is_eq: vec![false; ma],
            pivot_pairs,
            dl: z(ma),
            du: z(ma),
            hdl: vec![false; ma],
            hdu: vec![false; ma],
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
            mu_max: 1e5,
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
        let mut nb = 0;
        for (jf, &j) in self.xf.iter().enumerate() {
            self.hl[jf] = finite_bound(x_l[j]);
            self.hu[jf] = finite_bound(x_u[j]);
            self.xl[jf] = x_l[j];
            self.xu[jf] = x_u[j];
            nb += self.hl[jf] as usize + self.hu[jf] as usize;
        }
        for (k, &i) in self.act.iter().enumerate() {
            let (l, u) = (g_l[i], g_u[i]);
            let eq = equal_bounds(l, u);
            self.is_eq[k] = eq;
            self.hdl[k] = !eq && finite_bound(l);
            self.hdu[k] = !eq && finite_bound(u);
            self.dl[k] = l;
            self.du[k] = u;
            nb += self.hdl[k] as usize + self.hdu[k] as usize;
        }
        self.n_bounds = nb;
        for j in 0..self.n {
            if self.col_free[j] == NONE {
                self.x_full[j] = x_l[j];
            }
        }
    }

    // ------------------------------------------------------------------ evaluations

    /// Writes the current (or trial) free variables into `x_full`.
    pub fn load_full(&mut self, trial: bool) {
        let src = if trial { &self.x_t } else { &self.x };
        for (jf, &j) in self.xf.iter().enumerate() {
            self.x_full[j] = src[jf];
        }
    }

    fn eval_f(&mut self, prob: &mut dyn Nlp, trial: bool) -> bool {
        self.load_full(trial);
        let t = Instant::now();
        let r = prob.objective(&self.x_full);
        self.stats.time_evaluation += t.elapsed().as_secs_f64();
        self.stats.objective_evaluations += 1;
        match r {
            Ok(v) if v.is_finite() => {
                if trial {
                    self.f_t = v;
                } else {
                    self.f = v;
                }
                true
            }
            _ => false,
        }
    }

    fn eval_g(&mut self, prob: &mut dyn Nlp, trial: bool) -> bool {
        self.load_full(trial);
        let t = Instant::now();
        let out = if trial {
            &mut self.g_t
        } else {
            &mut self.g_full
        };
        let r = prob.constraints(&self.x_full, out);
        self.stats.time_evaluation += t.elapsed().as_secs_f64();
        self.stats.constraint_evaluations += 1;
        if r.is_err() || out.iter().any(|v| !v.is_finite()) {
            return false;
        }
        let (g, s, c) = if trial {
            (&self.g_t, &self.s_t, &mut self.cres_t)
        } else {
            (&self.g_full, &self.s, &mut self.cres)
        };
        for (k, &i) in self.act.iter().enumerate() {
            c[k] = if self.is_eq[k] {
                g[i] - self.dl[k]
            } else {
                g[i] - s[k]
            };
        }
        true
    }

    fn eval_derivs(&mut self, prob: &mut dyn Nlp) -> bool {
        self.load_full(false);
        let t = Instant::now();
        let r1 = prob.gradient(&self.x_full, &mut self.grad_full);
        let r2 = prob.jacobian_values(&self.x_full, &mut self.jac_vals);
        self.stats.time_evaluation += t.elapsed().as_secs_f64();
        self.stats.gradient_evaluations += 1;
        self.stats.jacobian_evaluations += 1;
        if r1.is_err()
            || r2.is_err()
            || self.grad_full.iter().any(|v| !v.is_finite())
            || self.jac_vals.iter().any(|v| !v.is_finite())
        {
            return false;
        }
        for (jf, &j) in self.xf.iter().enumerate() {
            self.grad[jf] = self.grad_full[j];
        }
        true
    }

    fn eval_hess(&mut self, prob: &mut dyn Nlp, obj_factor: f64) -> bool {
        self.load_full(false);
        self.lam_full.fill(0.0);
        for (k, &i) in self.act.iter().enumerate() {
            self.lam_full[i] = self.y[k];
        }
        let t = Instant::now();
        let r = prob.hessian_values(
            &self.x_full,
            obj_factor,
            &self.lam_full,
            &mut self.hess_vals,
        );
        self.stats.time_evaluation += t.elapsed().as_secs_f64();
        self.stats.hessian_evaluations += 1;
        r.is_ok() && self.hess_vals.iter().all(|v| v.is_finite())
    }

    /// Evaluates `f, g, grad f, J` at the current iterate; false on a failed callback.
    pub fn evaluate_current(&mut self, prob: &mut dyn Nlp) -> bool {
        self.eval_f(prob, false) && self.eval_g(prob, false) && self.eval_derivs(prob)
    }

    /// Evaluates the Hessian at the current iterate (for the final KKT system).
    pub fn evaluate_hessian(&mut self, prob: &mut dyn Nlp) -> bool {
        self.eval_hess(prob, 1.0)
    }

    /// Recomputes `cres` from `g_full` and the current slacks.
    pub fn refresh_cres(&mut self) {
        for (k, &i) in self.act.iter().enumerate() {
            self.cres[k] = if self.is_eq[k] {
                self.g_full[i] - self.dl[k]
            } else {
                self.g_full[i] - self.s[k]
            };
        }
    }

    // ------------------------------------------------------------------ initialisation

    /// Standard initial point: pushes `x` (already in `self.x`) and the slacks inside
    /// their bounds, sets bound multipliers and (optionally) least-squares `y`.
    /// `warm` carries (lambda, z_l, z_u) in full numbering when the duals are warm.
    pub fn initialize(
        &mut self,
        prob: &mut dyn Nlp,
        set: &Settings,
        warm: Option<(&[f64], &[f64], &[f64])>,
    ) -> Result<(), Status> {
        let (push, frac) = if warm.is_some() {
            (set.warm_start_bound_push, set.warm_start_bound_frac)
        } else {
            (set.bound_push, set.bound_frac)
        };
        for j in 0..self.nf {
            self.x[j] = push_inside(
                self.x[j], self.xl[j], self.xu[j], self.hl[j], self.hu[j], push, frac,
            );
        }
        if !(self.eval_f(prob, false) && self.eval_g(prob, false) && self.eval_derivs(prob)) {
            return Err(Status::InvalidNumber);
        }
        for (k, &i) in self.act.iter().enumerate() {
            self.s[k] = if self.is_eq[k] {
                0.0
            } else {
                push_inside(
                    self.g_full[i],
                    self.dl[k],
                    self.du[k],
                    self.hdl[k],
                    self.hdu[k],
                    push,
                    frac,
                )
            };
        }
        self.refresh_cres();
        let b = set.bound_mult_init_val;
        // IPOPT's bound_mult_init_method: `constant` (z = bound_mult_init_val) or
        // `mu-based` (z = mu_init / slack)
        let mu_based = set.bound_mult_init_method == BoundMultInitMethod::MuBased;
        let init = |slack: f64| if mu_based { set.mu_init / slack } else { b };
        for j in 0..self.nf {
            self.zl[j] = if self.hl[j] {
                init(self.x[j] - self.xl[j])
            } else {
                0.0
            };
            self.zu[j] = if self.hu[j] {
                init(self.xu[j] - self.x[j])
            } else {
                0.0
            };
        }
        for k in 0..self.ma {
            self.vl[k] = if self.hdl[k] {
                init(self.s[k] - self.dl[k])
            } else {
                0.0
            };
            self.vu[k] = if self.hdu[k] {
                init(self.du[k] - self.s[k])
            } else {
                0.0
            };
        }
        self.y.fill(0.0);
        if let Some((lam, z_l, z_u)) = warm {
            let cap = set.warm_start_mult_init_max;
            let pm = set.warm_start_mult_bound_push;
            for (k, &i) in self.act.iter().enumerate() {
                let yk = lam[i].clamp(-cap, cap);
                self.y[k] = if yk.is_finite() { yk } else { 0.0 };
                if self.hdl[k] {
                    self.vl[k] = (-self.y[k]).max(pm);
                }
                if self.hdu[k] {
                    self.vu[k] = self.y[k].max(pm);
                }
            }
            for (jf, &j) in self.xf.iter().enumerate() {
                if self.hl[jf] {
                    let v = z_l[j].min(cap);
                    self.zl[jf] = if v.is_finite() { v.max(pm) } else { b };
                }
                if self.hu[jf] {
                    let v = z_u[j].min(cap);
                    self.zu[jf] = if v.is_finite() { v.max(pm) } else { b };
                }
            }
        } else if set.constr_mult_init_max > 0.0 && self.ma > 0 {
            self.least_squares_y(set.constr_mult_init_max, set);
        }
        Ok(())
    }

    /// `y = argmin ||grad f + J'y - z_l + z_u||^2 + ||-y_d - v_l + v_u||^2`, discarded
    /// (set to 0) when `||y||_inf > cap` or the system cannot be solved.
    pub fn least_squares_y(&mut self, cap: f64, set: &Settings) {
        self.assemble(false, false, 1.0, 0.0);
        self.stats.factorizations += 1;
        let t = Instant::now();
        let ok = matches!(self.kkt.factor(), FactorOutcome::Ok(_));
        self.stats.time_factorization += t.elapsed().as_secs_f64();
        self.y.fill(0.0);
        if !ok {
            return;
        }
        for j in 0..self.nf {
            self.rx[j] = -(self.grad[j] - self.zl[j] + self.zu[j]);
        }
        for k in 0..self.ma {
            self.rs[k] = if self.is_eq[k] {
                0.0
            } else {
                self.vl[k] - self.vu[k]
            };
            self.rg[k] = 0.0;
        }
        if self.solve_full(set, false) && inf_norm(&self.dy) <= cap {
            self.y.copy_from_slice(&self.dy);
        }
    }

    // ------------------------------------------------------------------ linear algebra

    /// Writes the KKT values: Hessian (if `use_hess`), `Sigma` (if `use_sigma`),
    /// `delta_w`, `delta_c`; also `dfac = D_s`.
    pub fn assemble(&mut self, use_hess: bool, use_sigma: bool, dw: f64, dc: f64) {
        let kkt = &mut self.kkt;
        kkt.values.fill(0.0);
        if use_hess {
            for (p, &slot) in kkt.hess_slot.iter().enumerate() {
                if slot != NONE {
                    kkt.values[slot] += self.hess_vals[p];
                }
            }
        }
        for (p, &slot) in kkt.jac_slot.iter().enumerate() {
            if slot != NONE {
                kkt.values[slot] += self.jac_vals[p];
            }
        }
        for j in 0..self.nf {
            let mut d = dw;
            if use_sigma {
                if self.hl[j] {
                    d += self.zl[j] / (self.x[j] - self.xl[j]);
                }
                if self.hu[j] {
                    d += self.zu[j] / (self.xu[j] - self.x[j]);
                }
            }
            kkt.values[kkt.diag_slot[j]] += d;
        }
        for k in 0..self.ma {
            let dk = if self.is_eq[k] {
                0.0
            } else {
                let mut sig = 0.0;
                if use_sigma {
                    if self.hdl[k] {
                        sig += self.vl[k] / (self.s[k] - self.dl[k]);
                    }
                    if self.hdu[k] {
                        sig += self.vu[k] / (self.du[k] - self.s[k]);
                    }
                }
                1.0 / (sig + dw)
            };
            self.dfac[k] = dk;
            kkt.values[kkt.diag_slot[self.nf + k]] -= dk + dc;
        }
    }

    /// `rhs <- [rx ; rg + D_s rs]`, the reduced right-hand side of the full system.
    fn reduced_rhs(&mut self) {
        let nf = self.nf;
        self.rhs[..nf].copy_from_slice(&self.rx);
        for k in 0..self.ma {
            self.rhs[nf + k] = self.rg[k]
                + if self.is_eq[k] {
                    0.0
                } else {
                    self.rs[k] * self.dfac[k]
                };
        }
    }

    /// `dx, ds, dy` from the reduced solution `sol` (or the SOC buffers).
    fn recover_full(&mut self, soc: bool) {
        let nf = self.nf;
        let (dx, ds, dy) = if soc {
            (&mut self.dx_c, &mut self.ds_c, &mut self.dy_c)
        } else {
            (&mut self.dx, &mut self.ds, &mut self.dy)
        };
        dx.copy_from_slice(&self.sol[..nf]);
        for k in 0..self.ma {
            dy[k] = self.sol[nf + k];
            ds[k] = if self.is_eq[k] {
                0.0
            } else {
                self.dfac[k] * (self.rs[k] + dy[k])
            };
        }
    }

    /// [`Ipm::solve_full`] of a probing direction: one solve, no residual check or
    /// refinement (IPOPT's `allow_inexact`). False when the factor is unusable or the
    /// solution is not finite.
    fn solve_full_inexact(&mut self) -> bool {
        self.reduced_rhs();
        let t = Instant::now();
        let ok = self.kkt.solve_unrefined(&self.rhs, &mut self.sol);
        self.stats.time_factorization += t.elapsed().as_secs_f64();
        if !ok || self.sol.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.recover_full(false);
        true
    }

    /// Solves the full (slack-including) system for right-hand sides `rx, rs, rg`
    /// into `dx, ds, dy` (or the SOC buffers). False when the solve is unusable.
    fn solve_full(&mut self, set: &Settings, soc: bool) -> bool {
        self.reduced_rhs();
        let t = Instant::now();
        let rel = self.kkt.solve_refined(
            &self.rhs,
            &mut self.sol,
            set.max_refinement_steps,
            REFINEMENT_TOL,
        );
        self.stats.time_factorization += t.elapsed().as_secs_f64();
        self.last_rel = rel;
        if !rel.is_finite() || rel > 1e-5 || self.sol.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.recover_full(soc);
        true
    }

    fn inertia_ok(&self, o: FactorOutcome) -> bool {
        matches!(o, FactorOutcome::Ok(i) if i.positive == self.nf && i.negative == self.ma)
    }

    /// Assembles the Newton matrix with `delta_w, delta_c` and factorises it.
    fn assemble_and_factor(&mut self, dw: f64, dc: f64) -> FactorOutcome {
        self.assemble(true, true, dw, dc);
        self.factor_timed()
    }

    fn factor_timed(&mut self) -> FactorOutcome {
        let t = Instant::now();
        let o = self.kkt.factor();
        self.stats.time_factorization += t.elapsed().as_secs_f64();
        self.stats.factorizations += 1;
        o
    }

    /// The first `delta_w > 0` tried for a matrix: `delta_w_init` without a
    /// `delta_w_last`, `max(delta_w_min, kappa_w^- delta_w_last)` otherwise.
    fn first_dw(&self) -> f64 {
        if self.dw_last == 0.0 {
            DW_INIT
        } else {
            (KAPPA_W_MINUS * self.dw_last).max(DW_MIN)
        }
    }

    /// Factorises the Newton matrix with IPOPT's inertia correction. False when even
    /// `delta_w = 1e40` fails.
    ///
    /// The sequence: `(delta_w, delta_c) = (0, 0)`; if singular (and `m > 0`),
    /// `delta_c = 1e-8 mu^0.25`; while singular or of wrong inertia, `delta_w` from
    /// [`Ipm::first_dw`] up by x100 (no `delta_w_last`) or x8. Like IPOPT's
    /// `PDPerturbationHandler`, two verdicts on the structure shorten it:
    /// * `hess_degenerate`: after `DEGEN_ITERS_MAX` matrices that were singular at
    ///   `delta_w = 0` (with `delta_c` too) and regular with `delta_w > 0`, later
    ///   matrices skip the attempts at `delta_w = 0` and start at `(first_dw, delta_c)`;
    /// * `jac_degenerate`: after `DEGEN_ITERS_MAX` matrices that were singular at
    ///   `(0, 0)` and right at `(0, delta_c)`, later matrices start at `(0, delta_c)`.
    ///
    /// A matrix that is regular at `delta_w = 0` (respectively `delta_c = 0`) proves the
    /// opposite. The verdicts belong to the structure (the KKT pattern and its pivot
    /// order), so they are kept across the solves of one workspace. (On the robot's
    /// robust OCP the rows of `Sigma_1 = B Lambda B'` meet an exact zero pivot at
    /// `delta_c = 0`: the Jacobian verdict saves one of the two factorisations per
    /// iteration.)
    fn factorize_with_correction(&mut self) -> bool {
        let skip_w = self.hess_degenerate == Degeneracy::Degenerate;
        let skip_c = self.ma > 0 && (skip_w || self.jac_degenerate == Degeneracy::Degenerate);
        let dc_trial = if self.ma > 0 {
            DC_BAR * self.mu.powf(KAPPA_C)
        } else {
            0.0
        };
        let (mut dw, mut dc) = (
            if skip_w { self.first_dw() } else { 0.0 },
            if skip_c { dc_trial } else { 0.0 },
        );
        let mut o = self.assemble_and_factor(dw, dc);
        if self.inertia_ok(o) {
            if !skip_w {
                self.hess_degenerate = Degeneracy::NotDegenerate;
            }
            if dc == 0.0 {
                self.jac_degenerate = Degeneracy::NotDegenerate;
            }
            if dw > 0.0 {
                self.dw_last = dw;
            }
            self.dw_cur = dw;
            self.dc_cur = dc;
            return true;
        }
        // whether every matrix at delta_w = 0 was singular
        let mut singular_at_zero = !skip_w && !matches!(o, FactorOutcome::Ok(_));
        // whether the matrix at (0, 0) was singular and the one at (0, delta_c) right
        let singular_at_zero_c = !skip_c && !matches!(o, FactorOutcome::Ok(_));
        let mut regular_with_c = false;
        loop {
            self.stats.inertia_corrections += 1;
            if !matches!(o, FactorOutcome::Ok(_)) && dc == 0.0 && self.ma > 0 {
                dc = dc_trial;
                o = self.assemble_and_factor(dw, dc);
                if dw == 0.0 && matches!(o, FactorOutcome::Ok(_)) {
                    singular_at_zero = false;
                }
                if self.inertia_ok(o) {
                    regular_with_c = dw == 0.0;
                    break;
                }
                continue;
            }
            dw = if dw == 0.0 {
                self.first_dw()
            } else if self.dw_last == 0.0 {
                dw * KAPPA_W_PLUS_BAR
            } else {
                dw * KAPPA_W_PLUS
            };
            if dw > DW_MAX {
                return false;
            }
            o = self.assemble_and_factor(dw, dc);
            if self.inertia_ok(o) {
                break;
            }
        }
        if !skip_w && self.hess_degenerate == Degeneracy::NotYetDetermined {
            if singular_at_zero {
                self.degen_iters += 1;
                if self.degen_iters >= DEGEN_ITERS_MAX {
                    self.hess_degenerate = Degeneracy::Degenerate;
                }
            } else {
                self.hess_degenerate = Degeneracy::NotDegenerate;
            }
        }
        if singular_at_zero_c
            && regular_with_c
            && self.jac_degenerate == Degeneracy::NotYetDetermined
        {
            self.jac_degen_iters += 1;
            if self.jac_degen_iters >= DEGEN_ITERS_MAX {
                self.jac_degenerate = Degeneracy::Degenerate;
            }
        }
        if dw > 0.0 {
            self.dw_last = dw;
        }
        self.dw_cur = dw;
        self.dc_cur = dc;
        true
    }

    /// Newton right-hand side for barrier `mu` (0: affine-scaling), then the direction
    /// including the bound multipliers.
    /// Needs `jty` fresh: every caller runs in an iteration after [`Ipm::errors`], which
    /// computes it, with `y` and the Jacobian unchanged since.
    ///
    /// `inexact` (the mu oracles' probing directions, IPOPT's `allow_inexact`): one solve
    /// with the current factor, without the residual check, refinement or
    /// refactorisation; the step's direction, taken afterwards, has them all.
    fn compute_direction(&mut self, mu: f64, set: &Settings, inexact: bool) -> bool {
        let kd = KAPPA_D * mu;
        for j in 0..self.nf {
            let mut r = self.grad[j] + self.jty[j];
            if self.hl[j] {
                r -= mu / (self.x[j] - self.xl[j]);
                if !self.hu[j] {
                    r += kd;
                }
            }
            if self.hu[j] {
                r += mu / (self.xu[j] - self.x[j]);
                if !self.hl[j] {
                    r -= kd;
                }
            }
            self.rx[j] = -r;
        }
        for k in 0..self.ma {
            self.rg[k] = -self.cres[k];
            self.rs[k] = 0.0;
            if self.is_eq[k] {
                continue;
            }
            let mut r = -self.y[k];
            if self.hdl[k] {
                r -= mu / (self.s[k] - self.dl[k]);
                if !self.hdu[k] {
                    r += kd;
                }
            }
            if self.hdu[k] {
                r += mu / (self.du[k] - self.s[k]);
                if !self.hdl[k] {
                    r -= kd;
                }
            }
            self.rs[k] = -r;
        }
        if inexact {
            if !self.solve_full_inexact() {
                return false;
            }
            self.bound_mult_steps(mu);
            return true;
        }
        // IPOPT's "pretend singular": a Newton system that refinement cannot solve to
        // PRETEND_SINGULAR_REL is refactorised with a larger delta_w
        let mut ok = self.solve_full(set, false);
        while !ok || self.last_rel > PRETEND_SINGULAR_REL {
            if !self.refactor_with_larger_dw() {
                break;
            }
            ok = self.solve_full(set, false);
        }
        if !ok {
            return false;
        }
        self.bound_mult_steps(mu);
        true
    }

    /// Refactorises the Newton matrix with the next larger `delta_w` (the rules of
    /// [`Ipm::factorize_with_correction`], same `delta_c`) until the inertia is right.
    /// False above `delta_w_max`.
    fn refactor_with_larger_dw(&mut self) -> bool {
        let mut dw = self.dw_cur;
        loop {
            dw = if dw == 0.0 {
                self.first_dw()
            } else if self.dw_last == 0.0 {
                dw * KAPPA_W_PLUS_BAR
            } else {
                dw * KAPPA_W_PLUS
            };
            if dw > DW_MAX {
                return false;
            }
            self.stats.inertia_corrections += 1;
            let o = self.assemble_and_factor(dw, self.dc_cur);
            if self.inertia_ok(o) {
                break;
            }
        }
        self.dw_last = dw;
        self.dw_cur = dw;
        true
    }

    fn bound_mult_steps(&mut self, mu: f64) {
        for j in 0..self.nf {
            self.dzl[j] = if self.hl[j] {
                let sl = self.x[j] - self.xl[j];
                mu / sl - self.zl[j] - self.zl[j] / sl * self.dx[j]
            } else {
                0.0
            };
            self.dzu[j] = if self.hu[j] {
                let su = self.xu[j] - self.x[j];
                mu / su - self.zu[j] + self.zu[j] / su * self.dx[j]
            } else {
                0.0
            };
        }
        for k in 0..self.ma {
            self.dvl[k] = if self.hdl[k] {
                let sl = self.s[k] - self.dl[k];
                mu / sl - self.vl[k] - self.vl[k] / sl * self.ds[k]
            } else {
                0.0
            };
            self.dvu[k] = if self.hdu[k] {
                let su = self.du[k] - self.s[k];
                mu / su - self.vu[k] + self.vu[k] / su * self.ds[k]
            } else {
                0.0
            };
        }
    }

    fn compute_jty(&mut self) {
        self.jty.fill(0.0);
        for p in 0..self.jac_vals.len() {
            let (k, j) = (self.jac_k[p], self.jac_j[p]);
            if k != NONE && j != NONE {
                self.jty[j] += self.jac_vals[p] * self.y[k];
            }
        }
    }

    // ------------------------------------------------------------------ measures

    /// (dual infeasibility, primal infeasibility, complementarity w.r.t. `mu_c`,
    /// s_d, s_c) at the current iterate; needs `jty` fresh.
    fn errors(&mut self, mu_c: f64) -> (f64, f64, f64, f64, f64) {
        self.compute_jty();
        let mut dual: f64 = 0.0;
        for j in 0..self.nf {
            dual = dual.max((self.grad[j] + self.jty[j] - self.zl[j] + self.zu[j]).abs());
        }
        for k in 0..self.ma {
            if !self.is_eq[k] {
                dual = dual.max((-self.y[k] - self.vl[k] + self.vu[k]).abs());
            }
        }
        let primal = inf_norm(&self.cres);
        let compl = self.complementarity(mu_c);
        let mut sum_z = 0.0;
        for j in 0..self.nf {
            sum_z += self.zl[j].abs() + self.zu[j].abs();
        }
        for k in 0..self.ma {
            sum_z += self.vl[k].abs() + self.vu[k].abs();
        }
        let sum_y: f64 = self.y.iter().map(|v| v.abs()).sum();
        let cnt = self.ma + self.n_bounds;
        let s_d = if cnt > 0 {
            S_MAX.max((sum_y + sum_z) / cnt as f64) / S_MAX
        } else {
            1.0
        };
        let s_c = if self.n_bounds > 0 {
            S_MAX.max(sum_z / self.n_bounds as f64) / S_MAX
        } else {
            1.0
        };
        (dual, primal, compl, s_d, s_c)
    }

    fn complementarity(&self, mu_c: f64) -> f64 {
        let mut c: f64 = 0.0;
        for j in 0..self.nf {
            if self.hl[j] {
                c = c.max(((self.x[j] - self.xl[j]) * self.zl[j] - mu_c).abs());
            }
            if self.hu[j] {
                c = c.max(((self.xu[j] - self.x[j]) * self.zu[j] - mu_c).abs());
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] {
                c = c.max(((self.s[k] - self.dl[k]) * self.vl[k] - mu_c).abs());
            }
            if self.hdu[k] {
                c = c.max(((self.du[k] - self.s[k]) * self.vu[k] - mu_c).abs());
            }
        }
        c
    }

    fn avg_compl(&self) -> f64 {
        if self.n_bounds == 0 {
            return 0.0;
        }
        let mut c = 0.0;
        for j in 0..self.nf {
            if self.hl[j] {
                c += (self.x[j] - self.xl[j]) * self.zl[j];
            }
            if self.hu[j] {
                c += (self.xu[j] - self.x[j]) * self.zu[j];
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] {
                c += (self.s[k] - self.dl[k]) * self.vl[k];
            }
            if self.hdu[k] {
                c += (self.du[k] - self.s[k]) * self.vu[k];
            }
        }
        c / self.n_bounds as f64
    }

    /// Unscaled violation of the original constraints, `max dist(g, [g_l, g_u])`.
    pub fn constr_viol(&self) -> f64 {
        let mut v: f64 = 0.0;
        for (k, &i) in self.act.iter().enumerate() {
            let g = self.g_full[i];
            if self.is_eq[k] {
                v = v.max((g - self.dl[k]).abs());
            } else {
                if self.hdl[k] {
                    v = v.max(self.dl[k] - g);
                }
                if self.hdu[k] {
                    v = v.max(g - self.du[k]);
                }
            }
        }
        v
    }

    /// Unscaled dual infeasibility at the current iterate.
    pub fn dual_inf(&mut self) -> f64 {
        self.errors(0.0).0
    }

    /// l1 infeasibility `theta` of a residual vector.
    fn theta_of(c: &[f64]) -> f64 {
        c.iter().map(|v| v.abs()).sum()
    }

    /// Current `theta`.
    pub fn theta(&self) -> f64 {
        Self::theta_of(&self.cres)
    }

    /// Barrier objective `phi_mu` at the given free-variable point and slacks.
    pub fn barrier(&self, f: f64, x: &[f64], s: &[f64], mu: f64) -> f64 {
        let mut phi = f;
        let kd = KAPPA_D * mu;
        for j in 0..self.nf {
            if self.hl[j] {
                let sl = x[j] - self.xl[j];
                phi -= mu * sl.ln();
                if !self.hu[j] {
                    phi += kd * sl;
                }
            }
            if self.hu[j] {
                let su = self.xu[j] - x[j];
                phi -= mu * su.ln();
                if !self.hl[j] {
                    phi += kd * su;
                }
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] {
                let sl = s[k] - self.dl[k];
                phi -= mu * sl.ln();
                if !self.hdu[k] {
                    phi += kd * sl;
                }
            }
            if self.hdu[k] {
                let su = self.du[k] - s[k];
                phi -= mu * su.ln();
                if !self.hdl[k] {
                    phi += kd * su;
                }
            }
        }
        if phi.is_nan() { f64::INFINITY } else { phi }
    }

    fn barrier_directional(&self, mu: f64, dx: &[f64], ds: &[f64]) -> f64 {
        let kd = KAPPA_D * mu;
        let mut d = 0.0;
        for j in 0..self.nf {
            let mut g = self.grad[j];
            if self.hl[j] {
                g -= mu / (self.x[j] - self.xl[j]);
                if !self.hu[j] {
                    g += kd;
                }
            }
            if self.hu[j] {
                g += mu / (self.xu[j] - self.x[j]);
                if !self.hl[j] {
                    g -= kd;
                }
            }
            d += g * dx[j];
        }
        for k in 0..self.ma {
            if self.is_eq[k] {
                continue;
            }
            let mut g = 0.0;
            if self.hdl[k] {
                g -= mu / (self.s[k] - self.dl[k]);
                if !self.hdu[k] {
                    g += kd;
                }
            }
            if self.hdu[k] {
                g += mu / (self.du[k] - self.s[k]);
                if !self.hdl[k] {
                    g -= kd;
                }
            }
            d += g * ds[k];
        }
        d
    }

    /// Largest `alpha <= 1` keeping the primal slacks above `(1 - tau)` times their value.
    fn ftb_primal(&self, tau: f64, dx: &[f64], ds: &[f64]) -> f64 {
        let mut a: f64 = 1.0;
        for j in 0..self.nf {
            if self.hl[j] && dx[j] < 0.0 {
                a = a.min(-tau * (self.x[j] - self.xl[j]) / dx[j]);
            }
            if self.hu[j] && dx[j] > 0.0 {
                a = a.min(tau * (self.xu[j] - self.x[j]) / dx[j]);
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] && ds[k] < 0.0 {
                a = a.min(-tau * (self.s[k] - self.dl[k]) / ds[k]);
            }
            if self.hdu[k] && ds[k] > 0.0 {
                a = a.min(tau * (self.du[k] - self.s[k]) / ds[k]);
            }
        }
        a
    }

    fn ftb_dual(&self, tau: f64) -> f64 {
        let mut a: f64 = 1.0;
        let upd = |a: &mut f64, z: f64, dz: f64| {
            if dz < 0.0 {
                *a = a.min(-tau * z / dz);
            }
        };
        for j in 0..self.nf {
            if self.hl[j] {
                upd(&mut a, self.zl[j], self.dzl[j]);
            }
            if self.hu[j] {
                upd(&mut a, self.zu[j], self.dzu[j]);
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] {
                upd(&mut a, self.vl[k], self.dvl[k]);
            }
            if self.hdu[k] {
                upd(&mut a, self.vu[k], self.dvu[k]);
            }
        }
        a
    }

    /// True when `(theta, phi)` is not dominated by a filter entry.
    pub fn filter_acceptable(&self, theta: f64, phi: f64) -> bool {
        self.filter.iter().all(|&(tf, pf)| theta < tf || phi < pf)
    }

    /// Adds the margin-shifted pair of `(theta, phi)` to the filter.
    pub fn augment_filter(&mut self, theta: f64, phi: f64) {
        let t = (1.0 - GAMMA_THETA) * theta;
        let p = phi - GAMMA_PHI * theta;
        self.filter.retain(|&(tf, pf)| !(tf >= t && pf >= p));
        if self.filter.len() == self.filter.capacity() {
            // keep the allocation-free promise: drop the entry with the largest theta
            if let Some(pos) = (0..self.filter.len())
                .max_by(|&a, &b| self.filter[a].0.total_cmp(&self.filter[b].0))
            {
                self.filter.swap_remove(pos);
            }
        }
        self.filter.push((t, p));
    }

    /// Augments the filter with the current point (before entering restoration).
    pub fn augment_filter_current(&mut self) {
        let th = self.theta();
        let phi = self.barrier(self.f, &self.x, &self.s, self.mu);
        self.augment_filter(th, phi);
    }

    /// Resets the per-solve algorithmic state for barrier `mu0`.
    pub fn reset_state(&mut self, mu0: f64, set: &Settings) {
        self.mu = mu0;
        self.tau_min = set.tau_min;
        self.tau = set.tau_min.max(1.0 - mu0);
        self.filter.clear();
        if self.filter.capacity() < set.max_iter + 16 {
            self.filter.reserve(set.max_iter + 16);
        }
        self.dw_last = 0.0;
        self.dw_cur = 0.0;
        self.dc_cur = 0.0;
        let th = self.theta();
        self.theta_max = 1e4 * th.max(1.0);
        self.theta_min = 1e-4 * th.max(1.0);
        self.acceptable_count = 0;
        self.free_mode = true;
        self.n_refs = 0;
        self.mu_max = MU_MAX_FACT * self.avg_compl().max(mu0);
        self.tiny_steps = 0;
        self.force_mu_decrease = false;
        self.last_alpha_pr = 0.0;
        self.last_alpha_du = 0.0;
        self.last_d_norm = 0.0;
        self.last_ls = 0;
        self.last_soc = false;
    }

    fn mu_floor(&self, set: &Settings) -> f64 {
        if set.mu_target > 0.0 {
            set.mu_target
        } else {
            set.tol.min(set.compl_inf_tol) / (set.kappa_epsilon + 1.0)
        }
    }

    fn set_mu(&mut self, mu: f64) {
        if mu != self.mu {
            self.mu = mu;
            self.filter.clear();
        }
        self.tau = self.tau_min.max(1.0 - self.mu);
    }

    /// Monotone (Fiacco-McCormick) update at the current point.
    fn monotone_update(&mut self, set: &Settings, dual: f64, primal: f64, s_d: f64, s_c: f64) {
        let floor = self.mu_floor(set);
        let mut mu = self.mu;
        let mut forced = self.force_mu_decrease;
        self.force_mu_decrease = false;
        loop {
            let e_mu = (dual / s_d).max(primal).max(self.complementarity(mu) / s_c);
            if !(forced || e_mu <= set.kappa_epsilon * mu) || mu <= floor {
                break;
            }
            forced = false;
            let new = (set.kappa_mu * mu).min(mu.powf(set.theta_mu)).max(floor);
            if new >= mu {
                break;
            }
            mu = new;
        }
        self.set_mu(mu);
    }

    /// IPOPT's adaptive update: KKT-error globalisation, Mehrotra probing in free mode.
    fn adaptive_update(
        &mut self,
        set: &Settings,
        dual: f64,
        primal: f64,
        s_d: f64,
        s_c: f64,
    ) -> bool {
        let kkt_err = dual.max(primal).max(self.complementarity(0.0));
        let progress = self.n_refs < ADAPT_NUM_REFS
            || self.refs[..self.n_refs]
                .iter()
                .any(|&r| kkt_err <= ADAPT_RED_FACT * r);
        if self.free_mode {
            if progress {
                self.remember_ref(kkt_err);
            } else {
                self.free_mode = false;
                let mu = (ADAPT_MONO_INIT_FACTOR * self.avg_compl())
                    .max(self.mu_floor(set))
                    .min(self.mu_max);
                self.filter.clear();
                self.set_mu(mu);
                return true;
            }
        } else if progress && self.n_refs > 0 {
            self.free_mode = true;
            self.remember_ref(kkt_err);
        } else {
            self.monotone_update(set, dual, primal, s_d, s_c);
            return true;
        }
        // free mode: the oracle
        let avg = self.avg_compl();
        if avg <= 0.0 {
            self.monotone_update(set, dual, primal, s_d, s_c);
            return true;
        }
        let floor = if set.mu_target > 0.0 {
            set.mu_target
        } else {
            1e-11f64.min(0.5 * set.tol.min(set.compl_inf_tol))
        };
        let sigma = match set.adaptive_mu_oracle {
            AdaptiveMuOracle::Probing => match self.probing_sigma(set, avg) {
                Some(v) => v,
                None => return false,
            },
            AdaptiveMuOracle::QualityFunction => match self.quality_function_sigma(set, avg, floor)
            {
                Some(v) => v,
                None => return false,
            },
        };
        let mu = (sigma * avg).max(floor).min(self.mu_max);
        self.filter.clear();
        self.set_mu(mu);
        true
    }

    /// Mehrotra's probing: `sigma = (mu_aff / avg)^3` from the affine-scaling step.
    fn probing_sigma(&mut self, set: &Settings, avg: f64) -> Option<f64> {
        if !self.compute_direction(0.0, set, true) {
            return None;
        }
        let ap = self.ftb_primal(1.0, &self.dx, &self.ds);
        let ad = self.ftb_dual(1.0);
        let mut c = 0.0;
        for j in 0..self.nf {
            if self.hl[j] {
                c += (self.x[j] + ap * self.dx[j] - self.xl[j]) * (self.zl[j] + ad * self.dzl[j]);
            }
            if self.hu[j] {
                c += (self.xu[j] - self.x[j] - ap * self.dx[j]) * (self.zu[j] + ad * self.dzu[j]);
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] {
                c += (self.s[k] + ap * self.ds[k] - self.dl[k]) * (self.vl[k] + ad * self.dvl[k]);
            }
            if self.hdu[k] {
                c += (self.du[k] - self.s[k] - ap * self.ds[k]) * (self.vu[k] + ad * self.dvu[k]);
            }
        }
        let mu_aff = (c / self.n_bounds as f64).max(0.0);
        Some((mu_aff / avg).powi(3).min(SIGMA_MAX))
    }

    /// Copies the current direction into an oracle buffer.
    fn store_direction(&mut self, cen: bool) {
        let (nf, ma) = (self.nf, self.ma);
        let buf = if cen {
            &mut self.qf_cen
        } else {
            &mut self.qf_aff
        };
        buf[..nf].copy_from_slice(&self.dx);
        buf[nf..2 * nf].copy_from_slice(&self.dzl);
        buf[2 * nf..3 * nf].copy_from_slice(&self.dzu);
        let o = 3 * nf;
        buf[o..o + ma].copy_from_slice(&self.ds);
        buf[o + ma..o + 2 * ma].copy_from_slice(&self.dvl);
        buf[o + 2 * ma..o + 3 * ma].copy_from_slice(&self.dvu);
    }

    /// IPOPT's quality function (`IpQualityFunctionMuOracle.cpp`, 2-norm-squared, no
    /// centrality or balancing term) of the step `aff + sigma cen`:
    ///
    /// ```text
    /// q(sigma) = (1 - alpha_du)^2 ||grad L||^2 / n_d + (1 - alpha_pr)^2 ||c||^2 / n_p
    ///            + ||(slack + alpha_pr dslack) (z + alpha_du dz)||^2 / n_c
    /// ```
    ///
    /// with the fraction-to-the-boundary step lengths of that step. `lag2` and `c2` are
    /// the squared norms of the current dual and primal residuals.
    fn quality(&mut self, sigma: f64, lag2: f64, c2: f64) -> f64 {
        let (nf, ma) = (self.nf, self.ma);
        let o = 3 * nf;
        {
            let (a, c) = (&self.qf_aff, &self.qf_cen);
            for j in 0..nf {
                self.dx[j] = a[j] + sigma * c[j];
                self.dzl[j] = a[nf + j] + sigma * c[nf + j];
                self.dzu[j] = a[2 * nf + j] + sigma * c[2 * nf + j];
            }
            for k in 0..ma {
                self.ds[k] = a[o + k] + sigma * c[o + k];
                self.dvl[k] = a[o + ma + k] + sigma * c[o + ma + k];
                self.dvu[k] = a[o + 2 * ma + k] + sigma * c[o + 2 * ma + k];
            }
        }
        let ap = self.ftb_primal(self.tau, &self.dx, &self.ds);
        let ad = self.ftb_dual(self.tau);
        let mut compl = 0.0;
        let mut sq = |v: f64| compl += v * v;
        for j in 0..nf {
            if self.hl[j] {
                sq((self.x[j] + ap * self.dx[j] - self.xl[j]) * (self.zl[j] + ad * self.dzl[j]));
            }
            if self.hu[j] {
                sq((self.xu[j] - self.x[j] - ap * self.dx[j]) * (self.zu[j] + ad * self.dzu[j]));
            }
        }
        for k in 0..ma {
            if self.hdl[k] {
                sq((self.s[k] + ap * self.ds[k] - self.dl[k]) * (self.vl[k] + ad * self.dvl[k]));
            }
            if self.hdu[k] {
                sq((self.du[k] - self.s[k] - ap * self.ds[k]) * (self.vu[k] + ad * self.dvu[k]));
            }
        }
        let n_ineq = self.is_eq.iter().filter(|e| !**e).count();
        let n_d = (nf + n_ineq).max(1) as f64;
        let n_p = ma.max(1) as f64;
        let n_c = self.n_bounds.max(1) as f64;
        (1.0 - ad).powi(2) * lag2 / n_d + (1.0 - ap).powi(2) * c2 / n_p + compl / n_c
    }

    /// The quality-function oracle: two solves with one factorisation (affine-scaling
    /// step for `mu = 0` and the step for `mu = avg`, whose difference is the centring
    /// step), then IPOPT's search: the slope at `sigma = 1` decides between
    /// `[1, sigma_max]` and `[sigma_min, 1)`, golden-section search with at most
    /// 8 section steps and relative tolerance 1e-2, and the best sigma evaluated wins.
    fn quality_function_sigma(&mut self, set: &Settings, avg: f64, floor: f64) -> Option<f64> {
        const SIGMA_MIN: f64 = 1e-6;
        const SECTION_TOL: f64 = 1e-2;
        const MAX_SECTION_STEPS: usize = 8;
        if !self.compute_direction(0.0, set, true) {
            return None;
        }
        self.store_direction(false);
        if !self.compute_direction(avg, set, true) {
            return None;
        }
        self.store_direction(true);
        for (c, a) in self.qf_cen.iter_mut().zip(&self.qf_aff) {
            *c -= a;
        }
        // squared norms of the current residuals (jty is fresh from `errors`)
        let mut lag2 = 0.0;
        for j in 0..self.nf {
            let r = self.grad[j] + self.jty[j] - self.zl[j] + self.zu[j];
            lag2 += r * r;
        }
        for k in 0..self.ma {
            if !self.is_eq[k] {
                let r = -self.y[k] - self.vl[k] + self.vu[k];
                lag2 += r * r;
            }
        }
        let c2: f64 = self.cres.iter().map(|v| v * v).sum();
        let q1 = self.quality(1.0, lag2, c2);
        let s1m = 1.0 - SECTION_TOL.max(1e-4);
        let q1m = self.quality(s1m, lag2, c2);
        let (lo, hi) = if q1m > q1 {
            (1.0, SIGMA_MAX.min(self.mu_max / avg))
        } else {
            let lo = SIGMA_MIN.max(floor / avg);
            (lo, lo.max(s1m).min(self.mu_max / avg))
        };
        if lo >= hi {
            return Some(lo.min(hi).max(0.0));
        }
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut a, mut b) = (lo, hi);
        let mut m1 = b - g * (b - a);
        let mut m2 = a + g * (b - a);
        let mut q_m1 = self.quality(m1, lag2, c2);
        let mut q_m2 = self.quality(m2, lag2, c2);
        let mut steps = 0;
        while (b - a) >= SECTION_TOL * b && steps < MAX_SECTION_STEPS {
            steps += 1;
            if q_m1 <= q_m2 {
                b = m2;
                m2 = m1;
                q_m2 = q_m1;
                m1 = b - g * (b - a);
                q_m1 = self.quality(m1, lag2, c2);
            } else {
                a = m1;
                m1 = m2;
                q_m1 = q_m2;
                m2 = a + g * (b - a);
                q_m2 = self.quality(m2, lag2, c2);
            }
        }
        let mut best = (m1, q_m1);
        if q_m2 < best.1 {
            best = (m2, q_m2);
        }
        for cand in [a, b] {
            let q = self.quality(cand, lag2, c2);
            if q < best.1 {
                best = (cand, q);
            }
        }
        Some(best.0)
    }

    fn remember_ref(&mut self, v: f64) {
        if self.n_refs < ADAPT_NUM_REFS {
            self.refs[self.n_refs] = v;
            self.n_refs += 1;
        } else {
            self.refs.rotate_left(1);
            self.refs[ADAPT_NUM_REFS - 1] = v;
        }
    }

    // ------------------------------------------------------------------ line search

    fn set_trial(&mut self, alpha: f64, soc: bool) {
        let (dx, ds) = if soc {
            (&self.dx_c, &self.ds_c)
        } else {
            (&self.dx, &self.ds)
        };
        for j in 0..self.nf {
            self.x_t[j] = self.x[j] + alpha * dx[j];
        }
        for k in 0..self.ma {
            self.s_t[k] = self.s[k] + alpha * ds[k];
        }
    }

    /// Evaluates `f, g` at the trial point; returns `(theta, phi)` or `None`.
    fn eval_trial(&mut self, prob: &mut dyn Nlp) -> Option<(f64, f64)> {
        if !self.eval_f(prob, true) || !self.eval_g(prob, true) {
            return None;
        }
        let th = Self::theta_of(&self.cres_t);
        let phi = self.barrier(self.f_t, &self.x_t, &self.s_t, self.mu);
        if th.is_finite() && phi.is_finite() {
            Some((th, phi))
        } else {
            None
        }
    }

    /// Acceptance test of Waechter-Biegler; returns (accepted, f-type step).
    fn acceptable(
        &self,
        alpha: f64,
        theta: f64,
        phi: f64,
        gpd: f64,
        th_t: f64,
        phi_t: f64,
    ) -> (bool, bool) {
        if th_t > self.theta_max {
            return (false, false);
        }
        if phi_t > phi + 10f64.powf(OBJ_MAX_INC) * phi.abs().max(1.0) {
            return (false, false);
        }
        let switching = gpd < 0.0 && alpha * (-gpd).powf(S_PHI) > DELTA_SW * theta.powf(S_THETA);
        let ftype = switching && theta <= self.theta_min;
        let ok = if ftype {
            phi_t <= phi + ETA_PHI * alpha * gpd + 10.0 * f64::EPSILON * phi.abs()
        } else {
            th_t <= (1.0 - GAMMA_THETA) * theta || phi_t <= phi - GAMMA_PHI * theta
        };
        (ok && self.filter_acceptable(th_t, phi_t), ftype)
    }

    /// Filter line search; on success the iterate is updated. Returns false when
    /// `alpha < alpha_min` (restoration needed).
    fn line_search(&mut self, prob: &mut dyn Nlp, set: &Settings) -> bool {
        let theta = self.theta();
        let phi = self.barrier(self.f, &self.x, &self.s, self.mu);
        let gpd = self.barrier_directional(self.mu, &self.dx, &self.ds);
        let alpha_max = self.ftb_primal(self.tau, &self.dx, &self.ds);
        let mut alpha_du = self.ftb_dual(self.tau);
        let alpha_min = if gpd < 0.0 {
            let mut a = GAMMA_THETA.min(GAMMA_PHI * theta / (-gpd));
            if theta <= self.theta_min {
                a = a.min(DELTA_SW * theta.powf(S_THETA) / (-gpd).powf(S_PHI));
            }
            GAMMA_ALPHA * a
        } else {
            GAMMA_ALPHA * GAMMA_THETA
        };
        // tiny step: accept the full step without the filter
        let mut rel = 0.0f64;
        for j in 0..self.nf {
            rel = rel.max(self.dx[j].abs() / (1.0 + self.x[j].abs()));
        }
        for k in 0..self.ma {
            rel = rel.max(self.ds[k].abs() / (1.0 + self.s[k].abs()));
        }
        let tiny = rel < 10.0 * f64::EPSILON && theta <= 1e-8_f64.max(set.constr_viol_tol * 1e-2);
        let mut alpha = alpha_max;
        let mut trials = 0usize;
        let mut used_soc = false;
        let mut ftype_step = false;
        let mut accepted = false;
        if tiny {
            self.set_trial(alpha, false);
            if self.eval_trial(prob).is_some() {
                accepted = true;
                ftype_step = true;
                self.tiny_steps += 1;
                self.force_mu_decrease = true;
            }
        } else {
            self.tiny_steps = 0;
        }
        while !accepted {
            self.set_trial(alpha, false);
            let tr = self.eval_trial(prob);
            if let Some((th_t, phi_t)) = tr {
                let (ok, ft) = self.acceptable(alpha, theta, phi, gpd, th_t, phi_t);
                if ok {
                    ftype_step = ft;
                    break;
                }
                if trials == 0 && th_t >= theta && set.max_soc > 0 && self.ma > 0 {
                    // second-order corrections
                    for k in 0..self.ma {
                        self.c_soc[k] = alpha * self.cres[k] + self.cres_t[k];
                    }
                    let mut theta_old = theta;
                    for _ in 0..set.max_soc {
                        for k in 0..self.ma {
                            self.rg[k] = -self.c_soc[k];
                        }
                        if !self.solve_full(set, true) {
                            break;
                        }
                        let a_soc = self.ftb_primal(self.tau, &self.dx_c, &self.ds_c);
                        self.set_trial(a_soc, true);
                        let Some((th_s, phi_s)) = self.eval_trial(prob) else {
                            break;
                        };
                        let (ok, ft) = self.acceptable(a_soc, theta, phi, gpd, th_s, phi_s);
                        if ok {
                            accepted = true;
                            ftype_step = ft;
                            used_soc = true;
                            alpha = a_soc;
                            break;
                        }
                        if th_s > KAPPA_SOC * theta_old {
                            break;
                        }
                        theta_old = th_s;
                        for k in 0..self.ma {
                            self.c_soc[k] = a_soc * self.c_soc[k] + self.cres_t[k];
                        }
                    }
                    // restore the constraint rhs of the main direction
                    for k in 0..self.ma {
                        self.rg[k] = -self.cres[k];
                    }
                    if accepted {
                        break;
                    }
                }
            }
            trials += 1;
            alpha *= 0.5;
            if alpha < alpha_min {
                return false;
            }
        }
        if used_soc {
            self.dx.copy_from_slice(&self.dx_c);
            self.ds.copy_from_slice(&self.ds_c);
            self.dy.copy_from_slice(&self.dy_c);
            self.bound_mult_steps(self.mu);
            alpha_du = self.ftb_dual(self.tau);
        }
        if !ftype_step {
            self.augment_filter(theta, phi);
        }
        // accept
        self.last_d_norm = inf_norm(&self.dx).max(inf_norm(&self.ds)) * 1.0;
        std::mem::swap(&mut self.x, &mut self.x_t);
        std::mem::swap(&mut self.s, &mut self.s_t);
        std::mem::swap(&mut self.g_full, &mut self.g_t);
        std::mem::swap(&mut self.cres, &mut self.cres_t);
        self.f = self.f_t;
        for k in 0..self.ma {
            self.y[k] += alpha * self.dy[k];
        }
        let ks = set.kappa_sigma;
        let mu = self.mu;
        let safeguard = |z: f64, sl: f64| z.min(ks * mu / sl).max(mu / (ks * sl));
        for j in 0..self.nf {
            if self.hl[j] {
                let z = self.zl[j] + alpha_du * self.dzl[j];
                self.zl[j] = safeguard(z, self.x[j] - self.xl[j]);
            }
            if self.hu[j] {
                let z = self.zu[j] + alpha_du * self.dzu[j];
                self.zu[j] = safeguard(z, self.xu[j] - self.x[j]);
            }
        }
        for k in 0..self.ma {
            if self.hdl[k] {
                let v = self.vl[k] + alpha_du * self.dvl[k];
                self.vl[k] = safeguard(v, self.s[k] - self.dl[k]);
            }
            if self.hdu[k] {
                let v = self.vu[k] + alpha_du * self.dvu[k];
                self.vu[k] = safeguard(v, self.du[k] - self.s[k]);
            }
        }
        self.last_alpha_pr = alpha;
        self.last_alpha_du = alpha_du;
        self.last_ls = trials;
        self.last_soc = used_soc;
        true
    }

    // ------------------------------------------------------------------ main loop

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
            match set.mu_strategy {
                MuStrategy::Monotone => self.monotone_update(set, dual, primal, s_d, s_c),
                MuStrategy::Adaptive => {
                    if self.is_resto {
                        self.monotone_update(set, dual, primal, s_d, s_c);
                    } else if !self.adaptive_update(set, dual, primal, s_d, s_c) {
                        return RunEnd::NeedRestoration;
                    }
                }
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

    /// Restoration success test (IPOPT's `RestoConvergenceCheck`): the original
    /// problem's point (the first `nf` free variables and the slacks of this restoration
    /// iterate) reduces the max-norm infeasibility to
    /// `max(kappa_resto inf_pr(x_R), min(tol, constr_viol_tol))` and its `(theta, phi)`
    /// is acceptable to the original filter.
    fn resto_point_acceptable(&self, rc: &RestoCheck<'_>, set: &Settings) -> bool {
        let outer = rc.outer;
        let f = rc.f_orig.get();
        if !f.is_finite() {
            return false;
        }
        // original residual: inner residual + p - n
        let nfo = outer.nf;
        let mut theta = 0.0;
        let mut inf_pr: f64 = 0.0;
        for k in 0..outer.ma {
            let p = self.x[nfo + k];
            let nn = self.x[nfo + outer.ma + k];
            let r = (self.cres[k] + p - nn).abs();
            theta += r;
            inf_pr = inf_pr.max(r);
        }
        let inf_pr_max = (set.required_infeasibility_reduction * rc.inf_pr_start)
            .max(set.tol.min(set.constr_viol_tol));
        if inf_pr.is_nan() || inf_pr > inf_pr_max {
            return false;
        }
        let phi = outer.barrier(f, &self.x[..nfo], &self.s, outer.mu);
        phi.is_finite() && theta <= outer.theta_max && outer.filter_acceptable(theta, phi)
    }

    /// Takes the primal point `(x, s)` found by the restoration phase and updates the
    /// bound multipliers as IPOPT does: the whole primal change is treated as one
    /// primal-dual Newton step, `dz = (mu - z * slack_new) / slack_old`, applied with the
    /// fraction-to-the-boundary step; if the largest multiplier then exceeds
    /// `bound_mult_reset_threshold` all of them are reset to 1.
    pub fn accept_restored_point(&mut self, x: &[f64], s: &[f64], set: &Settings) {
        let mu = self.mu;
        let step = |z: f64, old: f64, new: f64| (mu - z * new) / old;
        for j in 0..self.nf {
            self.dzl[j] = if self.hl[j] {
                step(self.zl[j], self.x[j] - self.xl[j], x[j] - self.xl[j])
            } else {
                0.0
            };
            self.dzu[j] = if self.hu[j] {
                step(self.zu[j], self.xu[j] - self.x[j], self.xu[j] - x[j])
            } else {
                0.0
            };
        }
        for k in 0..self.ma {
            self.dvl[k] = if self.hdl[k] {
                step(self.vl[k], self.s[k] - self.dl[k], s[k] - self.dl[k])
            } else {
                0.0
            };
            self.dvu[k] = if self.hdu[k] {
                step(self.vu[k], self.du[k] - self.s[k], self.du[k] - s[k])
            } else {
                0.0
            };
        }
        let alpha = self.ftb_dual(self.tau);
        let mut zmax: f64 = 0.0;
        for j in 0..self.nf {
            self.zl[j] += alpha * self.dzl[j];
            self.zu[j] += alpha * self.dzu[j];
            zmax = zmax.max(self.zl[j]).max(self.zu[j]);
        }
        for k in 0..self.ma {
            self.vl[k] += alpha * self.dvl[k];
            self.vu[k] += alpha * self.dvu[k];
            zmax = zmax.max(self.vl[k]).max(self.vu[k]);
        }
        if zmax > set.bound_mult_reset_threshold || zmax.is_nan() {
            for j in 0..self.nf {
                self.zl[j] = if self.hl[j] { 1.0 } else { 0.0 };
                self.zu[j] = if self.hu[j] { 1.0 } else { 0.0 };
            }
            for k in 0..self.ma {
                self.vl[k] = if self.hdl[k] { 1.0 } else { 0.0 };
                self.vu[k] = if self.hdu[k] { 1.0 } else { 0.0 };
            }
        }
        self.x.copy_from_slice(x);
        self.s.copy_from_slice(s);
    }

    /// Moves the primal iterate to `(x, s)` and evaluates the problem there; when that
    /// evaluation fails the previous iterate is restored (and re-evaluated) and the
    /// result is false.
    pub fn move_to_point(&mut self, x: &[f64], s: &[f64], prob: &mut dyn Nlp) -> bool {
        std::mem::swap(&mut self.x, &mut self.x_t);
        std::mem::swap(&mut self.s, &mut self.s_t);
        self.x.copy_from_slice(x);
        self.s.copy_from_slice(s);
        if self.evaluate_current(prob) {
            return true;
        }
        std::mem::swap(&mut self.x, &mut self.x_t);
        std::mem::swap(&mut self.s, &mut self.s_t);
        let _ = self.evaluate_current(prob);
        false
    }

    /// Sets `delta_w` state after restoration (IPOPT keeps its last value).
    pub fn after_restoration(&mut self) {
        self.tiny_steps = 0;
        self.acceptable_count = 0;
        self.n_refs = 0;
        self.last_alpha_du = 0.0;
        self.last_alpha_pr = 0.0;
    }
}

/// The structural-degeneracy verdict's memory across solves ([`super::SolverMemory`]).
impl Ipm {
    /// The verdict on the Hessian block and the count of matrices singular at
    /// `delta_w = 0` while it is undetermined.
    pub(crate) fn degeneracy_memory(&self) -> (super::HessianDegeneracy, usize) {
        (verdict_out(self.hess_degenerate), self.degen_iters)
    }

    /// The verdict on the constraint block (`jac_degenerate`) and its count.
    pub(crate) fn jacobian_degeneracy_memory(&self) -> (super::HessianDegeneracy, usize) {
        (verdict_out(self.jac_degenerate), self.jac_degen_iters)
    }

    /// Replaces the constraint block's verdict and count.
    pub(crate) fn restore_jacobian_degeneracy_memory(
        &mut self,
        verdict: super::HessianDegeneracy,
        singular_matrices: usize,
    ) {
        self.jac_degenerate = verdict_in(verdict);
        self.jac_degen_iters = singular_matrices;
    }

    /// Replaces the verdict and the count.
    pub(crate) fn restore_degeneracy_memory(
        &mut self,
        verdict: super::HessianDegeneracy,
        singular_matrices: usize,
    ) {
        self.hess_degenerate = verdict_in(verdict);
        self.degen_iters = singular_matrices;
    }
}

fn verdict_out(d: Degeneracy) -> super::HessianDegeneracy {
    match d {
        Degeneracy::NotYetDetermined => super::HessianDegeneracy::NotYetDetermined,
        Degeneracy::NotDegenerate => super::HessianDegeneracy::NotDegenerate,
        Degeneracy::Degenerate => super::HessianDegeneracy::Degenerate,
    }
}

fn verdict_in(d: super::HessianDegeneracy) -> Degeneracy {
    match d {
        super::HessianDegeneracy::NotYetDetermined => Degeneracy::NotYetDetermined,
        super::HessianDegeneracy::NotDegenerate => Degeneracy::NotDegenerate,
        super::HessianDegeneracy::Degenerate => Degeneracy::Degenerate,
    }
}
