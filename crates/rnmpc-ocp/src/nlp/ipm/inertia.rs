//! The inertia correction (IPOPT's `PDPerturbationHandler`). The reduced KKT matrix must
//! have the inertia `(n_free, m_active, 0)`; otherwise the Hessian block is perturbed by
//! `delta_w I`: the first trial is `delta_w = first_hessian_perturbation` (or
//! `max(min_hessian_perturbation, perturb_dec_fact delta_w_last)` after an earlier
//! correction), then `delta_w` grows by `perturb_inc_fact_first` (first time) or
//! `perturb_inc_fact` until the inertia is right or it exceeds
//! `max_hessian_perturbation` (the step fails). A singular matrix (a zero pivot) adds
//! `delta_c = jacobian_regularization_value mu^jacobian_regularization_exponent` to the
//! constraint block. After `degen_iters_max` matrices singular at `delta_w = 0`, the
//! Hessian (or the Jacobian) counts as structurally degenerate and the corrections start
//! from a perturbed matrix, IPOPT's verdicts kept across solves of the same structure.

use super::*;

/// IPOPT's `first_hessian_perturbation`.
const DW_INIT: f64 = 1e-4;
/// IPOPT's `min_hessian_perturbation`.
const DW_MIN: f64 = 1e-20;
/// IPOPT's `max_hessian_perturbation`.
const DW_MAX: f64 = 1e40;
/// IPOPT's `perturb_inc_fact_first`.
const KAPPA_W_PLUS_BAR: f64 = 100.0;
/// IPOPT's `perturb_inc_fact`.
const KAPPA_W_PLUS: f64 = 8.0;
/// IPOPT's `perturb_dec_fact`.
const KAPPA_W_MINUS: f64 = 1.0 / 3.0;
/// IPOPT's `jacobian_regularization_value`.
const DC_BAR: f64 = 1e-8;
/// IPOPT's `jacobian_regularization_exponent`.
const KAPPA_C: f64 = 0.25;
/// IPOPT's `degen_iters_max`: matrices that must be singular at `delta_w = 0` before
/// the Hessian counts as structurally degenerate.
const DEGEN_ITERS_MAX: usize = 3;

/// IPOPT's verdict on the structural degeneracy of the Hessian block (see
/// [`Ipm::factorize_with_correction`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Degeneracy {
    NotYetDetermined,
    NotDegenerate,
    Degenerate,
}

impl Ipm {
    pub(super) fn inertia_ok(&self, o: FactorOutcome) -> bool {
        matches!(o, FactorOutcome::Ok(i) if i.positive == self.nf && i.negative == self.ma)
    }

    /// Assembles the Newton matrix with `delta_w, delta_c` and factorises it.
    pub(super) fn assemble_and_factor(&mut self, dw: f64, dc: f64) -> FactorOutcome {
        self.assemble(true, true, dw, dc);
        self.factor_timed()
    }

    pub(super) fn factor_timed(&mut self) -> FactorOutcome {
        let t = Instant::now();
        let o = self.kkt.factor();
        self.stats.time_factorization += t.elapsed().as_secs_f64();
        self.stats.factorizations += 1;
        o
    }

    /// The first `delta_w > 0` tried for a matrix: `delta_w_init` without a
    /// `delta_w_last`, `max(delta_w_min, kappa_w^- delta_w_last)` otherwise.
    pub(super) fn first_dw(&self) -> f64 {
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
    pub(super) fn factorize_with_correction(&mut self) -> bool {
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

    /// Refactorises the Newton matrix with the next larger `delta_w` (the rules of
    /// [`Ipm::factorize_with_correction`], same `delta_c`) until the inertia is right.
    /// False above `delta_w_max`.
    pub(super) fn refactor_with_larger_dw(&mut self) -> bool {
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
}

/// The structural-degeneracy verdict's memory across solves ([`crate::nlp::SolverMemory`]).
impl Ipm {
    /// The verdict on the Hessian block and the count of matrices singular at
    /// `delta_w = 0` while it is undetermined.
    pub(crate) fn degeneracy_memory(&self) -> (crate::nlp::HessianDegeneracy, usize) {
        (verdict_out(self.hess_degenerate), self.degen_iters)
    }

    /// The verdict on the constraint block (`jac_degenerate`) and its count.
    pub(crate) fn jacobian_degeneracy_memory(&self) -> (crate::nlp::HessianDegeneracy, usize) {
        (verdict_out(self.jac_degenerate), self.jac_degen_iters)
    }

    /// Replaces the constraint block's verdict and count.
    pub(crate) fn restore_jacobian_degeneracy_memory(
        &mut self,
        verdict: crate::nlp::HessianDegeneracy,
        singular_matrices: usize,
    ) {
        self.jac_degenerate = verdict_in(verdict);
        self.jac_degen_iters = singular_matrices;
    }

    /// Replaces the verdict and the count.
    pub(crate) fn restore_degeneracy_memory(
        &mut self,
        verdict: crate::nlp::HessianDegeneracy,
        singular_matrices: usize,
    ) {
        self.hess_degenerate = verdict_in(verdict);
        self.degen_iters = singular_matrices;
    }
}

fn verdict_out(d: Degeneracy) -> crate::nlp::HessianDegeneracy {
    match d {
        Degeneracy::NotYetDetermined => crate::nlp::HessianDegeneracy::NotYetDetermined,
        Degeneracy::NotDegenerate => crate::nlp::HessianDegeneracy::NotDegenerate,
        Degeneracy::Degenerate => crate::nlp::HessianDegeneracy::Degenerate,
    }
}

fn verdict_in(d: crate::nlp::HessianDegeneracy) -> Degeneracy {
    match d {
        crate::nlp::HessianDegeneracy::NotYetDetermined => Degeneracy::NotYetDetermined,
        crate::nlp::HessianDegeneracy::NotDegenerate => Degeneracy::NotDegenerate,
        crate::nlp::HessianDegeneracy::Degenerate => Degeneracy::Degenerate,
    }
}
