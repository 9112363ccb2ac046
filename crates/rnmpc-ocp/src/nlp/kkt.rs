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
//! The factorisation is a sparse up-looking `L D L^T` without pivoting (the algorithm of
//! CSparse's `cs_chol` and QDLDL) on faer's AMD ordering post-processed by
//! [`constrained_amd`], all symbolic work done once per structure: the permuted pattern
//! and the map from `K`'s slots into it, the elimination tree, every row pattern of `L`
//! (`ereach`) and the position of each `L_kj` in the column storage. A numeric
//! factorisation then only gathers `P K P'` column by column and runs the sparse
//! triangular solves of the up-looking recurrence: for row `k`, solve
//! `L_{1:k-1,1:k-1} D y = (P K P')_{1:k-1,k}` over the row's pattern,
//! `L_kj = y_j / d_j`, `d_k = (P K P')_kk - sum_j L_kj y_j`. No dynamic regularisation, so
//! the signs of `D` give the inertia of `K` (Sylvester); a zero or non-finite pivot is
//! reported as singular. The solve applies iterative refinement on `K` itself:
//! `x += K^-1 (b - K x)`.
//!
//! Pivot pairs (a variable with a structurally zero diagonal and an equality row through
//! it) are the one exception to "no pivoting": they sit next to each other in the order,
//! and at the pair's second row the Schur block `[[s11, s12], [s12, s22]]` is pivoted as
//! two 1x1 pivots when `|s11| >= alpha |s12|` (Bunch-Kaufman's `alpha`) and as one 2x2
//! block of `D` otherwise; a 2x2 block's inertia is read from its determinant
//! (`Factor::numeric`, `docs/solver.md`).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::amd;

use super::types::SolverError;

/// Marker for "no slot" in the index maps.
pub(crate) const NONE: usize = usize::MAX;

/// A factor position outside pivot pairs.
const SINGLE: u8 = 0;
/// The first position (the variable) of a pivot pair.
const PAIR_FIRST: u8 = 1;
/// The second position (the row) of a pivot pair.
const PAIR_SECOND: u8 = 2;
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
    factor: Factor,
    factored: bool,
    resid: Vec<f64>,
    corr: Vec<f64>,
    /// Values of the matrix used for residuals when `use_ref` is set (the factor may
    /// then belong to a slightly regularised copy).
    pub ref_values: Vec<f64>,
    /// Compute refinement residuals with `ref_values` instead of `values`.
    pub use_ref: bool,
    /// Use the componentwise backward error (final KKT system) instead of the normwise
    /// one (Newton steps) in [`KktMatrix::solve_refined`].
    pub componentwise: bool,
}

impl std::fmt::Debug for KktMatrix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KktMatrix")
            .field("dim", &self.dim)
            .field("nnz", &self.row_idx.len())
            .field("factor_nnz", &(self.factor.l.len() + self.dim))
            .finish()
    }
}

impl KktMatrix {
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
        let mut kkt = Self::from_pattern(dim, n_primal, col_ptr, row_idx, pivot_pairs)?;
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
        // AMD sees each pair as two nodes with the union of their adjacencies, the
        // pattern its 2x2 pivot produces
        let (amd_ptr, amd_idx) = if pivot_pairs.is_empty() {
            (col_ptr.clone(), row_idx.clone())
        } else {
            merged_pattern(dim, &col_ptr, &row_idx, &partner)
        };
        let sym_pattern = SymbolicSparseColMatRef::new_checked(dim, dim, &amd_ptr, None, &amd_idx);
        let (fwd, inv) = constrained_amd(sym_pattern, n_primal, &partner)?;
        let mut pair_first = vec![false; dim];
        for &(j, _) in pivot_pairs {
            pair_first[inv[j]] = true;
        }
        let factor = Factor::symbolic(dim, &col_ptr, &row_idx, fwd, inv, pair_first);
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
            ref_values: vec![0.0; nnz],
            use_ref: false,
            componentwise: false,
        })
    }

    /// Number of stored entries of the lower triangle of `K`.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Number of stored entries of the factor (`D` and the strict lower part of `L`).
    pub fn factor_nnz(&self) -> usize {
        self.factor.l.len() + self.dim
    }

    /// Makes the current values the reference matrix of the refinement and subtracts
    /// `eps` from the diagonal entries `first..dim` of the values to be factorised (the
    /// static regularisation of the constraint block, see the module docs).
    pub fn regularize_constraint_block(&mut self, first: usize, eps: f64) {
        self.ref_values.copy_from_slice(&self.values);
        self.use_ref = true;
        if eps > 0.0 {
            for i in first..self.dim {
                self.values[self.diag_slot[i]] -= eps;
            }
        }
    }

    /// Numeric `L D L^T` of the current values, and the inertia of `D`.
    pub fn factor(&mut self) -> FactorOutcome {
        self.factored = false;
        if self.values.iter().any(|v| !v.is_finite()) {
            return FactorOutcome::NonFinite;
        }
        let o = self.factor.numeric(&self.values);
        self.factored = matches!(o, FactorOutcome::Ok(_));
        o
    }

    /// The factor of the last successful [`KktMatrix::factor`], for solves outside this
    /// module (`None` unless factorised).
    pub fn factor_parts(&self) -> Option<FactorParts<'_>> {
        let f = &self.factor;
        self.factored.then_some(FactorParts {
            l_ptr: &f.l_ptr,
            l_row: &f.l_row,
            l: &f.l,
            d: &f.d,
            dinv: &f.dinv,
            kind: &f.kind,
            block: &f.block,
            off: &f.off,
        })
    }

    /// The symbolic structure of the factor: the elimination order `fwd` (node `fwd[i]`
    /// of `K` is eliminated `i`-th), its inverse, and the strict lower part of `L` by
    /// columns (`l_ptr`, `l_row`), in the eliminated numbering.
    pub fn factor_pattern(&self) -> (&[usize], &[usize], &[usize], &[usize]) {
        let f = &self.factor;
        (&f.fwd, &f.inv, &f.l_ptr, &f.l_row)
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
    /// stopping when the backward error is at most `rel_tol` or stagnates: componentwise,
    /// `max_i |b - K x|_i / (|b|_i + (|K| |x|)_i)`, when `componentwise` is set (the final
    /// KKT system), normwise `||b - K x|| / (||b|| + || |K| |x| ||)` otherwise. `K` is
    /// `ref_values` when `use_ref` is set, else the factorised `values`.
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
            if !self.componentwise {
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

/// A read-only view of a numeric factor `P K P' = L D L'` (see the module docs): `L`'s
/// strict lower part by columns in the eliminated numbering, and `D` with its 2x2
/// blocks.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FactorParts<'a> {
    /// Column `j` of `L` holds rows `l_row[l_ptr[j]..l_ptr[j + 1]]` (ascending, `> j`)
    /// with values `l[..]` alongside.
    pub l_ptr: &'a [usize],
    pub l_row: &'a [usize],
    pub l: &'a [f64],
    /// `D`'s diagonal, `1 / d_t` of its 1x1 pivots, and the pair state.
    pub d: &'a [f64],
    pub dinv: &'a [f64],
    kind: &'a [u8],
    block: &'a [bool],
    off: &'a [f64],
}

impl FactorParts<'_> {
    /// The 2x2 block `(d_t, e, d_{t+1})` of `D` that starts at position `t`, or `None`
    /// when `t` is a 1x1 pivot (or the second position of a block).
    pub fn block(&self, t: usize) -> Option<(f64, f64, f64)> {
        (self.kind[t] == PAIR_FIRST && self.block[t])
            .then(|| (self.d[t], self.off[t], self.d[t + 1]))
    }

    /// The 2x2 block `[[d_t, e], [e, d_{t+1}]]` of `D` that starts at position `t`, as
    /// its inverse `(i11, i12, i22)`, or `None` when `t` is a 1x1 pivot (or the second
    /// position of a block).
    pub fn block_inverse(&self, t: usize) -> Option<(f64, f64, f64)> {
        self.block(t).map(|(d1, e, d2)| {
            let det = d1 * d2 - e * e;
            (d2 / det, -e / det, d1 / det)
        })
    }
}

/// The symbolic and numeric `L D L^T` factor of `P K P'` (see the module docs).
#[derive(Debug, Clone)]
struct Factor {
    n: usize,
    /// `fwd[i]`: the node of `K` eliminated `i`-th; `inv` its inverse.
    fwd: Vec<usize>,
    inv: Vec<usize>,
    /// Upper triangle of `P K P'` by columns: rows and the slot of `K`'s values.
    up_ptr: Vec<usize>,
    up_row: Vec<usize>,
    up_src: Vec<usize>,
    /// Strict lower part of `L` by columns (rows ascending).
    l_ptr: Vec<usize>,
    l_row: Vec<usize>,
    l: Vec<f64>,
    /// Row patterns of `L` (columns ascending, a topological order of the elimination
    /// tree) and the position of each `L_kj` in `l`.
    rp_ptr: Vec<usize>,
    rp_col: Vec<usize>,
    rp_pos: Vec<usize>,
    d: Vec<f64>,
    /// `1 / d_j` of every 1x1 pivot, for the final system's block `D` solve (a
    /// multiplication across its columns). The factorisation itself and [`Factor`]'s
    /// own solve divide by `d_j`: using the reciprocal there changed rounding enough to
    /// flip two of the robust OCP's fragile cold starts (`solver_robust_ocp`, k0 = 32
    /// monotone and k0 = 72 adaptive) from solved to failed.
    dinv: Vec<f64>,
    /// [`SINGLE`] outside pairs, [`PAIR_FIRST`] / [`PAIR_SECOND`] for the positions
    /// `t, t + 1` of a pivot pair (variable, row).
    kind: Vec<u8>,
    /// `block[t]`: the pair at `t` was pivoted as the 2x2 block
    /// `[[d_t, off_t], [off_t, d_{t+1}]]` in the last factorisation (else as two 1x1).
    block: Vec<bool>,
    off: Vec<f64>,
    /// Dense work vector (zero between uses).
    x: Vec<f64>,
}

impl Factor {
    /// The symbolic factorisation of the lower-triangle pattern `(col_ptr, row_idx)`
    /// under the ordering `(fwd, inv)`.
    ///
    /// `pair_first[t]` marks a pivot pair at positions `t, t + 1` (adjacent in the
    /// ordering): a row whose pattern reaches `t + 1` also gets `t`, the fill that a 2x2
    /// pivot on the pair creates (`L_kt = -e y_{t+1} / det` even where `y_t = 0`).
    fn symbolic(
        n: usize,
        col_ptr: &[usize],
        row_idx: &[usize],
        fwd: Vec<usize>,
        inv: Vec<usize>,
        pair_first: Vec<bool>,
    ) -> Self {
        // upper triangle of P K P' by columns
        let mut up_ptr = vec![0usize; n + 1];
        for c in 0..n {
            for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
                let (i, j) = (inv[r], inv[c]);
                up_ptr[i.max(j) + 1] += 1;
            }
        }
        for k in 0..n {
            up_ptr[k + 1] += up_ptr[k];
        }
        let nnz = up_ptr[n];
        let (mut up_row, mut up_src) = (vec![0usize; nnz], vec![0usize; nnz]);
        let mut fill = up_ptr.clone();
        for c in 0..n {
            for p in col_ptr[c]..col_ptr[c + 1] {
                let (i, j) = (inv[row_idx[p]], inv[c]);
                let (row, col) = (i.min(j), i.max(j));
                up_row[fill[col]] = row;
                up_src[fill[col]] = p;
                fill[col] += 1;
            }
        }
        // elimination tree (Liu, with path compression through `ancestor`)
        let mut parent = vec![NONE; n];
        let mut ancestor = vec![NONE; n];
        for k in 0..n {
            for &i0 in &up_row[up_ptr[k]..up_ptr[k + 1]] {
                let mut i = i0;
                while i != NONE && i < k {
                    let next = ancestor[i];
                    ancestor[i] = k;
                    if next == NONE {
                        parent[i] = k;
                    }
                    i = next;
                }
            }
        }
        // row patterns (ereach): the etree paths from the entries of column k up to k
        let mut mark = vec![NONE; n];
        let mut rp_ptr = vec![0usize; n + 1];
        let mut rp_col: Vec<usize> = Vec::new();
        let mut col_count = vec![0usize; n];
        for k in 0..n {
            mark[k] = k;
            let start = rp_col.len();
            for &i0 in &up_row[up_ptr[k]..up_ptr[k + 1]] {
                let mut i = i0;
                while i != NONE && mark[i] != k {
                    mark[i] = k;
                    rp_col.push(i);
                    if i > 0 && pair_first[i - 1] && mark[i - 1] != k {
                        mark[i - 1] = k;
                        rp_col.push(i - 1);
                    }
                    i = parent[i];
                }
            }
            rp_col[start..].sort_unstable();
            for &j in &rp_col[start..] {
                col_count[j] += 1;
            }
            rp_ptr[k + 1] = rp_col.len();
        }
        let mut l_ptr = vec![0usize; n + 1];
        for j in 0..n {
            l_ptr[j + 1] = l_ptr[j] + col_count[j];
        }
        let mut next = l_ptr.clone();
        let mut l_row = vec![0usize; l_ptr[n]];
        let mut rp_pos = vec![0usize; rp_col.len()];
        for k in 0..n {
            for t in rp_ptr[k]..rp_ptr[k + 1] {
                let j = rp_col[t];
                l_row[next[j]] = k;
                rp_pos[t] = next[j];
                next[j] += 1;
            }
        }
        let nl = l_ptr[n];
        let mut kind = vec![SINGLE; n];
        for t in 0..n {
            if pair_first[t] {
                kind[t] = PAIR_FIRST;
                kind[t + 1] = PAIR_SECOND;
            }
        }
        Self {
            n,
            fwd,
            inv,
            up_ptr,
            up_row,
            up_src,
            l_ptr,
            l_row,
            l: vec![0.0; nl],
            rp_ptr,
            rp_col,
            rp_pos,
            d: vec![0.0; n],
            dinv: vec![0.0; n],
            kind,
            block: vec![false; n],
            off: vec![0.0; n],
            x: vec![0.0; n],
        }
    }

    /// The numeric factorisation of `K` given by its lower-triangle `values` (finite).
    ///
    /// A pivot pair at positions `(t, t + 1)` meets, at row `t + 1`, the Schur complement
    /// block `[[s11, s12], [s12, s22]]`; with Bunch and Kaufman's `alpha = (1 + sqrt 17)
    /// / 8` it is pivoted as two 1x1 pivots when `|s11| >= alpha |s12|` (`L_{t+1,t} =
    /// s12 / s11`), else as one 2x2 block (`L_{t+1,t} = 0`, `D` gets the block, and
    /// every later row's `[L_kt, L_k,t+1] = [y_t, y_{t+1}] D_b^-1`). The inertia of a
    /// block is read from its determinant.
    fn numeric(&mut self, values: &[f64]) -> FactorOutcome {
        const ALPHA: f64 = 0.640_388_203_202_208_4; // (1 + sqrt 17) / 8
        let mut inertia = Inertia::default();
        let x = &mut self.x;
        for k in 0..self.n {
            let (a, b) = (self.up_ptr[k], self.up_ptr[k + 1]);
            for (&r, &src) in self.up_row[a..b].iter().zip(&self.up_src[a..b]) {
                x[r] += values[src];
            }
            let mut dk = x[k];
            x[k] = 0.0;
            let second = self.kind[k] == PAIR_SECOND;
            // y_t of a 2x2 block met in this row, with the position of L_kt
            let mut held = (0.0, 0usize);
            let (a, b) = (self.rp_ptr[k], self.rp_ptr[k + 1]);
            for (&j, &pos) in self.rp_col[a..b].iter().zip(&self.rp_pos[a..b]) {
                let yj = x[j];
                x[j] = 0.0;
                let start = self.l_ptr[j];
                for (&r, &v) in self.l_row[start..pos].iter().zip(&self.l[start..pos]) {
                    x[r] -= v * yj;
                }
                if self.kind[j] == SINGLE {
                    let lkj = yj / self.d[j];
                    dk -= lkj * yj;
                    self.l[pos] = lkj;
                } else if second && j == k - 1 {
                    // the pair's own off-diagonal: choose the pivot
                    let s11 = self.d[j];
                    if s11.abs() >= ALPHA * yj.abs() {
                        self.block[j] = false;
                        if s11 == 0.0 {
                            x.fill(0.0);
                            return FactorOutcome::Singular;
                        }
                        if s11 > 0.0 {
                            inertia.positive += 1;
                        } else {
                            inertia.negative += 1;
                        }
                        self.dinv[j] = 1.0 / s11;
                        let lkj = yj / s11;
                        dk -= lkj * yj;
                        self.l[pos] = lkj;
                    } else {
                        self.block[j] = true;
                        self.off[j] = yj;
                        self.l[pos] = 0.0;
                    }
                } else if self.kind[j] == PAIR_FIRST && self.block[j] {
                    held = (yj, pos);
                } else if self.kind[j] == PAIR_SECOND && self.block[j - 1] {
                    let (yt, pt) = held;
                    let t = j - 1;
                    let (d1, d2, e) = (self.d[t], self.d[j], self.off[t]);
                    let det = d1 * d2 - e * e;
                    let lkt = (d2 * yt - e * yj) / det;
                    let lkj = (d1 * yj - e * yt) / det;
                    dk -= lkt * yt + lkj * yj;
                    self.l[pt] = lkt;
                    self.l[pos] = lkj;
                } else {
                    let lkj = yj / self.d[j];
                    dk -= lkj * yj;
                    self.l[pos] = lkj;
                }
            }
            self.d[k] = dk;
            if !dk.is_finite() {
                x.fill(0.0);
                return FactorOutcome::NonFinite;
            }
            if self.kind[k] == PAIR_FIRST {
                // decided at row k + 1
                continue;
            }
            if second && self.block[k - 1] {
                let (d1, e) = (self.d[k - 1], self.off[k - 1]);
                let det = d1 * dk - e * e;
                if !det.is_finite() {
                    x.fill(0.0);
                    return FactorOutcome::NonFinite;
                }
                if det < 0.0 {
                    inertia.positive += 1;
                    inertia.negative += 1;
                } else if det > 0.0 && d1 + dk > 0.0 {
                    inertia.positive += 2;
                } else if det > 0.0 && d1 + dk < 0.0 {
                    inertia.negative += 2;
                } else {
                    x.fill(0.0);
                    return FactorOutcome::Singular;
                }
                continue;
            }
            if dk > 0.0 {
                inertia.positive += 1;
            } else if dk < 0.0 {
                inertia.negative += 1;
            } else {
                x.fill(0.0);
                return FactorOutcome::Singular;
            }
            self.dinv[k] = 1.0 / dk;
        }
        FactorOutcome::Ok(inertia)
    }

    /// Solves `K v = rhs` in place with the factor of `P K P'`.
    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        let y = &mut self.x;
        for (i, &f) in self.fwd.iter().enumerate() {
            y[i] = rhs[f];
        }
        for j in 0..self.n {
            let yj = y[j];
            if yj != 0.0 {
                let (a, b) = (self.l_ptr[j], self.l_ptr[j + 1]);
                for (&r, &v) in self.l_row[a..b].iter().zip(&self.l[a..b]) {
                    y[r] -= v * yj;
                }
            }
        }
        let mut t = 0;
        while t < self.n {
            if self.kind[t] == PAIR_FIRST && self.block[t] {
                let (d1, d2, e) = (self.d[t], self.d[t + 1], self.off[t]);
                let det = d1 * d2 - e * e;
                let (a, b) = (y[t], y[t + 1]);
                y[t] = (d2 * a - e * b) / det;
                y[t + 1] = (d1 * b - e * a) / det;
                t += 2;
            } else {
                y[t] /= self.d[t];
                t += 1;
            }
        }
        for j in (0..self.n).rev() {
            let (a, b) = (self.l_ptr[j], self.l_ptr[j + 1]);
            let mut acc = y[j];
            for (&r, &v) in self.l_row[a..b].iter().zip(&self.l[a..b]) {
                acc -= v * y[r];
            }
            y[j] = acc;
        }
        for (i, &f) in self.fwd.iter().enumerate() {
            rhs[f] = y[i];
            y[i] = 0.0;
        }
        debug_assert_eq!(self.inv.len(), self.n);
    }
}

/// The lower-triangle pattern of `K` in which the two nodes of each pair (`partner`)
/// share the union of their adjacencies (and are adjacent to each other).
fn merged_pattern(
    n: usize,
    col_ptr: &[usize],
    row_idx: &[usize],
    partner: &[usize],
) -> (Vec<usize>, Vec<usize>) {
    // the node standing for a pair (its lower index) and the adjacency of each node
    let rep = |a: usize| {
        if partner[a] == NONE {
            a
        } else {
            a.min(partner[a])
        }
    };
    let mut edges: Vec<(usize, usize)> = Vec::with_capacity(2 * row_idx.len());
    for c in 0..n {
        for &r in &row_idx[col_ptr[c]..col_ptr[c + 1]] {
            let (u, v) = (rep(r), rep(c));
            // every node of u's group with every node of v's group
            for a in [u, partner.get(u).copied().unwrap_or(NONE)] {
                if a == NONE || (a != u && rep(a) != u) {
                    continue;
                }
                for b in [v, partner.get(v).copied().unwrap_or(NONE)] {
                    if b == NONE || (b != v && rep(b) != v) {
                        continue;
                    }
                    edges.push((a.min(b), a.max(b)));
                }
            }
        }
    }
    for a in 0..n {
        edges.push((a, a));
    }
    edges.sort_unstable();
    edges.dedup();
    let mut ptr = vec![0usize; n + 1];
    for &(c, _) in &edges {
        ptr[c + 1] += 1;
    }
    for j in 0..n {
        ptr[j + 1] += ptr[j];
    }
    (ptr, edges.into_iter().map(|(_, r)| r).collect())
}

/// AMD ordering of the KKT pattern, post-processed so that every constraint node
/// (index `>= n_primal`) is eliminated only when the constraint nodes eliminated so far,
/// itself included, can be matched to distinct variable nodes already eliminated
/// (augmenting paths in the bipartite Jacobian graph). The leading blocks of the permuted
/// matrix `[[H, J'], [J, -D]]` then have a structurally full-rank Jacobian part, so
/// `L D L^T` without pivoting meets no structurally zero pivot on an equality row
/// (without this, AMD eliminates such a row first and its pivot is exactly 0). A row
/// that cannot be matched (no variable, or structurally rank-deficient `J`) is emitted at
/// the end. Returns `(fwd, inv)`: `fwd[k]` is the node eliminated `k`-th.
fn constrained_amd(
    a: SymbolicSparseColMatRef<'_, usize>,
    n_primal: usize,
    partner: &[usize],
) -> Result<(Vec<usize>, Vec<usize>), SolverError> {
    let dim = a.nrows();
    let nnz = a.row_idx().len();
    let mut order = vec![0usize; dim];
    let mut order_inv = vec![0usize; dim];
    {
        let req = amd::order_maybe_unsorted_scratch::<usize>(dim, nnz);
        let mut mem = MemBuffer::try_new(req)
            .map_err(|_| SolverError::SymbolicFactorization("out of memory".into()))?;
        amd::order_maybe_unsorted(
            &mut order,
            &mut order_inv,
            a,
            amd::Control::default(),
            MemStack::new(&mut mem),
        )
        .map_err(|e| SolverError::SymbolicFactorization(format!("{e:?}")))?;
    }
    let ma = dim - n_primal;
    if ma == 0 {
        return Ok((order, order_inv));
    }
    let paired = |node: usize| partner[node] != NONE;
    // bipartite adjacency: constraint k <-> variable j
    let mut c_ptr = vec![0usize; ma + 1];
    let mut v_ptr = vec![0usize; n_primal + 1];
    for j in (0..n_primal).filter(|&j| !paired(j)) {
        for &r in &a.row_idx()[a.col_ptr()[j]..a.col_ptr()[j + 1]] {
            if r >= n_primal && !paired(r) {
                c_ptr[r - n_primal + 1] += 1;
                v_ptr[j + 1] += 1;
            }
        }
    }
    for k in 0..ma {
        c_ptr[k + 1] += c_ptr[k];
    }
    for j in 0..n_primal {
        v_ptr[j + 1] += v_ptr[j];
    }
    let mut c_adj = vec![0usize; c_ptr[ma]];
    let mut v_adj = vec![0usize; v_ptr[n_primal]];
    {
        let mut cf = c_ptr.clone();
        let mut vf = v_ptr.clone();
        for j in (0..n_primal).filter(|&j| !paired(j)) {
            for &r in &a.row_idx()[a.col_ptr()[j]..a.col_ptr()[j + 1]] {
                if r >= n_primal && !paired(r) {
                    let k = r - n_primal;
                    c_adj[cf[k]] = j;
                    cf[k] += 1;
                    v_adj[vf[j]] = k;
                    vf[j] += 1;
                }
            }
        }
    }
    let mut eliminated = vec![false; n_primal];
    let mut match_v = vec![NONE; n_primal]; // variable -> constraint
    let mut match_c = vec![NONE; ma]; // constraint -> variable
    let mut deferred = vec![false; ma];
    let mut mark = vec![usize::MAX; n_primal.max(ma)];
    let mut stamp = 0usize;
    let mut out = Vec::with_capacity(dim);
    // explicit stacks for the searches
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut parent_c = vec![NONE; ma];
    let mut queue: Vec<usize> = Vec::new();

    // augmenting path from constraint k to an unmatched eliminated variable (DFS)
    let augment_from = |k0: usize,
                        stamp: usize,
                        mark: &mut [usize],
                        match_v: &mut [usize],
                        match_c: &mut [usize],
                        eliminated: &[bool],
                        stack: &mut Vec<(usize, usize)>|
     -> bool {
        stack.clear();
        stack.push((k0, c_ptr[k0]));
        while let Some(top) = stack.last_mut() {
            let (k, p) = *top;
            if p == c_ptr[k + 1] {
                stack.pop();
                continue;
            }
            let j = c_adj[p];
            top.1 += 1;
            if !eliminated[j] || mark[j] == stamp {
                continue;
            }
            mark[j] = stamp;
            if match_v[j] == NONE {
                // augment along the stack: each constraint on it takes the variable
                // it last tried
                let mut jj = j;
                while let Some((kk, _)) = stack.pop() {
                    let prev = match_c[kk];
                    match_c[kk] = jj;
                    match_v[jj] = kk;
                    jj = prev;
                }
                return true;
            }
            stack.push((match_v[j], c_ptr[match_v[j]]));
        }
        false
    };

    for &node in &order {
        if paired(node) {
            // a pivot pair: variable then row, next to each other, outside the matching
            let j = node.min(partner[node]);
            if !eliminated[j] {
                eliminated[j] = true;
                out.push(j);
                out.push(partner[j]);
            }
        } else if node < n_primal {
            out.push(node);
            eliminated[node] = true;
            // a deferred constraint may now reach this free variable: BFS backwards
            stamp += 1;
            queue.clear();
            queue.push(node);
            mark[node] = stamp;
            let mut head = 0;
            let mut found = NONE;
            let mut via = NONE;
            'bfs: while head < queue.len() {
                let j = queue[head];
                head += 1;
                for &k in &v_adj[v_ptr[j]..v_ptr[j + 1]] {
                    if deferred[k] {
                        found = k;
                        via = j;
                        break 'bfs;
                    }
                    let u = match_c[k];
                    if u != NONE && u != j && mark[u] != stamp {
                        mark[u] = stamp;
                        parent_c[k] = j;
                        queue.push(u);
                    }
                }
            }
            if found != NONE {
                // k takes `via`; the constraint matched to `via` (if any) takes the
                // variable that led to it, and so on back to `node`
                let mut k = found;
                let mut j = via;
                loop {
                    let prev = match_v[j];
                    match_v[j] = k;
                    match_c[k] = j;
                    if prev == NONE {
                        break;
                    }
                    k = prev;
                    j = parent_c[k];
                }
                deferred[found] = false;
                out.push(n_primal + found);
            }
        } else {
            let k = node - n_primal;
            stamp += 1;
            if augment_from(
                k,
                stamp,
                &mut mark,
                &mut match_v,
                &mut match_c,
                &eliminated,
                &mut stack,
            ) {
                out.push(node);
            } else {
                deferred[k] = true;
            }
        }
    }
    for k in 0..ma {
        if deferred[k] {
            out.push(n_primal + k);
        }
    }
    debug_assert_eq!(out.len(), dim);
    let mut inv = vec![0usize; dim];
    for (p, &v) in out.iter().enumerate() {
        inv[v] = p;
    }
    Ok((out, inv))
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
mod tests {
    use super::*;

    /// SplitMix64 numbers in `[-1, 1)`.
    fn rng(state: &mut u64) -> f64 {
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
    fn dense_of(kkt: &KktMatrix) -> Vec<f64> {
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
            let mut kkt = KktMatrix::new(n, nf, &hess, &jac, &[]).unwrap();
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
            let mut kkt = KktMatrix::new(n, nf, &hess, &jac, &pairs).unwrap();
            for &(j, i) in &pairs {
                assert_eq!(kkt.factor.inv[j] + 1, kkt.factor.inv[i], "pair ({j}, {i})");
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
                if kkt.factor.kind[t] == PAIR_FIRST {
                    if kkt.factor.block[t] {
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
        let mut kkt = KktMatrix::new(2, 1, &[], &[(1, 0)], &[]).unwrap();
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
