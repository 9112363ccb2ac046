//! The iterate and its evaluation: the problem's functions and derivatives at `x` (on the
//! free variables and active rows), the starting point (the bounds push of IPOPT's
//! `bound_push` / `bound_frac`, least-squares equality multipliers capped by
//! `constr_mult_init_max`), and the optimality errors of the perturbed KKT conditions:
//!
//! ```text
//!     E_mu = max( ||grad L||_inf / s_d,  ||c(x), d(x) - s||_inf,  ||X Z e - mu e||_inf / s_c )
//! ```
//!
//! with IPOPT's scalings `s_d = max(s_max, (||y||_1 + ||z||_1) / (m + n)) / s_max` and
//! `s_c = max(s_max, ||z||_1 / n) / s_max` (Waechter and Biegler 2006, eq. 5).

use super::*;

/// IPOPT's `s_max` (Waechter and Biegler 2006, eq. 5): multipliers above this average
/// size scale the dual infeasibility and the complementarity down.
const S_MAX: f64 = 100.0;
/// IPOPT's `mu_max_fact`: the adaptive barrier parameter is at most this times the
/// average complementarity of the starting point.
const MU_MAX_FACT: f64 = 1e3;
/// IPOPT's `theta_max_fact` (Waechter and Biegler 2006): the filter's
/// upper limit on the constraint violation is this times `max(1, theta_0)`.
const THETA_MAX_FACT: f64 = 1e4;
/// IPOPT's `theta_min_fact`: below this times `max(1, theta_0)` the switching condition
/// may accept an f-type step.
const THETA_MIN_FACT: f64 = 1e-4;
/// IPOPT's `mu_max` default, the adaptive update's cap until the starting point sets it
/// to `MU_MAX_FACT` times the average complementarity.
pub(super) const MU_MAX_DEFAULT: f64 = 1e5;

impl Ipm {
    /// Writes the current (or trial) free variables into `x_full`.
    pub fn load_full(&mut self, trial: bool) {
        let src = if trial { &self.x_t } else { &self.x };
        for (jf, &j) in self.xf.iter().enumerate() {
            self.x_full[j] = src[jf];
        }
    }

    pub(super) fn eval_f(&mut self, prob: &mut dyn Nlp, trial: bool) -> bool {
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

    pub(super) fn eval_g(&mut self, prob: &mut dyn Nlp, trial: bool) -> bool {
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
                g[i] - self.sb.lower[k]
            } else {
                g[i] - s[k]
            };
        }
        true
    }

    pub(super) fn eval_derivs(&mut self, prob: &mut dyn Nlp) -> bool {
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

    pub(super) fn eval_hess(&mut self, prob: &mut dyn Nlp, obj_factor: f64) -> bool {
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
                self.g_full[i] - self.sb.lower[k]
            } else {
                self.g_full[i] - self.s[k]
            };
        }
    }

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
            self.x[j] = self.xb.push_inside(j, self.x[j], push, frac);
        }
        if !(self.eval_f(prob, false) && self.eval_g(prob, false) && self.eval_derivs(prob)) {
            return Err(Status::InvalidNumber);
        }
        for (k, &i) in self.act.iter().enumerate() {
            self.s[k] = if self.is_eq[k] {
                0.0
            } else {
                self.sb.push_inside(k, self.g_full[i], push, frac)
            };
        }
        self.refresh_cres();
        let b = set.bound_mult_init_val;
        // IPOPT's bound_mult_init_method: `constant` (z = bound_mult_init_val) or
        // `mu-based` (z = mu_init / slack)
        let mu_based = set.bound_mult_init_method == BoundMultInitMethod::MuBased;
        let init = |slack: f64| if mu_based { set.mu_init / slack } else { b };
        self.xb
            .init_multipliers(&self.x, &mut self.zl, &mut self.zu, init);
        self.sb
            .init_multipliers(&self.s, &mut self.vl, &mut self.vu, init);
        self.y.fill(0.0);
        if let Some((lam, z_l, z_u)) = warm {
            let cap = set.warm_start_mult_init_max;
            let pm = set.warm_start_mult_bound_push;
            for (k, &i) in self.act.iter().enumerate() {
                let yk = lam[i].clamp(-cap, cap);
                self.y[k] = if yk.is_finite() { yk } else { 0.0 };
                if self.sb.has_lower[k] {
                    self.vl[k] = (-self.y[k]).max(pm);
                }
                if self.sb.has_upper[k] {
                    self.vu[k] = self.y[k].max(pm);
                }
            }
            for (jf, &j) in self.xf.iter().enumerate() {
                if self.xb.has_lower[jf] {
                    let v = z_l[j].min(cap);
                    self.zl[jf] = if v.is_finite() { v.max(pm) } else { b };
                }
                if self.xb.has_upper[jf] {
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

    pub(super) fn compute_jty(&mut self) {
        self.jty.fill(0.0);
        for p in 0..self.jac_vals.len() {
            let (k, j) = (self.jac_k[p], self.jac_j[p]);
            if k != NONE && j != NONE {
                self.jty[j] += self.jac_vals[p] * self.y[k];
            }
        }
    }

    /// (dual infeasibility, primal infeasibility, complementarity w.r.t. `mu_c`,
    /// s_d, s_c) at the current iterate; needs `jty` fresh.
    pub(super) fn errors(&mut self, mu_c: f64) -> (f64, f64, f64, f64, f64) {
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

    /// Calls `each` with the complementarity product `gap * z` of every finite bound at
    /// the current iterate, variables first.
    pub(super) fn bound_products(&self, mut each: impl FnMut(f64)) {
        self.xb.products(&self.x, &self.zl, &self.zu, &mut each);
        self.sb.products(&self.s, &self.vl, &self.vu, &mut each);
    }

    pub(super) fn complementarity(&self, mu_c: f64) -> f64 {
        let mut c: f64 = 0.0;
        self.bound_products(|p| c = c.max((p - mu_c).abs()));
        c
    }

    pub(super) fn avg_compl(&self) -> f64 {
        if self.n_bounds == 0 {
            return 0.0;
        }
        let mut c = 0.0;
        self.bound_products(|p| c += p);
        c / self.n_bounds as f64
    }

    /// Unscaled violation of the original constraints, `max dist(g, [g_l, g_u])`.
    pub fn constr_viol(&self) -> f64 {
        let mut v: f64 = 0.0;
        for (k, &i) in self.act.iter().enumerate() {
            let g = self.g_full[i];
            if self.is_eq[k] {
                v = v.max((g - self.sb.lower[k]).abs());
            } else {
                if self.sb.has_lower[k] {
                    v = v.max(self.sb.lower[k] - g);
                }
                if self.sb.has_upper[k] {
                    v = v.max(g - self.sb.upper[k]);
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
    pub(super) fn theta_of(c: &[f64]) -> f64 {
        c.iter().map(|v| v.abs()).sum()
    }

    /// Current `theta`.
    pub fn theta(&self) -> f64 {
        Self::theta_of(&self.cres)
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
        self.theta_max = THETA_MAX_FACT * th.max(1.0);
        self.theta_min = THETA_MIN_FACT * th.max(1.0);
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
}
