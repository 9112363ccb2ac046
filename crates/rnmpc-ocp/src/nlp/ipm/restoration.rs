//! What the restoration phase ([`super::super::resto`]) needs of the outer iterate: the
//! test of a restored point (IPOPT's `RestoFilterConvergenceCheck`: acceptable to the
//! outer filter and reducing the original infeasibility by `required_infeasibility_reduction`),
//! the move to it with least-squares equality multipliers, and the reset of the outer
//! line search's memory afterwards; and the phase's driver ([`restoration()`]): the
//! restoration problem's starting point from the outer iterate (IPOPT's
//! `RestoIterateInitializer`), its run, and the return to the outer iterate.

use super::*;
use crate::nlp::resto::{RestoData, RestoNlp};

/// The restoration phase's barrier parameter, `max(mu, ||c||_inf)`, is at most this
/// (this implementation's cap: a very infeasible start does not get a barrier parameter
/// that flattens the feasibility problem).
const RESTO_MU_MAX: f64 = 1e3;
/// The elastic variables `p`, `n` of the feasibility problem start at least this times
/// `max(1, mu_r)` above zero (strictly inside their bounds, also where `p = c + n`
/// cancels).
const RESTO_SLACK_FLOOR: f64 = 1e-12;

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
        let (zl, zu) = (
            (&self.zl[..], &mut self.dzl[..]),
            (&self.zu[..], &mut self.dzu[..]),
        );
        self.xb.restored_steps(&self.x, x, zl, zu, mu);
        let (vl, vu) = (
            (&self.vl[..], &mut self.dvl[..]),
            (&self.vu[..], &mut self.dvu[..]),
        );
        self.sb.restored_steps(&self.s, s, vl, vu, mu);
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
            // Every multiplier of a finite bound back to 1.
            self.xb
                .init_multipliers(&self.x, &mut self.zl, &mut self.zu, |_| 1.0);
            self.sb
                .init_multipliers(&self.s, &mut self.vl, &mut self.vu, |_| 1.0);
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

/// The restoration problem's Jacobian and Hessian patterns.
pub(crate) struct RestoStructure<'a> {
    pub jac_rows: &'a [usize],
    pub jac_cols: &'a [usize],
    pub hess_rows: &'a [usize],
    pub hess_cols: &'a [usize],
}

/// Runs the restoration phase from the outer iterate; on success the outer iterate is
/// replaced by the restored point (with least-squares `y`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn restoration(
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
    let mu_r = outer.mu.max(inf_norm(&outer.cres)).min(RESTO_MU_MAX);
    data.zeta = mu_r.sqrt();
    let rho = data.rho;
    let nfo = outer.nf;
    let ma = outer.ma;
    inner.x[..nfo].copy_from_slice(&outer.x);
    for k in 0..ma {
        let c = outer.cres[k];
        let a = (mu_r - rho * c) / (2.0 * rho);
        let nn = a + (a * a + mu_r * c / (2.0 * rho)).sqrt();
        let nn = nn.max(RESTO_SLACK_FLOOR * mu_r.max(1.0));
        inner.x[nfo + k] = c + nn;
        inner.x[nfo + ma + k] = nn;
    }
    // p = c + n can underflow to 0 by cancellation: keep it strictly positive
    for k in 0..ma {
        if inner.x[nfo + k].is_nan() || inner.x[nfo + k] <= 0.0 {
            inner.x[nfo + k] = RESTO_SLACK_FLOOR * mu_r.max(1.0);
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
