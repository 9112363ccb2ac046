//! What the driver ([`crate::nlp::Solver`]) sets and reads of the workspace, in the
//! problem's numbering: the start of a solve (fresh statistics, the primal point with the
//! fixed variables at their bound), the solution (the multipliers of the fixed
//! variables closing `grad f + J' lambda - z_l + z_u = 0`), and the exact KKT matrix at
//! the final iterate for the sensitivities.

use super::*;
use crate::nlp::solver::KktMatrixRef;
use crate::nlp::types::Solution;

impl Ipm {
    /// The active index of each of the problem's rows ([`NONE`] if outside the system).
    pub fn row_act(&self) -> &[usize] {
        &self.row_act
    }

    /// The KKT matrix's dimension, its stored entries and those of its factor.
    pub fn kkt_size(&self) -> (usize, usize, usize) {
        (self.kkt.dim, self.kkt.nnz(), self.kkt.factor_nnz())
    }

    /// Whether the KKT matrix is factorised by the stagewise backend.
    pub fn uses_stagewise_backend(&self) -> bool {
        self.kkt.backend().is_stagewise()
    }

    /// The backend factorising the KKT matrix.
    pub fn linear_solver_in_use(&self) -> LinearSolverKind {
        let b = self.kkt.backend();
        if b.is_stagewise() {
            LinearSolverKind::Stagewise
        } else if b.is_riccati() {
            LinearSolverKind::Riccati
        } else {
            LinearSolverKind::Sparse
        }
    }

    /// Factorisations the Riccati backend handed to its sparse fallback.
    pub fn riccati_fallbacks(&self) -> usize {
        self.kkt.backend().fallbacks()
    }

    /// Statistics of the last run.
    pub fn statistics(&self) -> Statistics {
        self.stats
    }

    /// Prepares a solve: the workspace solves the outer problem or the restoration
    /// phase's (`is_resto`), with fresh statistics.
    pub fn begin_solve(&mut self, is_resto: bool) {
        self.is_resto = is_resto;
        self.stats = Statistics::default();
    }

    /// The primal starting point: `start` writes the problem's point (every variable),
    /// the fixed variables are put at their bound and non-finite entries of the free
    /// ones at zero.
    pub fn set_start(&mut self, start: impl FnOnce(&mut [f64])) {
        start(&mut self.x_full);
        for j in 0..self.n {
            if self.col_free[j] == NONE {
                self.x_full[j] = self.x_l_full[j];
            }
        }
        for (jf, &j) in self.xf.iter().enumerate() {
            let v = self.x_full[j];
            self.x[jf] = if v.is_finite() { v } else { 0.0 };
        }
    }

    /// True when the iterate and its objective are finite.
    pub fn finite_iterate(&self) -> bool {
        self.x.iter().all(|v| v.is_finite()) && self.f.is_finite()
    }

    /// Writes the iterate into `sol` in the problem's numbering: `x`, `f`, `g`, the
    /// multipliers (those of the fixed variables from the stationarity of the
    /// Lagrangian, with the Jacobian's triplets `jac_rows`, `jac_cols`), `mu` and the
    /// unscaled violations. Statistics and status are the caller's.
    pub fn write_solution(&mut self, sol: &mut Solution, jac_rows: &[usize], jac_cols: &[usize]) {
        self.load_full(false);
        sol.x.copy_from_slice(&self.x_full);
        sol.objective = self.f;
        sol.g.copy_from_slice(&self.g_full);
        sol.lambda.fill(0.0);
        for (k, &i) in self.act.iter().enumerate() {
            sol.lambda[i] = self.y[k];
        }
        sol.z_l.fill(0.0);
        sol.z_u.fill(0.0);
        for (jf, &j) in self.xf.iter().enumerate() {
            sol.z_l[j] = self.zl[jf];
            sol.z_u[j] = self.zu[jf];
        }
        // fixed variables: multipliers closing grad f + J' lambda - z_l + z_u = 0
        if self.nf < self.n {
            for j in 0..self.n {
                if self.col_free[j] == NONE {
                    sol.z_l[j] = self.grad_full[j];
                }
            }
            for p in 0..jac_rows.len() {
                let j = jac_cols[p];
                if self.col_free[j] == NONE {
                    sol.z_l[j] += self.jac_vals[p] * sol.lambda[jac_rows[p]];
                }
            }
            for j in 0..self.n {
                if self.col_free[j] == NONE {
                    let r = sol.z_l[j];
                    sol.z_l[j] = r.max(0.0);
                    sol.z_u[j] = (-r).max(0.0);
                }
            }
        }
        sol.mu = self.mu;
        sol.constr_viol = self.constr_viol();
        sol.dual_inf = self.dual_inf();
    }

    /// Assembles the exact KKT matrix at the current iterate (the Hessian evaluated
    /// there, no regularisation, the barrier terms included) into the matrix's values;
    /// [`Ipm::final_matrix`] reads it until the next solve.
    pub fn assemble_exact_kkt(&mut self) {
        self.assemble(true, true, 0.0, 0.0);
    }

    /// Turns the exact KKT matrix of a scaled problem (objective times `sf`, row `i` times
    /// `d[i]`; `d` empty when no row is scaled) into that of the problem itself, at the
    /// same point and with the unscaled multipliers.
    ///
    /// The scaled problem's blocks are `sf (W + Sigma_x)`, `D J` and
    /// `-D^2 / (sf Sigma_s)` (its multipliers are `y_s = sf y / d`, so its Lagrangian is
    /// `sf` times the problem's and its slack barrier terms `sf Sigma_s / d^2`): with
    /// `P = diag(I, sf D^-1)`, `K = P K_s P / sf`, one factor per entry.
    pub fn unscale_exact_kkt(&mut self, sf: f64, d: &[f64]) {
        let nf = self.nf;
        let kkt = &mut self.kkt;
        let factor = |idx: usize| {
            if idx < nf {
                1.0
            } else if d.is_empty() {
                sf
            } else {
                sf / d[self.act[idx - nf]]
            }
        };
        for c in 0..kkt.dim {
            let fc = factor(c) / sf;
            for p in kkt.col_ptr[c]..kkt.col_ptr[c + 1] {
                kkt.values[p] *= fc * factor(kkt.row_idx[p]);
            }
        }
    }

    /// The matrix assembled by [`Ipm::assemble_exact_kkt`], with the free index of each
    /// variable and the active index of each row ([`NONE`] outside the system).
    pub fn final_matrix(&self) -> (KktMatrixRef<'_>, &[usize], &[usize]) {
        let matrix = KktMatrixRef {
            dim: self.kkt.dim,
            col_ptr: &self.kkt.col_ptr,
            row_idx: &self.kkt.row_idx,
            values: &self.kkt.values,
            free_variables: &self.xf,
            active_rows: &self.act,
        };
        (matrix, &self.col_free, &self.row_act)
    }
}
