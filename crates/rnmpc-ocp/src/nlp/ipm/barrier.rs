//! The barrier parameter's update (IPOPT's `MuUpdate` and `MuOracle`).
//!
//! * Monotone (Fiacco-McCormick, Waechter and Biegler 2006 eq. 7): once the barrier
//!   problem is solved to `E_mu <= kappa_epsilon mu`,
//!   `mu+ = max(eps_tol / 10, min(kappa_mu mu, mu^theta_mu))`.
//! * Adaptive (Nocedal, Waechter and Waltz 2009): `mu = sigma avg(compl)` each iteration,
//!   with `sigma` from the probing oracle (Mehrotra's `sigma = (compl_aff / compl)^3` from
//!   an affine-scaling step) or from the quality-function oracle (the `sigma` minimising
//!   a linear model of the KKT error along the combination of the affine and the
//!   centring direction, found by golden section); the globalisation falls back to the
//!   monotone mode when the KKT error does not fall by `adaptive_mu_kkterror_red_fact`
//!   over `adaptive_mu_kkterror_red_iters` iterations.
//!
//! The two are [`MuUpdate`]s and the two oracles [`MuOracle`]s, as in IPOPT; the
//! iteration calls [`update_mu`], which picks them from the settings. Another update or
//! oracle plugs in there.

use super::*;

/// IPOPT's `adaptive_mu_kkterror_red_iters`: the KKT errors remembered by the
/// globalisation of the adaptive mode.
pub(super) const ADAPT_NUM_REFS: usize = 4;
/// IPOPT's `adaptive_mu_kkterror_red_fact`: the reduction of the KKT error against every
/// remembered one that keeps the adaptive mode.
const ADAPT_RED_FACT: f64 = 0.9999;
/// IPOPT's `adaptive_mu_monotone_init_factor`: on the switch to the monotone mode, `mu`
/// starts at this times the average complementarity.
const ADAPT_MONO_INIT_FACTOR: f64 = 0.8;
/// IPOPT's `sigma_max`: the largest centring parameter an oracle may return.
const SIGMA_MAX: f64 = 100.0;
/// IPOPT's `mu_min` default: the adaptive update's floor of `mu` when no `mu_target`
/// is set, unless half the tolerances (`MU_MIN_TOL_FRACTION`) is smaller.
const MU_MIN: f64 = 1e-11;
/// The fraction of `min(tol, compl_inf_tol)` that bounds the adaptive floor of `mu`
/// (IPOPT's `mu_min` rule in its adaptive update).
const MU_MIN_TOL_FRACTION: f64 = 0.5;
/// The smallest step below `sigma = 1` of the quality function's slope test, which
/// decides the search interval (IPOPT's quality-function oracle).
const SLOPE_STEP_MIN: f64 = 1e-4;

/// The optimality errors of the current iterate that an update reads: the unscaled dual
/// and primal infeasibilities and the scalings `s_d`, `s_c` of the optimality error.
#[derive(Debug, Clone, Copy)]
pub(super) struct Errors {
    /// `||grad L||_inf`.
    pub dual: f64,
    /// `||c(x), d(x) - s||_inf`.
    pub primal: f64,
    /// The dual infeasibility's scaling.
    pub s_d: f64,
    /// The complementarity's scaling.
    pub s_c: f64,
}

/// IPOPT's `MuUpdate`: sets the barrier parameter before the direction is computed.
pub(super) trait MuUpdate {
    /// Updates `ipm.mu` (and the fraction-to-the-boundary `tau`); false when the step
    /// computation of an oracle failed (the caller then runs the restoration phase).
    fn update(&self, ipm: &mut Ipm, set: &Settings, errors: Errors) -> bool;
}

/// IPOPT's `MuOracle`: the centring parameter `sigma` of the adaptive update's free mode,
/// `mu = sigma avg(compl)`.
pub(super) trait MuOracle {
    /// `sigma` at average complementarity `avg` (`floor`: the smallest `mu`); `None`
    /// when its linear solves fail.
    fn sigma(&self, ipm: &mut Ipm, set: &Settings, avg: f64, floor: f64) -> Option<f64>;
}

/// The monotone (Fiacco-McCormick) update.
#[derive(Debug, Clone, Copy)]
pub(super) struct Monotone;

/// The adaptive update with oracle `O`, globalised by the KKT error.
#[derive(Debug, Clone, Copy)]
pub(super) struct Adaptive<O>(pub O);

/// Mehrotra's probing oracle.
#[derive(Debug, Clone, Copy)]
pub(super) struct Probing;

/// The quality-function oracle.
#[derive(Debug, Clone, Copy)]
pub(super) struct QualityFunction;

impl MuUpdate for Monotone {
    fn update(&self, ipm: &mut Ipm, set: &Settings, e: Errors) -> bool {
        ipm.monotone_update(set, e.dual, e.primal, e.s_d, e.s_c);
        true
    }
}

impl<O: MuOracle> MuUpdate for Adaptive<O> {
    fn update(&self, ipm: &mut Ipm, set: &Settings, e: Errors) -> bool {
        ipm.adaptive_update(&self.0, set, e.dual, e.primal, e.s_d, e.s_c)
    }
}

impl MuOracle for Probing {
    fn sigma(&self, ipm: &mut Ipm, set: &Settings, avg: f64, _floor: f64) -> Option<f64> {
        ipm.probing_sigma(set, avg)
    }
}

impl MuOracle for QualityFunction {
    fn sigma(&self, ipm: &mut Ipm, set: &Settings, avg: f64, floor: f64) -> Option<f64> {
        ipm.quality_function_sigma(set, avg, floor)
    }
}

/// The update the settings ask for (the restoration phase's iterations are always
/// monotone, as IPOPT's), applied to `ipm`.
pub(super) fn update_mu(ipm: &mut Ipm, set: &Settings, errors: Errors) -> bool {
    match (set.mu_strategy, ipm.is_resto, set.adaptive_mu_oracle) {
        (MuStrategy::Monotone, _, _) | (MuStrategy::Adaptive, true, _) => {
            Monotone.update(ipm, set, errors)
        }
        (MuStrategy::Adaptive, false, AdaptiveMuOracle::Probing) => {
            Adaptive(Probing).update(ipm, set, errors)
        }
        (MuStrategy::Adaptive, false, AdaptiveMuOracle::QualityFunction) => {
            Adaptive(QualityFunction).update(ipm, set, errors)
        }
    }
}

impl Ipm {
    pub(super) fn mu_floor(&self, set: &Settings) -> f64 {
        if set.mu_target > 0.0 {
            set.mu_target
        } else {
            set.tol.min(set.compl_inf_tol) / (set.kappa_epsilon + 1.0)
        }
    }

    pub(super) fn set_mu(&mut self, mu: f64) {
        if mu != self.mu {
            self.mu = mu;
            self.filter.clear();
        }
        self.tau = self.tau_min.max(1.0 - self.mu);
    }

    /// Monotone (Fiacco-McCormick) update at the current point.
    pub(super) fn monotone_update(
        &mut self,
        set: &Settings,
        dual: f64,
        primal: f64,
        s_d: f64,
        s_c: f64,
    ) {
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
    pub(super) fn adaptive_update<O: MuOracle>(
        &mut self,
        oracle: &O,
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
            MU_MIN.min(MU_MIN_TOL_FRACTION * set.tol.min(set.compl_inf_tol))
        };
        let Some(sigma) = oracle.sigma(self, set, avg, floor) else {
            return false;
        };
        let mu = (sigma * avg).max(floor).min(self.mu_max);
        self.filter.clear();
        self.set_mu(mu);
        true
    }

    /// Mehrotra's probing: `sigma = (mu_aff / avg)^3` from the affine-scaling step.
    pub(super) fn probing_sigma(&mut self, set: &Settings, avg: f64) -> Option<f64> {
        if !self.compute_direction(0.0, set, true) {
            return None;
        }
        let ap = self.ftb_primal(1.0, &self.dx, &self.ds);
        let ad = self.ftb_dual(1.0);
        let mut c = 0.0;
        self.stepped_bound_products(ap, ad, |p| c += p);
        let mu_aff = (c / self.n_bounds as f64).max(0.0);
        Some((mu_aff / avg).powi(3).min(SIGMA_MAX))
    }

    /// Calls `each` with the complementarity product of every finite bound, variables
    /// first, after the primal step `ap` and the dual step `ad` along the direction.
    pub(super) fn stepped_bound_products(&self, ap: f64, ad: f64, mut each: impl FnMut(f64)) {
        let (zl, zu) = ((&self.zl[..], &self.dzl[..]), (&self.zu[..], &self.dzu[..]));
        self.xb
            .stepped_products((&self.x, &self.dx, ap), zl, zu, ad, &mut each);
        let (vl, vu) = ((&self.vl[..], &self.dvl[..]), (&self.vu[..], &self.dvu[..]));
        self.sb
            .stepped_products((&self.s, &self.ds, ap), vl, vu, ad, &mut each);
    }

    /// Copies the current direction into an oracle buffer.
    pub(super) fn store_direction(&mut self, cen: bool) {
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
    pub(super) fn quality(&mut self, sigma: f64, lag2: f64, c2: f64) -> f64 {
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
        self.stepped_bound_products(ap, ad, |p| compl += p * p);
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
    pub(super) fn quality_function_sigma(
        &mut self,
        set: &Settings,
        avg: f64,
        floor: f64,
    ) -> Option<f64> {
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
        let s1m = 1.0 - SECTION_TOL.max(SLOPE_STEP_MIN);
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
        // The golden-section ratio.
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

    pub(super) fn remember_ref(&mut self, v: f64) {
        if self.n_refs < ADAPT_NUM_REFS {
            self.refs[self.n_refs] = v;
            self.n_refs += 1;
        } else {
            self.refs.rotate_left(1);
            self.refs[ADAPT_NUM_REFS - 1] = v;
        }
    }
}
