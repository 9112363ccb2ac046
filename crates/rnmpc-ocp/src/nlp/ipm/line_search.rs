//! The step length: the fraction-to-the-boundary rule with `tau = max(tau_min, 1 - mu)`
//! for the primal and the dual step, and the filter line search of Waechter and Biegler
//! (2006, section 2.3) on `(theta, phi) = (||c(x), d(x) - s||_1, barrier objective)`: a
//! trial point is accepted when the filter accepts it and it either satisfies the Armijo
//! condition on `phi` (an f-type step: the switching condition
//! `alpha (-grad phi' d)^s_phi > delta theta^s_theta` holds and `theta <= theta_min`) or
//! reduces `theta` or `phi` by the margins `gamma_theta`, `gamma_phi`. When the first
//! trial does not reduce `theta`, up to `max_soc` second-order corrections are tried
//! (each tested with the original step length, as in IPOPT's
//! `TrySecondOrderCorrection`); below `alpha_min` (eq. 23) the caller runs the
//! restoration phase. After a step the bound multipliers are projected to
//! `[mu/(kappa_sigma s), kappa_sigma mu/s]`.

use super::*;

/// IPOPT's `gamma_theta`: the sufficient-decrease margin of the constraint violation.
const GAMMA_THETA: f64 = 1e-5;
/// IPOPT's `gamma_phi`: the sufficient-decrease margin of the barrier objective.
const GAMMA_PHI: f64 = 1e-8;
/// IPOPT's `s_phi`: the exponent of the barrier objective's slope in the switching
/// condition.
const S_PHI: f64 = 2.3;
/// IPOPT's `s_theta`: the exponent of the constraint violation in the switching condition.
const S_THETA: f64 = 1.1;
/// IPOPT's `delta`: the factor of the switching condition.
const DELTA_SW: f64 = 1.0;
/// IPOPT's `eta_phi`: the Armijo factor.
const ETA_PHI: f64 = 1e-8;
/// IPOPT's `alpha_min_frac`: the safety factor of the smallest step length (eq. 23).
const GAMMA_ALPHA: f64 = 0.05;
/// IPOPT's `kappa_soc`: the reduction of the constraint violation each second-order
/// correction must achieve for the next one to be tried.
const KAPPA_SOC: f64 = 0.99;
/// IPOPT's `obj_max_inc`: a trial point whose barrier objective grows by more than
/// `10^obj_max_inc` (relative) is rejected.
const OBJ_MAX_INC: f64 = 5.0;
/// IPOPT's `tiny_step_tol` as a multiple of the machine epsilon: a step smaller than this
/// (relative to the iterate) is taken in full without the filter.
const TINY_STEP_EPS_MULTIPLE: f64 = 10.0;
/// A tiny step counts only at a nearly feasible point: `theta` at most this, or
/// `TINY_STEP_VIOL_FRACTION` of `constr_viol_tol` when that is larger (this
/// implementation's choice: a step that is tiny far from feasibility is left to the
/// restoration phase).
const TINY_STEP_THETA: f64 = 1e-8;
/// See `TINY_STEP_THETA`.
const TINY_STEP_VIOL_FRACTION: f64 = 1e-2;

impl Ipm {
    /// Barrier objective `phi_mu` at the given free-variable point and slacks.
    pub fn barrier(&self, f: f64, x: &[f64], s: &[f64], mu: f64) -> f64 {
        let mut phi = f;
        let kd = KAPPA_D * mu;
        self.xb.add_barrier(&x[..self.nf], mu, kd, &mut phi);
        self.sb.add_barrier(&s[..self.ma], mu, kd, &mut phi);
        if phi.is_nan() { f64::INFINITY } else { phi }
    }

    pub(super) fn barrier_directional(&self, mu: f64, dx: &[f64], ds: &[f64]) -> f64 {
        let kd = KAPPA_D * mu;
        let mut d = 0.0;
        for j in 0..self.nf {
            d += self.xb.barrier_slope(j, self.x[j], mu, kd, self.grad[j]) * dx[j];
        }
        for k in 0..self.ma {
            if self.is_eq[k] {
                continue;
            }
            d += self.sb.barrier_slope(k, self.s[k], mu, kd, 0.0) * ds[k];
        }
        d
    }

    /// Largest `alpha <= 1` keeping the primal slacks above `(1 - tau)` times their value.
    pub(super) fn ftb_primal(&self, tau: f64, dx: &[f64], ds: &[f64]) -> f64 {
        let a = self.xb.max_primal_step(&self.x, dx, tau, 1.0);
        self.sb.max_primal_step(&self.s, ds, tau, a)
    }

    pub(super) fn ftb_dual(&self, tau: f64) -> f64 {
        let a = self
            .xb
            .max_dual_step((&self.zl, &self.dzl), (&self.zu, &self.dzu), tau, 1.0);
        self.sb
            .max_dual_step((&self.vl, &self.dvl), (&self.vu, &self.dvu), tau, a)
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

    pub(super) fn set_trial(&mut self, alpha: f64, soc: bool) {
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
    pub(super) fn eval_trial(&mut self, prob: &mut dyn Nlp) -> Option<(f64, f64)> {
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
    pub(super) fn acceptable(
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
    pub(super) fn line_search(&mut self, prob: &mut dyn Nlp, set: &Settings) -> bool {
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
        let tiny = rel < TINY_STEP_EPS_MULTIPLE * f64::EPSILON
            && theta <= TINY_STEP_THETA.max(TINY_STEP_VIOL_FRACTION * set.constr_viol_tol);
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
                    // IPOPT's `TrySecondOrderCorrection`: each correction must reduce the
                    // constraint violation of the previous trial point by `kappa_soc`
                    // (the first: the rejected trial point's), and a corrected point is
                    // judged with the original step length `alpha` (switching and
                    // Armijo conditions), not its own.
                    let mut theta_old = th_t;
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
                        let (ok, ft) = self.acceptable(alpha, theta, phi, gpd, th_s, phi_s);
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
        let (ks, mu) = (set.kappa_sigma, self.mu);
        let (zl, zu) = (
            (&mut self.zl[..], &self.dzl[..]),
            (&mut self.zu[..], &self.dzu[..]),
        );
        self.xb.step_multipliers(&self.x, zl, zu, alpha_du, mu, ks);
        let (vl, vu) = (
            (&mut self.vl[..], &self.dvl[..]),
            (&mut self.vu[..], &self.dvu[..]),
        );
        self.sb.step_multipliers(&self.s, vl, vu, alpha_du, mu, ks);
        self.last_alpha_pr = alpha;
        self.last_alpha_du = alpha_du;
        self.last_ls = trials;
        self.last_soc = used_soc;
        true
    }
}
