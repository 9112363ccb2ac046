//! The bounds of the iteration's primal unknowns, one type for both kinds: the free
//! variables `x_l <= x <= x_u` and the slacks of the inequality rows `d_l <= s <= d_u`
//! (an equality row has neither bound). Each bound that is finite carries a barrier term
//! and a multiplier (`z_l`, `z_u` for the variables, `v_l`, `v_u` for the slacks); the
//! loops over them, written once here, are
//!
//! ```text
//!   phi_mu(v)   = - mu sum ln(v - l) - mu sum ln(u - v) + kappa_d mu sum (one-sided gaps),
//!   d phi_mu/dv = - mu / (v - l) + mu / (u - v) (+- kappa_d mu where one-sided),
//!   alpha_max   = max { a <= 1 : v + a dv - l >= (1 - tau)(v - l), u - v - a dv >= (1 - tau)(u - v) },
//! ```
//!
//! and the same fraction-to-the-boundary rule for the multipliers (`z + a dz >= (1 -
//! tau) z`). The damping `kappa_d` of one-sided bounds is IPOPT's `kappa_d`
//! (Waechter and Biegler 2006, section 3.7).

/// Lower and upper bounds of a set of unknowns, and which of them are finite.
#[derive(Debug, Clone)]
pub(crate) struct BoundSet {
    /// Lower bounds (meaningful where `has_lower`).
    pub lower: Vec<f64>,
    /// Upper bounds (meaningful where `has_upper`).
    pub upper: Vec<f64>,
    /// The lower bound is finite.
    pub has_lower: Vec<bool>,
    /// The upper bound is finite.
    pub has_upper: Vec<bool>,
}

impl BoundSet {
    /// `len` unknowns without bounds.
    pub fn new(len: usize) -> Self {
        Self {
            lower: vec![0.0; len],
            upper: vec![0.0; len],
            has_lower: vec![false; len],
            has_upper: vec![false; len],
        }
    }

    /// The number of finite bounds.
    pub fn count(&self) -> usize {
        self.has_lower.iter().filter(|&&h| h).count()
            + self.has_upper.iter().filter(|&&h| h).count()
    }

    /// Adds the barrier terms of the values `v` to `phi`: `-mu ln` of each gap, plus
    /// `kd` times the gap of a one-sided bound.
    pub fn add_barrier(&self, v: &[f64], mu: f64, kd: f64, phi: &mut f64) {
        for i in 0..self.lower.len() {
            if self.has_lower[i] {
                let gap = v[i] - self.lower[i];
                *phi -= mu * gap.ln();
                if !self.has_upper[i] {
                    *phi += kd * gap;
                }
            }
            if self.has_upper[i] {
                let gap = self.upper[i] - v[i];
                *phi -= mu * gap.ln();
                if !self.has_lower[i] {
                    *phi += kd * gap;
                }
            }
        }
    }

    /// `g` plus the barrier terms' derivative at entry `i` of value `v`.
    #[inline]
    pub fn barrier_slope(&self, i: usize, v: f64, mu: f64, kd: f64, mut g: f64) -> f64 {
        if self.has_lower[i] {
            g -= mu / (v - self.lower[i]);
            if !self.has_upper[i] {
                g += kd;
            }
        }
        if self.has_upper[i] {
            g += mu / (self.upper[i] - v);
            if !self.has_lower[i] {
                g -= kd;
            }
        }
        g
    }

    /// The largest `a' <= a` that keeps every gap of `v + a' dv` above `1 - tau` times
    /// the gap of `v`.
    pub fn max_primal_step(&self, v: &[f64], dv: &[f64], tau: f64, mut a: f64) -> f64 {
        for i in 0..self.lower.len() {
            if self.has_lower[i] && dv[i] < 0.0 {
                a = a.min(-tau * (v[i] - self.lower[i]) / dv[i]);
            }
            if self.has_upper[i] && dv[i] > 0.0 {
                a = a.min(tau * (self.upper[i] - v[i]) / dv[i]);
            }
        }
        a
    }

    /// The largest `a' <= a` that keeps the multipliers of the finite bounds,
    /// `z + a' dz`, above `1 - tau` times `z` (lower multipliers `zl`, upper `zu`).
    pub fn max_dual_step(
        &self,
        (zl, dzl): (&[f64], &[f64]),
        (zu, dzu): (&[f64], &[f64]),
        tau: f64,
        mut a: f64,
    ) -> f64 {
        for i in 0..self.lower.len() {
            if self.has_lower[i] && dzl[i] < 0.0 {
                a = a.min(-tau * zl[i] / dzl[i]);
            }
            if self.has_upper[i] && dzu[i] < 0.0 {
                a = a.min(-tau * zu[i] / dzu[i]);
            }
        }
        a
    }

    /// The multipliers' step `z <- z + a dz` for every finite bound, each then kept
    /// within `[mu / (kappa_sigma gap), kappa_sigma mu / gap]` of the new values `v`
    /// (IPOPT's `kappa_sigma` safeguard, Waechter and Biegler 2006, eq. 16).
    pub fn step_multipliers(
        &self,
        v: &[f64],
        (zl, dzl): (&mut [f64], &[f64]),
        (zu, dzu): (&mut [f64], &[f64]),
        a: f64,
        mu: f64,
        kappa_sigma: f64,
    ) {
        let safeguard =
            |z: f64, gap: f64| z.min(kappa_sigma * mu / gap).max(mu / (kappa_sigma * gap));
        for i in 0..self.lower.len() {
            if self.has_lower[i] {
                let z = zl[i] + a * dzl[i];
                zl[i] = safeguard(z, v[i] - self.lower[i]);
            }
            if self.has_upper[i] {
                let z = zu[i] + a * dzu[i];
                zu[i] = safeguard(z, self.upper[i] - v[i]);
            }
        }
    }

    /// Calls `each` with the complementarity product `gap * z` of every finite bound
    /// after the steps: the gap of `v + ap dv` and the multiplier `z + ad dz`.
    #[allow(clippy::too_many_arguments)] // values, steps and lengths of both sides
    pub fn stepped_products(
        &self,
        (v, dv, ap): (&[f64], &[f64], f64),
        (zl, dzl): (&[f64], &[f64]),
        (zu, dzu): (&[f64], &[f64]),
        ad: f64,
        mut each: impl FnMut(f64),
    ) {
        for i in 0..self.lower.len() {
            if self.has_lower[i] {
                each((v[i] + ap * dv[i] - self.lower[i]) * (zl[i] + ad * dzl[i]));
            }
            if self.has_upper[i] {
                each((self.upper[i] - v[i] - ap * dv[i]) * (zu[i] + ad * dzu[i]));
            }
        }
    }

    /// `d` plus the barrier Hessian's diagonal at entry `i`: `z_l / (v - l) + z_u / (u - v)`
    /// over the finite bounds.
    #[inline]
    pub fn add_sigma(&self, i: usize, v: f64, zl: f64, zu: f64, mut d: f64) -> f64 {
        if self.has_lower[i] {
            d += zl / (v - self.lower[i]);
        }
        if self.has_upper[i] {
            d += zu / (self.upper[i] - v);
        }
        d
    }

    /// The multipliers' Newton steps for the primal step `dv` at `v`:
    /// `dz_l = mu / (v - l) - z_l - z_l / (v - l) dv`,
    /// `dz_u = mu / (u - v) - z_u + z_u / (u - v) dv`, zero where the bound is infinite.
    pub fn multiplier_steps(
        &self,
        v: &[f64],
        dv: &[f64],
        (zl, dzl): (&[f64], &mut [f64]),
        (zu, dzu): (&[f64], &mut [f64]),
        mu: f64,
    ) {
        for i in 0..self.lower.len() {
            dzl[i] = if self.has_lower[i] {
                let gap = v[i] - self.lower[i];
                mu / gap - zl[i] - zl[i] / gap * dv[i]
            } else {
                0.0
            };
            dzu[i] = if self.has_upper[i] {
                let gap = self.upper[i] - v[i];
                mu / gap - zu[i] + zu[i] / gap * dv[i]
            } else {
                0.0
            };
        }
    }

    /// Calls `each` with the complementarity product `gap * z` of every finite bound:
    /// `(v - l) z_l` and `(u - v) z_u`.
    pub fn products(&self, v: &[f64], zl: &[f64], zu: &[f64], mut each: impl FnMut(f64)) {
        for i in 0..self.lower.len() {
            if self.has_lower[i] {
                each((v[i] - self.lower[i]) * zl[i]);
            }
            if self.has_upper[i] {
                each((self.upper[i] - v[i]) * zu[i]);
            }
        }
    }

    /// The multipliers' starting values: `init(gap)` for every finite bound, zero for an
    /// infinite one.
    pub fn init_multipliers(
        &self,
        v: &[f64],
        zl: &mut [f64],
        zu: &mut [f64],
        init: impl Fn(f64) -> f64,
    ) {
        for i in 0..self.lower.len() {
            zl[i] = if self.has_lower[i] {
                init(v[i] - self.lower[i])
            } else {
                0.0
            };
            zu[i] = if self.has_upper[i] {
                init(self.upper[i] - v[i])
            } else {
                0.0
            };
        }
    }

    /// The multipliers' steps that treat the change from `old` to `new` as one
    /// primal-dual Newton step (IPOPT after the restoration phase):
    /// `dz = (mu - z gap_new) / gap_old` for every finite bound, zero for an infinite one.
    pub fn restored_steps(
        &self,
        old: &[f64],
        new: &[f64],
        (zl, dzl): (&[f64], &mut [f64]),
        (zu, dzu): (&[f64], &mut [f64]),
        mu: f64,
    ) {
        let step = |z: f64, gap_old: f64, gap_new: f64| (mu - z * gap_new) / gap_old;
        for i in 0..self.lower.len() {
            dzl[i] = if self.has_lower[i] {
                step(zl[i], old[i] - self.lower[i], new[i] - self.lower[i])
            } else {
                0.0
            };
            dzu[i] = if self.has_upper[i] {
                step(zu[i], self.upper[i] - old[i], self.upper[i] - new[i])
            } else {
                0.0
            };
        }
    }

    /// `v` pushed strictly inside the bounds of entry `i` (IPOPT's `bound_push` /
    /// `bound_frac` rule): at least `push max(1, |bound|)` from each finite bound, and at
    /// most `frac` of the interval's width; the midpoint when the two overlap.
    pub fn push_inside(&self, i: usize, v: f64, push: f64, frac: f64) -> f64 {
        let (l, u) = (self.lower[i], self.upper[i]);
        match (self.has_lower[i], self.has_upper[i]) {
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
}
