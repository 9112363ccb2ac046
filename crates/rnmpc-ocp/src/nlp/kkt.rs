//! The sparse symmetric KKT matrix: pattern, index maps, LDL^T factorisation with inertia.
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
//! Hessian entries, Jacobian entries) is built once; afterwards a caller writes values
//! through the slot maps ([`KktMatrix::hess_slot`], [`KktMatrix::jac_slot`],
//! [`KktMatrix::diag_slot`]; duplicate user entries share a slot and are summed).
//!
//! The factorisation is faer's sparse `L D L^T` without pivoting across supernodes, on an
//! AMD ordering computed once. Dynamic regularisation is off, so the signs of `D` give the
//! inertia of `K` (Sylvester); a zero or non-finite pivot is reported as singular. The
//! solve applies iterative refinement on `K` itself: `x += K^-1 (b - K x)`.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::{LdltParams, LdltRegularization};
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LdltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky, supernodal::SupernodalLdltRef,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side, Spec};

use super::types::SolverError;

/// Marker for "no slot" in the index maps.
pub(crate) const NONE: usize = usize::MAX;

/// Inertia of a factorised matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Inertia {
    pub positive: usize,
    pub negative: usize,
}

/// Outcome of a numeric factorisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FactorOutcome {
    /// All pivots finite and non-zero.
    Ok(Inertia),
    /// A zero pivot was met (structurally or numerically singular in this ordering).
    Singular,
    /// A pivot was NaN or infinite.
    NonFinite,
}

/// The KKT matrix with its factorisation workspace.
pub(crate) struct KktMatrix {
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
    symbolic: SymbolicCholesky<usize>,
    l_values: Vec<f64>,
    mem: MemBuffer,
    factored: bool,
    resid: Vec<f64>,
    corr: Vec<f64>,
    /// Values of the matrix used for residuals when `use_ref` is set (the factor may
    /// then belong to a slightly regularised copy).
    pub ref_values: Vec<f64>,
    /// Compute refinement residuals with `ref_values` instead of `values`.
    pub use_ref: bool,
}

impl std::fmt::Debug for KktMatrix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KktMatrix")
            .field("dim", &self.dim)
            .field("nnz", &self.row_idx.len())
            .field("factor_nnz", &self.l_values.len())
            .finish()
    }
}

impl KktMatrix {
    /// Builds the pattern. `hess` holds (row, col) of each Hessian entry in the reduced
    /// numbering (or `NONE`), `jac` holds (reduced row `nf + k`, column) likewise.
    pub fn new(
        dim: usize,
        hess: &[(usize, usize)],
        jac: &[(usize, usize)],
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
        let diag_slot: Vec<usize> = (0..dim).map(|i| find(i, i)).collect();
        let hess_slot: Vec<usize> = hess.iter().map(slot_of).collect();
        let jac_slot: Vec<usize> = jac.iter().map(slot_of).collect();
        let nnz = row_idx.len();

        let sym_pattern = SymbolicSparseColMatRef::new_checked(dim, dim, &col_ptr, None, &row_idx);
        let symbolic = factorize_symbolic_cholesky(
            sym_pattern,
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| SolverError::SymbolicFactorization(format!("{e:?}")))?;
        let par = Par::Seq;
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(par, Spec::<LdltParams, f64>::default()),
            symbolic.solve_in_place_scratch::<f64>(1, par),
        ]);
        let mem = MemBuffer::try_new(req)
            .map_err(|_| SolverError::SymbolicFactorization("out of memory".into()))?;
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self {
            dim,
            col_ptr,
            row_idx,
            values: vec![0.0; nnz],
            diag_slot,
            hess_slot,
            jac_slot,
            symbolic,
            l_values,
            mem,
            factored: false,
            resid: vec![0.0; dim],
            corr: vec![0.0; dim],
            ref_values: vec![0.0; nnz],
            use_ref: false,
        })
    }

    /// Number of stored entries of the lower triangle of `K`.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Number of stored entries of the factor.
    pub fn factor_nnz(&self) -> usize {
        self.l_values.len()
    }

    /// Numeric `L D L^T` of the current values, and the inertia of `D`.
    pub fn factor(&mut self) -> FactorOutcome {
        self.factored = false;
        if self.values.iter().any(|v| !v.is_finite()) {
            return FactorOutcome::NonFinite;
        }
        // SAFETY-free: the pattern was validated by `new_checked` at construction.
        let pattern = SymbolicSparseColMatRef::new_checked(
            self.dim,
            self.dim,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let a = SparseColMatRef::new(pattern, &self.values);
        let stack = MemStack::new(&mut self.mem);
        let res = self.symbolic.factorize_numeric_ldlt::<f64>(
            &mut self.l_values,
            a,
            Side::Lower,
            LdltRegularization::default(),
            Par::Seq,
            stack,
            Spec::<LdltParams, f64>::default(),
        );
        if res.is_err() {
            return FactorOutcome::Singular;
        }
        let mut inertia = Inertia::default();
        let mut bad = false;
        let mut count = |d: f64| {
            if !d.is_finite() {
                bad = true;
            } else if d > 0.0 {
                inertia.positive += 1;
            } else if d < 0.0 {
                inertia.negative += 1;
            }
        };
        match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let cp = s.col_ptr();
                for k in 0..self.dim {
                    count(self.l_values[cp[k]]);
                }
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let r = SupernodalLdltRef::new(s, &self.l_values);
                for sn in 0..s.n_supernodes() {
                    let v = r.supernode(sn).val();
                    for j in 0..v.ncols() {
                        count(v[(j, j)]);
                    }
                }
            }
        }
        if bad {
            return FactorOutcome::NonFinite;
        }
        if inertia.positive + inertia.negative < self.dim {
            return FactorOutcome::Singular;
        }
        self.factored = true;
        FactorOutcome::Ok(inertia)
    }

    fn raw_solve(&mut self, rhs: &mut [f64]) {
        let f = LdltRef::new(&self.symbolic, &self.l_values);
        let n = rhs.len();
        let mat = MatMut::from_column_major_slice_mut(rhs, n, 1);
        let stack = MemStack::new(&mut self.mem);
        f.solve_in_place_with_conj(Conj::No, mat, Par::Seq, stack);
    }

    /// Solves `K x = b` (x overwrites `sol`) with up to `max_steps` refinement steps,
    /// stopping when the backward error is at most `rel_tol` or stagnates: componentwise,
    /// `max_i |b - K x|_i / (|b|_i + (|K| |x|)_i)`, when `use_ref` is set (the final KKT
    /// system), normwise `||b - K x|| / (||b|| + || |K| |x| ||)` otherwise.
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
            {
                let vals = if self.use_ref {
                    &self.ref_values
                } else {
                    &self.values
                };
                sym_lower_mul_with_abs(
                    &self.col_ptr,
                    &self.row_idx,
                    vals,
                    sol,
                    &mut resid,
                    &mut denom,
                );
            }
            rel = 0.0;
            let (mut r_max, mut b_max, mut kx_max) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..resid.len() {
                let r = rhs[i] - resid[i];
                resid[i] = r;
                let d = rhs[i].abs() + denom[i];
                let e = if d > 0.0 { r.abs() / d } else { r.abs() };
                if e > rel || e.is_nan() {
                    rel = e;
                }
                r_max = r_max.max(r.abs());
                b_max = b_max.max(rhs[i].abs());
                kx_max = kx_max.max(denom[i]);
            }
            if !self.use_ref {
                // normwise backward error for the iteration's Newton systems
                let d = b_max + kx_max;
                rel = if d > 0.0 { r_max / d } else { r_max };
                if resid.iter().any(|v| v.is_nan()) {
                    rel = f64::NAN;
                }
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
        for p in col_ptr[j]..col_ptr[j + 1] {
            let i = row_idx[p];
            let a = values[p];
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
