//! The default backend of the KKT system: a sparse up-looking `L D L^T` without pivoting
//! (the algorithm of CSparse's `cs_chol` and QDLDL) on faer's AMD ordering post-processed
//! by [`constrained_amd`], all symbolic work done once per structure: the permuted pattern
//! and the map from `K`'s slots into it, the elimination tree, every row pattern of `L`
//! (`ereach`) and the position of each `L_kj` in the column storage. A numeric
//! factorisation then only gathers `P K P'` column by column and runs the sparse
//! triangular solves of the up-looking recurrence: for row `k`, solve
//! `L_{1:k-1,1:k-1} D y = (P K P')_{1:k-1,k}` over the row's pattern,
//! `L_kj = y_j / d_j`, `d_k = (P K P')_kk - sum_j L_kj y_j`. No dynamic regularisation, so
//! the signs of `D` give the inertia of `K` (Sylvester); a zero or non-finite pivot is
//! reported as singular.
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

use super::kkt::NONE;
use super::linear_solver::{FactorOutcome, Inertia, KktPattern, LinearSolver, solve_block};
use super::types::SolverError;

/// A factor position outside pivot pairs.
const SINGLE: u8 = 0;
/// The first position (the variable) of a pivot pair.
pub(crate) const PAIR_FIRST: u8 = 1;
/// The second position (the row) of a pivot pair.
const PAIR_SECOND: u8 = 2;

/// The sparse `L D L^T` with 1x1 and 2x2 pivots on the constrained AMD ordering.
#[derive(Debug)]
pub(crate) struct Ldlt {
    factor: Factor,
}

impl Ldlt {
    /// A view of the last numeric factor (valid after a successful factorisation).
    pub(crate) fn parts(&self) -> FactorParts<'_> {
        let f = &self.factor;
        FactorParts {
            l_ptr: &f.l_ptr,
            l_row: &f.l_row,
            l: &f.l,
            d: &f.d,
            dinv: &f.dinv,
            kind: &f.kind,
            block: &f.block,
            off: &f.off,
        }
    }

    /// The symbolic structure of the factor: the elimination order `fwd` (node `fwd[i]`
    /// of `K` is eliminated `i`-th), its inverse, and the strict lower part of `L` by
    /// columns (`l_ptr`, `l_row`), in the eliminated numbering.
    pub(crate) fn pattern(&self) -> (&[usize], &[usize], &[usize], &[usize]) {
        let f = &self.factor;
        (&f.fwd, &f.inv, &f.l_ptr, &f.l_row)
    }

    /// Whether the nodes `j` and `i` are adjacent in the elimination order, `j` first.
    #[cfg(test)]
    pub(crate) fn adjacent(&self, j: usize, i: usize) -> bool {
        self.factor.inv[j] + 1 == self.factor.inv[i]
    }

    /// The kind of position `t` of the order and whether it was pivoted as a 2x2 block.
    #[cfg(test)]
    pub(crate) fn position(&self, t: usize) -> (u8, bool) {
        (self.factor.kind[t], self.factor.block[t])
    }
}

impl LinearSolver for Ldlt {
    fn analyse(p: &KktPattern<'_>) -> Result<Self, SolverError> {
        let dim = p.dim;
        // AMD sees each pair as two nodes with the union of their adjacencies, the
        // pattern its 2x2 pivot produces
        let (amd_ptr, amd_idx) = if p.pivot_pairs.is_empty() {
            (p.col_ptr.to_vec(), p.row_idx.to_vec())
        } else {
            merged_pattern(dim, p.col_ptr, p.row_idx, p.partner)
        };
        let sym_pattern = SymbolicSparseColMatRef::new_checked(dim, dim, &amd_ptr, None, &amd_idx);
        let (fwd, inv) = constrained_amd(sym_pattern, p.n_primal, p.partner)?;
        let mut pair_first = vec![false; dim];
        for &(j, _) in p.pivot_pairs {
            pair_first[inv[j]] = true;
        }
        Ok(Self {
            factor: Factor::symbolic(dim, p.col_ptr, p.row_idx, fwd, inv, pair_first),
        })
    }

    fn factor(&mut self, values: &[f64]) -> FactorOutcome {
        self.factor.numeric(values)
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        self.factor.solve_in_place(rhs);
    }

    fn factor_nnz(&self) -> usize {
        self.factor.l.len() + self.factor.d.len()
    }
}

/// A read-only view of a numeric factor `P K P' = L D L'` (see the module docs): `L`'s
/// strict lower part by columns in the eliminated numbering, and `D` with its 2x2
/// blocks.
#[derive(Debug, Clone, Copy)]
pub struct FactorParts<'a> {
    /// Column pointers of `L`'s strict lower part: column `j` holds rows
    /// `l_row[l_ptr[j]..l_ptr[j + 1]]` (ascending, `> j`).
    pub l_ptr: &'a [usize],
    /// Row indices of `L`'s strict lower part.
    pub l_row: &'a [usize],
    /// Values of `L`'s strict lower part, alongside `l_row`.
    pub l: &'a [f64],
    /// `D`'s diagonal (both diagonal entries of a 2x2 block; see [`FactorParts::block`]).
    pub d: &'a [f64],
    /// `1 / d_t` of the 1x1 pivots (not meaningful inside 2x2 blocks).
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
                        if !inertia.count_single(s11) {
                            x.fill(0.0);
                            return FactorOutcome::Singular;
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
                if !inertia.count_block(det, d1 + dk) {
                    x.fill(0.0);
                    return FactorOutcome::Singular;
                }
                continue;
            }
            if !inertia.count_single(dk) {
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
                let (head, tail) = y.split_at_mut(t + 1);
                solve_block(
                    self.d[t],
                    self.d[t + 1],
                    self.off[t],
                    &mut head[t],
                    &mut tail[0],
                );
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
