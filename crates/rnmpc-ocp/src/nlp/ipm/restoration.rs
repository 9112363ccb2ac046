//! What the restoration phase ([`super::super::resto`]) needs of the outer iterate: the
//! test of a restored point (IPOPT's `RestoFilterConvergenceCheck`: acceptable to the
//! outer filter and reducing the original infeasibility by `required_infeasibility_reduction`),
//! the move to it with least-squares equality multipliers, and the reset of the outer
//! line search's memory afterwards.

use super::*;

impl Ipm {
    /// Restoration success test (IPOPT's `RestoConvergenceCheck`): the original
    /// problem's point (the first `nf` free variables and the slacks of this restoration
    /// iterate) reduces the max-norm infeasibility to
    /// `max(kappa_resto inf_pr(x_R), min(tol, constr_viol_tol))` and its `(theta, phi)`
    /// is acceptable to the original filter.
    pub(super) fn resto_point_acceptable(&self, rc: &RestoCheck<'_>, set: &Settings) -> bool {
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
