//! The Newton direction. Eliminating the bound multipliers and the slack step from the
//! Newton system of the perturbed KKT conditions gives the reduced system
//!
//! ```text
//!     [ W + Sigma_x + delta_w I    J'                    ] [dx]   [ r_x ]
//!     [ J                         -(D_s + delta_c I)     ] [dy] = [ r_g ]
//! ```
//!
//! with `Sigma_x = Z_l/(X - X_l) + Z_u/(X_u - X)`, `D_s = 1/(Sigma_s + delta_w)` on
//! inequality rows and `0` on equality rows, `r_g = -c + r_s D_s` on inequality rows and
//! `ds = D_s (r_s + dy)`; the bound-multiplier steps follow from the complementarity rows,
//! `dz_l = (mu - z_l (x - x_l) - z_l dx) / (x - x_l)` and alike. The barrier objective
//! includes IPOPT's damping `kappa_d mu (x - x_l)` for variables bounded on one side
//! only. A solve is refined iteratively and fails (the caller then refactorises with a
//! larger `delta_w`) when its normwise backward error stays above IPOPT's
//! `residual_ratio_max`.

use super::*;

/// IPOPT's `kappa_d`: the damping of the barrier term of a variable bounded on one side.
pub(super) const KAPPA_D: f64 = 1e-5;
/// Normwise backward error at which the iterative refinement of a Newton solve stops
/// (IPOPT stops at a residual ratio of 1e-10, `residual_ratio_max`).
const REFINEMENT_TOL: f64 = 1e-10;
/// Normwise backward error above which a refined Newton solve counts as failed and the
/// matrix is refactorised with a larger `delta_w` (IPOPT's `residual_ratio_max`).
const PRETEND_SINGULAR_REL: f64 = 1e-10;
/// Backward error above which the Newton solve of a direction is given up at once (IPOPT's
/// `residual_ratio_singular`).
const RESIDUAL_RATIO_SINGULAR: f64 = 1e-5;

impl Ipm {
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
            let d = if use_sigma {
                self.xb.add_sigma(j, self.x[j], self.zl[j], self.zu[j], dw)
            } else {
                dw
            };
            kkt.values[kkt.diag_slot[j]] += d;
        }
        for k in 0..self.ma {
            let dk = if self.is_eq[k] {
                0.0
            } else {
                let sig = if use_sigma {
                    self.sb.add_sigma(k, self.s[k], self.vl[k], self.vu[k], 0.0)
                } else {
                    0.0
                };
                1.0 / (sig + dw)
            };
            self.dfac[k] = dk;
            kkt.values[kkt.diag_slot[self.nf + k]] -= dk + dc;
        }
    }

    /// `rhs <- [rx ; rg + D_s rs]`, the reduced right-hand side of the full system.
    pub(super) fn reduced_rhs(&mut self) {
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
    pub(super) fn recover_full(&mut self, soc: bool) {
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
    pub(super) fn solve_full_inexact(&mut self) -> bool {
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
    pub(super) fn solve_full(&mut self, set: &Settings, soc: bool) -> bool {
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
        if !rel.is_finite()
            || rel > RESIDUAL_RATIO_SINGULAR
            || self.sol.iter().any(|v| !v.is_finite())
        {
            return false;
        }
        self.recover_full(soc);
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
    pub(super) fn compute_direction(&mut self, mu: f64, set: &Settings, inexact: bool) -> bool {
        let kd = KAPPA_D * mu;
        for j in 0..self.nf {
            let g = self.grad[j] + self.jty[j];
            self.rx[j] = -self.xb.barrier_slope(j, self.x[j], mu, kd, g);
        }
        for k in 0..self.ma {
            self.rg[k] = -self.cres[k];
            self.rs[k] = 0.0;
            if self.is_eq[k] {
                continue;
            }
            self.rs[k] = -self.sb.barrier_slope(k, self.s[k], mu, kd, -self.y[k]);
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

    /// The bound multipliers' steps of the primal step `(dx, ds)` ([`BoundSet::multiplier_steps`]).
    pub(super) fn bound_mult_steps(&mut self, mu: f64) {
        let (zl, zu) = (
            (&self.zl[..], &mut self.dzl[..]),
            (&self.zu[..], &mut self.dzu[..]),
        );
        self.xb.multiplier_steps(&self.x, &self.dx, zl, zu, mu);
        let (vl, vu) = (
            (&self.vl[..], &mut self.dvl[..]),
            (&self.vu[..], &mut self.dvu[..]),
        );
        self.sb.multiplier_steps(&self.s, &self.ds, vl, vu, mu);
    }
}
