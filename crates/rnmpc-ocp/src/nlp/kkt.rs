//! The sparse symmetric KKT matrix: pattern, index maps, values, and the refined solve,
//! over a [`LinearSolver`] backend ([`Ldlt`] by default).
//!
//! The reduced primal-dual matrix of dimension `nf + ma` (free variables, then active
//! constraint rows) is
//!
//! ```text
//!     K = [ W + Sigma_x + delta_w I        J'                     ]
//!         [ J                             -(D_s + delta_c I)      ]
//! ```
//!
//! stored as the **lower triangle** in compressed sparse columns. The pattern (diagonal,
//! Hessian entries, Jacobian entries) is built once, and the backend's symbolic analysis
//! with it; afterwards a caller writes values through the slot maps
//! ([`KktMatrix::hess_slot`], [`KktMatrix::jac_slot`], [`KktMatrix::diag_slot`]; duplicate
//! user entries share a slot and are summed), factorises (the backend reports the
//! inertia, which the inertia correction needs) and solves. The solve applies iterative
//! refinement on `K` itself: `x += K^-1 (b - K x)`.
//!
//! Pivot pairs (a variable with a structurally zero diagonal and an equality row through
//! it) are part of the pattern: the backend pivots each pair together where needed.

use super::ldlt::{FactorParts, Ldlt};
use super::linear_solver::{FactorOutcome, KktPattern, LinearSolver, Staged};
use super::types::SolverError;

/// Marker for "no slot" in the index maps.
pub(crate) const NONE: usize = usize::MAX;

/// The KKT matrix with its factorisation workspace (backend `S`).
pub(crate) struct KktMatrix<S: LinearSolver = Ldlt> {
    pub dim: usize,
    pub col_ptr: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub values: Vec<f64>,
    /// Slot of diagonal entry `i` (every diagonal entry is stored).
    pub diag_slot: Vec<usize>,
    /// Slot of each stated Hessian entry, or [`NONE`] when it touches a fixed variable.
    pub hess_slot: Vec<usize>,
    /// Slot of each stated Jacobian entry, or [`NONE`] when its row is inactive or its
    /// column is a fixed variable.
    pub jac_slot: Vec<usize>,
    factor: S,
    factored: bool,
    resid: Vec<f64>,
    corr: Vec<f64>,
}

impl<S: LinearSolver> std::fmt::Debug for KktMatrix<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KktMatrix")
            .field("dim", &self.dim)
            .field("nnz", &self.row_idx.len())
            .field("factor_nnz", &self.factor.factor_nnz())
            .finish()
    }
}

impl<S: LinearSolver> KktMatrix<S> {
    /// Builds the pattern. `hess` holds (row, col) of each Hessian entry in the reduced
    /// numbering (or `NONE`), `jac` holds (reduced row `nf + k`, column) likewise.
    ///
    /// `pivot_pairs` lists `(j, n_primal + k)`: a variable `j` and an equality row `k`
    /// with an entry in column `j`, eliminated next to each other and pivoted as one
    /// 2x2 block when the variable's own pivot is small (see the module docs). Pass `&[]`
    /// for none.
    pub fn new(
        dim: usize,
        n_primal: usize,
        hess: &[(usize, usize)],
        jac: &[(usize, usize)],
        pivot_pairs: &[(usize, usize)],
        stage: Option<(&[usize], Staged)>,
    ) -> Result<Self, SolverError> {
        // (col, row) pairs of the lower triangle
        let mut pairs: Vec<(usize, usize)> = Vec::with_capacity(dim + hess.len() + jac.len());
        for i in 0..dim {
            pairs.push((i, i));
        }
        let lower = |&(r, c): &(usize, usize)| {
            if r == NONE || c == NONE {
                None
            } else {
                Some((r.min(c), r.max(c)))
            }
        };
        pairs.extend(hess.iter().filter_map(lower));
        pairs.extend(jac.iter().filter_map(lower));
        pairs.sort_unstable();
        pairs.dedup();
        let mut col_ptr = vec![0usize; dim + 1];
        for &(c, _) in &pairs {
            col_ptr[c + 1] += 1;
        }
        for j in 0..dim {
            col_ptr[j + 1] += col_ptr[j];
        }
        let row_idx: Vec<usize> = pairs.iter().map(|&(_, r)| r).collect();
        let find = |r: usize, c: usize| -> usize {
            let (lo, hi) = (col_ptr[c], col_ptr[c + 1]);
            match row_idx[lo..hi].binary_search(&r) {
                Ok(p) => lo + p,
                Err(_) => NONE,
            }
        };
        let slot_of = |&(r, c): &(usize, usize)| {
            if r == NONE || c == NONE {
                NONE
            } else {
                find(r.max(c), r.min(c))
            }
        };
        let hess_slot: Vec<usize> = hess.iter().map(slot_of).collect();
        let jac_slot: Vec<usize> = jac.iter().map(slot_of).collect();
        let mut kkt = Self::from_pattern(dim, n_primal, col_ptr, row_idx, pivot_pairs, stage)?;
        kkt.hess_slot = hess_slot;
        kkt.jac_slot = jac_slot;
        Ok(kkt)
    }

    /// A matrix with the given lower-triangle pattern (compressed sparse columns, rows
    /// sorted, every diagonal entry present) and pivot pairs (as [`KktMatrix::new`]),
    /// without the Hessian and Jacobian slot maps: values are written wholesale.
    pub fn from_pattern(
        dim: usize,
        n_primal: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        pivot_pairs: &[(usize, usize)],
        stage: Option<(&[usize], Staged)>,
    ) -> Result<Self, SolverError> {
        let find = |r: usize, c: usize| -> usize {
            let (lo, hi) = (col_ptr[c], col_ptr[c + 1]);
            match row_idx[lo..hi].binary_search(&r) {
                Ok(p) => lo + p,
                Err(_) => NONE,
            }
        };
        let diag_slot: Vec<usize> = (0..dim).map(|i| find(i, i)).collect();
        if diag_slot.contains(&NONE) {
            return Err(SolverError::SymbolicFactorization(
                "a diagonal entry is missing from the KKT pattern".into(),
            ));
        }
        let nnz = row_idx.len();

        let mut partner = vec![NONE; dim];
        for &(j, i) in pivot_pairs {
            if j >= n_primal
                || i < n_primal
                || i >= dim
                || partner[j] != NONE
                || partner[i] != NONE
                || find(i, j) == NONE
            {
                return Err(SolverError::SymbolicFactorization(format!(
                    "invalid pivot pair ({j}, {i})"
                )));
            }
            partner[j] = i;
            partner[i] = j;
        }
        let factor = S::analyse(&KktPattern {
            dim,
            n_primal,
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            pivot_pairs,
            partner: &partner,
            stage: stage.map(|(s, _)| s),
            staged: stage.map_or(Staged::Blocks, |(_, b)| b),
        })?;
        Ok(Self {
            dim,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            diag_slot,
            hess_slot: Vec::new(),
            jac_slot: Vec::new(),
            factor,
            factored: false,
            resid: vec![0.0; dim],
            corr: vec![0.0; dim],
        })
    }

    /// Number of stored entries of the lower triangle of `K`.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// The backend.
    pub fn backend(&self) -> &S {
        &self.factor
    }

    /// The backend, mutable (tests drive it directly).
    #[cfg(test)]
    pub fn backend_mut(&mut self) -> &mut S {
        &mut self.factor
    }

    /// Number of stored entries of the factor.
    pub fn factor_nnz(&self) -> usize {
        self.factor.factor_nnz()
    }

    /// Numeric factorisation of the current values, and the inertia.
    pub fn factor(&mut self) -> FactorOutcome {
        self.factored = false;
        if self.values.iter().any(|v| !v.is_finite()) {
            return FactorOutcome::NonFinite;
        }
        let o = self.factor.factor(&self.values);
        self.factored = matches!(o, FactorOutcome::Ok(_));
        o
    }

    /// `sol <- K^-1 rhs` with the factor alone: no residual, no refinement (the mu
    /// oracles' probing directions). False when the factor is unusable.
    pub fn solve_unrefined(&mut self, rhs: &[f64], sol: &mut [f64]) -> bool {
        if !self.factored {
            return false;
        }
        sol.copy_from_slice(rhs);
        self.raw_solve(sol);
        true
    }

    fn raw_solve(&mut self, rhs: &mut [f64]) {
        self.factor.solve_in_place(rhs);
    }

    /// Solves `K x = b` (x overwrites `sol`) with up to `max_steps` refinement steps,
    /// stopping when the normwise backward error `||b - K x|| / (||b|| + || |K| |x| ||)`
    /// is at most `rel_tol` or stagnates.
    /// Returns that backward error (`inf` when the factor is unusable).
    pub fn solve_refined(
        &mut self,
        rhs: &[f64],
        sol: &mut [f64],
        max_steps: usize,
        rel_tol: f64,
    ) -> f64 {
        if !self.factored {
            return f64::INFINITY;
        }
        sol.copy_from_slice(rhs);
        self.raw_solve(sol);
        let mut rel = f64::INFINITY;
        let mut prev = f64::INFINITY;
        for step in 0..=max_steps {
            let mut resid = std::mem::take(&mut self.resid);
            let mut denom = std::mem::take(&mut self.corr);
            sym_lower_mul_with_abs(
                &self.col_ptr,
                &self.row_idx,
                &self.values,
                sol,
                &mut resid,
                &mut denom,
            );
            let (mut r_max, mut b_max, mut kx_max) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..resid.len() {
                let r = rhs[i] - resid[i];
                resid[i] = r;
                r_max = r_max.max(r.abs());
                b_max = b_max.max(rhs[i].abs());
                kx_max = kx_max.max(denom[i]);
            }
            let d = b_max + kx_max;
            rel = if d > 0.0 { r_max / d } else { r_max };
            if resid.iter().any(|v| v.is_nan()) {
                rel = f64::NAN;
            }
            if !rel.is_finite() {
                self.resid = resid;
                self.corr = denom;
                return f64::INFINITY;
            }
            if rel <= rel_tol || step == max_steps || (step > 0 && rel > 0.5 * prev) {
                self.resid = resid;
                self.corr = denom;
                break;
            }
            prev = rel;
            denom.copy_from_slice(&resid);
            self.resid = resid;
            self.raw_solve(&mut denom);
            for (s, c) in sol.iter_mut().zip(&denom) {
                *s += c;
            }
            self.corr = denom;
        }
        rel
    }
}

/// The `L D L^T` backend's factor, for the final KKT system's block solves.
impl KktMatrix<Ldlt> {
    /// The factor of the last successful [`KktMatrix::factor`], for solves outside this
    /// module (`None` unless factorised).
    pub fn factor_parts(&self) -> Option<FactorParts<'_>> {
        self.factored.then(|| self.factor.parts())
    }

    /// The symbolic structure of the factor: the elimination order `fwd` (node `fwd[i]`
    /// of `K` is eliminated `i`-th), its inverse, and the strict lower part of `L` by
    /// columns (`l_ptr`, `l_row`), in the eliminated numbering.
    pub fn factor_pattern(&self) -> (&[usize], &[usize], &[usize], &[usize]) {
        self.factor.pattern()
    }
}

/// The sparse symmetric indefinite `L D L^T` of the iteration, with pivot pairs, for a
/// matrix of a pattern of one's own: the final KKT system of the sensitivities
/// (`rnmpc-sens`) factorises its equilibrated copy of the solver's final matrix with it.
///
/// The pattern is the lower triangle in compressed sparse columns (rows sorted, every
/// diagonal entry present); rows `n_primal..dim` are constraint rows. Each pivot pair
/// `(j, i)` (`j < n_primal <= i`, an entry `(i, j)` in the pattern) is eliminated as one
/// node and pivoted as two 1x1 or one 2x2 block by Bunch and Kaufman's test (module
/// docs of the backend). The symbolic analysis (a constrained AMD order, the pattern of
/// `L`) is done once by [`PivotPairLdlt::analyse`]; [`PivotPairLdlt::factor`] then
/// factorises the values written into [`PivotPairLdlt::values_mut`] without allocating.
pub struct PivotPairLdlt {
    matrix: KktMatrix<Ldlt>,
}

impl std::fmt::Debug for PivotPairLdlt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.matrix.fmt(f)
    }
}

impl PivotPairLdlt {
    /// The symbolic analysis of the pattern with the pivot pairs `pivot_pairs`.
    ///
    /// # Errors
    /// [`SolverError::SymbolicFactorization`] when a diagonal entry is missing, a pair is
    /// invalid (not a primal node and a constraint node joined by an entry, or a node in
    /// two pairs) or the ordering fails.
    pub fn analyse(
        dim: usize,
        n_primal: usize,
        col_ptr: &[usize],
        row_idx: &[usize],
        pivot_pairs: &[(usize, usize)],
    ) -> Result<Self, SolverError> {
        if col_ptr.len() != dim + 1
            || col_ptr.windows(2).any(|w| w[0] > w[1])
            || col_ptr[dim] != row_idx.len()
            || row_idx.iter().any(|&r| r >= dim)
        {
            return Err(SolverError::SymbolicFactorization(
                "the pattern is not a compressed sparse column matrix of its dimension".into(),
            ));
        }
        Ok(Self {
            matrix: KktMatrix::from_pattern(
                dim,
                n_primal,
                col_ptr.to_vec(),
                row_idx.to_vec(),
                pivot_pairs,
                None,
            )?,
        })
    }

    /// The values of the pattern's entries (in its order), to be written before
    /// [`PivotPairLdlt::factor`].
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.matrix.values
    }

    /// The numeric factorisation of the current values: false when a value or a pivot is
    /// not finite or a pivot (1x1, or a 2x2 block's determinant) is zero.
    pub fn factor(&mut self) -> bool {
        matches!(self.matrix.factor(), FactorOutcome::Ok(_))
    }

    /// The factor of the last successful [`PivotPairLdlt::factor`] (`None` otherwise).
    pub fn parts(&self) -> Option<FactorParts<'_>> {
        self.matrix.factor_parts()
    }

    /// The elimination order: node `order[k]` of the matrix is eliminated `k`-th, and
    /// its inverse (`inverse[i]` is the position of node `i`).
    pub fn order(&self) -> (&[usize], &[usize]) {
        let (fwd, inv, _, _) = self.matrix.factor_pattern();
        (fwd, inv)
    }

    /// The pattern of `L`'s strict lower part by columns in the eliminated numbering
    /// (`l_ptr`, `l_row`; the values are [`FactorParts::l`] after a factorisation).
    pub fn l_pattern(&self) -> (&[usize], &[usize]) {
        let (_, _, l_ptr, l_row) = self.matrix.factor_pattern();
        (l_ptr, l_row)
    }
}

/// `out = A v` and `abs_out = |A| |v|` for a symmetric matrix given by its lower
/// triangle in CSC.
fn sym_lower_mul_with_abs(
    col_ptr: &[usize],
    row_idx: &[usize],
    values: &[f64],
    v: &[f64],
    out: &mut [f64],
    abs_out: &mut [f64],
) {
    out.fill(0.0);
    abs_out.fill(0.0);
    for j in 0..v.len() {
        let vj = v[j];
        let mut acc = 0.0;
        let mut acc_abs = 0.0;
        let (s, e) = (col_ptr[j], col_ptr[j + 1]);
        for (&i, &a) in row_idx[s..e].iter().zip(&values[s..e]) {
            out[i] += a * vj;
            abs_out[i] += (a * vj).abs();
            if i != j {
                acc += a * v[i];
                acc_abs += (a * v[i]).abs();
            }
        }
        out[j] += acc;
        abs_out[j] += acc_abs;
    }
}

/// `out = A v` for a symmetric matrix given by its lower triangle in CSC.
pub(crate) fn sym_lower_mul(
    col_ptr: &[usize],
    row_idx: &[usize],
    values: &[f64],
    v: &[f64],
    out: &mut [f64],
) {
    out.fill(0.0);
    for j in 0..v.len() {
        let vj = v[j];
        let mut acc = 0.0;
        for p in col_ptr[j]..col_ptr[j + 1] {
            let i = row_idx[p];
            let a = values[p];
            out[i] += a * vj;
            if i != j {
                acc += a * v[i];
            }
        }
        out[j] += acc;
    }
}

/// Max-norm of a slice.
pub(crate) fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::nlp::ldlt::PAIR_FIRST;
    use crate::nlp::linear_solver::Inertia;

    /// SplitMix64 numbers in `[-1, 1)`.
    pub(crate) fn rng(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// A random KKT matrix `[[H, J'], [J, -D]]` with a banded pattern: the factor's
    /// inertia against the dense eigenvalues, and the solve against the matrix.
    /// The full symmetric matrix of `kkt`'s lower triangle, row-major.
    pub(crate) fn dense_of<S: LinearSolver>(kkt: &KktMatrix<S>) -> Vec<f64> {
        let n = kkt.dim;
        let mut dense = vec![0.0; n * n];
        for c in 0..n {
            for p in kkt.col_ptr[c]..kkt.col_ptr[c + 1] {
                let r = kkt.row_idx[p];
                dense[r * n + c] += kkt.values[p];
                if r != c {
                    dense[c * n + r] += kkt.values[p];
                }
            }
        }
        dense
    }

    /// The inertia of the dense matrix of `kkt` (its eigenvalues' signs).
    pub(crate) fn dense_inertia<S: LinearSolver>(kkt: &KktMatrix<S>) -> Inertia {
        let dim = kkt.dim;
        let dense = dense_of(kkt);
        let m = faer::Mat::<f64>::from_fn(dim, dim, |i, j| dense[i * dim + j]);
        let ev = m.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
        Inertia {
            positive: ev.iter().filter(|v| **v > 0.0).count(),
            negative: ev.iter().filter(|v| **v < 0.0).count(),
        }
    }

    /// Solves with at most `steps` refinement steps: backward error below 1e-12 and the
    /// dense residual below 1e-9 per row.
    fn assert_solves(kkt: &mut KktMatrix, dense: &[f64], b: &[f64], steps: usize, trial: usize) {
        let n = b.len();
        let mut x = vec![0.0; n];
        let rel = kkt.solve_refined(b, &mut x, steps, 1e-15);
        assert!(rel < 1e-12, "trial {trial}: backward error {rel}");
        for i in 0..n {
            let r: f64 = (0..n).map(|j| dense[i * n + j] * x[j]).sum::<f64>() - b[i];
            assert!(
                r.abs() < 1e-9 * (1.0 + b[i].abs()),
                "trial {trial} row {i}: {r}"
            );
        }
    }

    #[test]
    fn factor_matches_dense_inertia_and_solves() {
        let mut st = 7u64;
        for trial in 0..20usize {
            let (nf, ma) = (12 + trial % 5, 5 + trial % 4);
            let n = nf + ma;
            let mut hess = Vec::new();
            for i in 0..nf {
                for j in i.saturating_sub(2)..=i {
                    if rng(&mut st) > -0.3 {
                        hess.push((i, j));
                    }
                }
            }
            let mut jac = Vec::new();
            for k in 0..ma {
                let c = (k * nf / ma) % nf;
                jac.push((nf + k, c));
                for _ in 0..3 {
                    let c2 = ((rng(&mut st) + 1.0) * 0.5 * nf as f64) as usize % nf;
                    jac.push((nf + k, c2));
                }
            }
            let mut kkt: KktMatrix = KktMatrix::new(n, nf, &hess, &jac, &[], None).unwrap();
            for v in kkt.values.iter_mut() {
                *v = rng(&mut st);
            }
            for i in 0..nf {
                kkt.values[kkt.diag_slot[i]] += 3.0 * rng(&mut st);
            }
            for k in 0..ma {
                kkt.values[kkt.diag_slot[nf + k]] = -0.1 * (1.0 + rng(&mut st));
            }
            let dense = dense_of(&kkt);
            let m = faer::Mat::<f64>::from_fn(n, n, |i, j| dense[i * n + j]);
            let ev = m.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
            let (pos, neg) = (
                ev.iter().filter(|v| **v > 0.0).count(),
                ev.iter().filter(|v| **v < 0.0).count(),
            );
            let FactorOutcome::Ok(inertia) = kkt.factor() else {
                panic!("trial {trial}: factorisation failed");
            };
            assert_eq!(
                (inertia.positive, inertia.negative),
                (pos, neg),
                "trial {trial}"
            );
            let b: Vec<f64> = (0..n).map(|_| rng(&mut st)).collect();
            assert_solves(&mut kkt, &dense, &b, 10, trial);
        }
    }

    /// Variables with a zero diagonal paired with equality rows (exact zero pivots for
    /// a pivot-free factorisation), some with a small and some with a large diagonal:
    /// the inertia and the solution match the dense matrix, both 1x1 and 2x2 choices
    /// are met.
    #[test]
    fn pivot_pairs_match_dense_inertia_and_solves() {
        let mut st = 11u64;
        let (mut blocks, mut singles) = (0usize, 0usize);
        for trial in 0..40usize {
            let (nf, ma) = (10 + trial % 6, 5 + trial % 4);
            let n = nf + ma;
            let npairs = 2 + trial % 3;
            // variables 0..npairs have no Hessian diagonal unless `trial` says so
            let heavy = trial % 4 == 3;
            let mut hess = Vec::new();
            for i in 0..nf {
                for j in i.saturating_sub(2)..=i {
                    if j == i && i < npairs && !heavy {
                        continue;
                    }
                    if j == i || rng(&mut st) > -0.3 {
                        hess.push((i, j));
                    }
                }
            }
            let mut jac = Vec::new();
            let mut pairs = Vec::new();
            for k in 0..ma {
                if k < npairs {
                    jac.push((nf + k, k));
                    pairs.push((k, nf + k));
                } else {
                    jac.push((nf + k, (k * nf / ma) % nf));
                }
                for _ in 0..3 {
                    let c2 = ((rng(&mut st) + 1.0) * 0.5 * nf as f64) as usize % nf;
                    jac.push((nf + k, c2));
                }
            }
            let mut kkt: KktMatrix = KktMatrix::new(n, nf, &hess, &jac, &pairs, None).unwrap();
            for &(j, i) in &pairs {
                assert!(kkt.factor.adjacent(j, i), "pair ({j}, {i})");
            }
            for v in kkt.values.iter_mut() {
                *v = rng(&mut st);
            }
            for i in 0..nf {
                kkt.values[kkt.diag_slot[i]] += if i < npairs {
                    if heavy { 50.0 } else { 0.0 }
                } else {
                    3.0 * rng(&mut st)
                };
            }
            for (p, &(r, c)) in jac.iter().enumerate() {
                if r - nf < npairs && c == r - nf {
                    kkt.values[kkt.jac_slot[p]] = 1.0 + 0.5 * rng(&mut st);
                }
            }
            for i in 0..npairs {
                kkt.values[kkt.diag_slot[i]] = if heavy { 50.0 } else { 0.0 };
            }
            for k in 0..ma {
                kkt.values[kkt.diag_slot[nf + k]] = if k < npairs {
                    0.0
                } else {
                    -0.1 * (1.0 + rng(&mut st))
                };
            }
            let dense = dense_of(&kkt);
            let m = faer::Mat::<f64>::from_fn(n, n, |i, j| dense[i * n + j]);
            let ev = m.self_adjoint_eigenvalues(faer::Side::Lower).unwrap();
            let (pos, neg) = (
                ev.iter().filter(|v| **v > 1e-12).count(),
                ev.iter().filter(|v| **v < -1e-12).count(),
            );
            if pos + neg < n {
                continue;
            }
            let FactorOutcome::Ok(inertia) = kkt.factor() else {
                panic!("trial {trial}: factorisation failed");
            };
            for t in 0..n {
                let (kind, block) = kkt.factor.position(t);
                if kind == PAIR_FIRST {
                    if block {
                        blocks += 1;
                    } else {
                        singles += 1;
                    }
                }
            }
            assert_eq!(
                (inertia.positive, inertia.negative),
                (pos, neg),
                "trial {trial}"
            );
            let b: Vec<f64> = (0..n).map(|_| rng(&mut st)).collect();
            // no refinement: the factorisation alone must be accurate
            assert_solves(&mut kkt, &dense, &b, 0, trial);
        }
        assert!(
            blocks > 10 && singles > 5,
            "blocks {blocks}, singles {singles}"
        );
    }

    #[test]
    fn a_zero_pivot_is_singular() {
        // [[0, 1], [1, 0]]: the first pivot is exactly zero without pivoting
        let mut kkt: KktMatrix = KktMatrix::new(2, 1, &[], &[(1, 0)], &[], None).unwrap();
        kkt.values.fill(0.0);
        kkt.values[kkt.jac_slot[0]] = 1.0;
        assert_eq!(kkt.factor(), FactorOutcome::Singular);
        let mut x = [0.0; 2];
        assert!(
            kkt.solve_refined(&[1.0, 1.0], &mut x, 3, 1e-14)
                .is_infinite()
        );
    }
}
