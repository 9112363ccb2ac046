//! The final KKT system for sensitivities: symmetric equilibration, the `L D L^T` of the
//! equilibrated matrix, and solves for many right-hand sides at once with iterative
//! refinement against the exact matrix.
//!
//! At the converged points of interest the exact matrix `K` (see [`super::Solver`]) has
//! entries from about `1e-4` to `1e17` (`Sigma_x = z / (x - x_l)` of active bounds, and
//! `1 / D_g` of inactive rows). It is equilibrated symmetrically by Ruiz sweeps,
//! `s_i <- s_i / sqrt(max_j |(S K S)_ij|)`, until every row maximum of `S K S` is within
//! `RUIZ_TOL` of 1, with each `s_i` rounded to a power of two, so that `S K S` is `K`
//! scaled *exactly* (no rounding). The system gets its own symbolic `L D L^T` (faer's AMD
//! ordering `P` of the pattern, built once per structure; fewer fill-ins than the
//! iteration's constrained ordering, whose purpose, no structurally zero pivot, the
//! regularisation below serves here): with `A = P S K S P'`,
//!
//! ```text
//!   A y = c,   c = P S b,   x = S P' y,       A = L D L'   (L unit lower triangular),
//! ```
//!
//! and the numeric factorisation replaces a pivot `|d| <= PIVOT_EPS` by
//! `sign(d) PIVOT_DELTA` (faer's dynamic regularisation), which is the factorisation of
//! `A + (PIVOT_DELTA - d) e_k e_k'` for each such pivot `k`. That happens where this
//! pivot-free order meets a (near) zero pivot: the covariance entries `Sigma_k` enter the
//! Lagrangian almost linearly, so their diagonal is about 0 next to equality rows with a
//! zero diagonal. On the robot's robust OCP the first solve then has a backward error of
//! about `6e-8` (`PIVOT_EPS = PIVOT_DELTA` from `1e-12` to `1e-6` gave `1e-4` to `1.5e-7`;
//! `1e-8` was best) and one refinement step brings it to about `1e-15`. Iterative refinement with the exact `A` removes the perturbation,
//!
//! ```text
//!   y <- y + (L D L')^-1 (c - A y),
//! ```
//!
//! and the accuracy reported is the normwise backward error of the equilibrated system,
//!
//! ```text
//!   omega = ||c - A y||_inf / (||c||_inf + ||A||_inf ||y||_inf)
//!         = ||S (b - K x)|| / (||S b|| + ||S K S|| ||S^-1 x||),
//! ```
//!
//! per column, which neither hides behind the `1e17` entries (the normwise error with
//! `||K||` would be tiny for any `x`) nor is 1 for rows whose solution entries round to
//! zero next to a `1e17` diagonal (as the componentwise error is).
//!
//! Right-hand sides are row-major (`dim x ncols`, row `i` contiguous) and stored
//! internally with a stride padded to a multiple of 8. Every kernel is a gather
//! `row_i <- base_i - sum_j a_ij row_j` (forward solve with the rows of `L`, backward
//! solve with its columns, the residual with the rows of `A`) over chunks of up to 32
//! columns held in registers, dispatched by `pulp` to the widest vector instructions of
//! the machine (FMA where available). A supernodal factor is solved by faer instead.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::ldlt::factor::{LdltParams, LdltRegularization};
use faer::sparse::linalg::cholesky::supernodal::SupernodalLdltRef;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side, Spec};
use pulp::{Simd, WithSimd};

use super::kkt::KktMatrix;

/// Upper bound on the Ruiz sweeps (they stop once every row maximum is within
/// `RUIZ_TOL` of 1; the previous call's scaling is the starting point).
const RUIZ_SWEEPS: usize = 12;
/// Stop the Ruiz sweeps when `|1 - max_j |(S K S)_ij|| <= RUIZ_TOL` for every row (the
/// scaling is then rounded to powers of two, a factor `sqrt(2)` at most either way).
const RUIZ_TOL: f64 = 0.1;
/// Pivots of the equilibrated matrix at most this large in magnitude are replaced ...
const PIVOT_EPS: f64 = 1e-8;
/// ... by this value (sign kept).
const PIVOT_DELTA: f64 = 1e-8;

/// The equilibration, the factor and the solve buffers of the final KKT system.
#[derive(Default)]
pub(crate) struct FinalSystem {
    /// The symmetric scaling `s` (length `dim`, powers of two).
    scale: Vec<f64>,
    /// The Ruiz iterate before rounding (the next call's starting point).
    ruiz: Vec<f64>,
    /// `||A||_inf`, the largest absolute row sum of the equilibrated matrix.
    norm: f64,
    /// Row maxima during the Ruiz sweeps (length `dim`).
    rowmax: Vec<f64>,
    /// The symbolic `L D L^T` of the pattern of `K` (AMD ordering), built once per
    /// structure (`None` if that failed).
    symbolic: Option<SymbolicCholesky<usize>>,
    /// The fill-reducing order: node `perm[k]` of `K` is eliminated `k`-th.
    perm: Vec<usize>,
    /// `L D L^T` values of `A`.
    l_values: Vec<f64>,
    /// Whether `l_values` holds a usable factor.
    factored: bool,
    /// Scratch of the numeric factorisation and of faer's supernodal solve, and the
    /// number of right-hand sides it is sized for.
    mem: Option<(MemBuffer, usize)>,
    /// Rows of the strict lower triangle of `L`: `(column, position in l_values)`.
    l_row_ptr: Vec<usize>,
    l_row_col: Vec<usize>,
    l_row_pos: Vec<usize>,
    /// Their values (gathered after each factorisation).
    l_row_val: Vec<f64>,
    /// Rows of the full permuted `A`: `(permuted column, position in the values of K)`.
    a_row_ptr: Vec<usize>,
    a_row_col: Vec<usize>,
    a_row_pos: Vec<usize>,
    /// Their equilibrated values.
    a_row_val: Vec<f64>,
    /// `c`, `y`, the residual, the correction (`dim x ld`), and a column-major copy for
    /// the supernodal solve.
    rhs: Vec<f64>,
    sol: Vec<f64>,
    resid: Vec<f64>,
    corr: Vec<f64>,
    colmajor: Vec<f64>,
    /// Per-column norms `||r||`, `||c||`, `||y||`, and a per-column flag of non-finite
    /// entries (0 while all are finite).
    col_r: Vec<f64>,
    col_c: Vec<f64>,
    col_y: Vec<f64>,
    col_bad: Vec<f64>,
}

impl std::fmt::Debug for FinalSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FinalSystem")
            .field("dim", &self.scale.len())
            .field("norm", &self.norm)
            .field("factored", &self.factored)
            .finish()
    }
}

/// `v` with at least `len` entries (allocates only when it grows).
fn fit(v: &mut Vec<f64>, len: usize) {
    if v.len() < len {
        v.resize(len, 0.0);
    }
}

/// The power of two nearest to `v` in the log (1 unless `v` is positive and normal).
fn pow2(v: f64) -> f64 {
    if !(v.is_normal() && v > 0.0) {
        return 1.0;
    }
    let bits = v.to_bits();
    let exponent = bits >> 52;
    let mantissa = f64::from_bits((1023 << 52) | (bits & ((1 << 52) - 1)));
    let up = u64::from(mantissa >= std::f64::consts::SQRT_2);
    f64::from_bits((exponent + up) << 52)
}

/// The rows of the strict lower part of a CSC lower-triangular pattern:
/// `(row_ptr, col, pos)` with `pos` the position in the CSC values.
fn csc_rows(
    col_ptr: &[usize],
    row_idx: &[usize],
    row_ptr: &mut Vec<usize>,
    col: &mut Vec<usize>,
    pos: &mut Vec<usize>,
) {
    let dim = col_ptr.len() - 1;
    row_ptr.clear();
    row_ptr.resize(dim + 1, 0);
    for c in 0..dim {
        for p in col_ptr[c]..col_ptr[c + 1] {
            if row_idx[p] != c {
                row_ptr[row_idx[p] + 1] += 1;
            }
        }
    }
    for i in 0..dim {
        row_ptr[i + 1] += row_ptr[i];
    }
    let mut next = row_ptr[..dim].to_vec();
    col.clear();
    col.resize(row_ptr[dim], 0);
    pos.clear();
    pos.resize(row_ptr[dim], 0);
    for c in 0..dim {
        for p in col_ptr[c]..col_ptr[c + 1] {
            let r = row_idx[p];
            if r != c {
                col[next[r]] = c;
                pos[next[r]] = p;
                next[r] += 1;
            }
        }
    }
}

/// `dst[c0..c0 + W] = scale * base[c0..c0 + W] - sum_t coef[t] src[(cols[t] - off) ld + c0..]`
/// (`base` is `dst` itself when `None`), accumulated in registers.
#[allow(clippy::too_many_arguments)] // one kernel, its operands
#[inline(always)]
fn chunk<S: Simd, const W: usize>(
    c0: usize,
    dst: &mut [f64],
    base: Option<&[f64]>,
    scale: f64,
    src: &[f64],
    ld: usize,
    off: usize,
    cols: &[usize],
    coefs: &[f64],
) {
    let mut acc = [0.0f64; W];
    let b = base.unwrap_or(&*dst);
    for q in 0..W {
        acc[q] = scale * b[c0 + q];
    }
    for (&j, &l) in cols.iter().zip(coefs) {
        let start = (j - off) * ld + c0;
        let s = &src[start..start + W];
        for q in 0..W {
            acc[q] = if S::IS_SCALAR {
                acc[q] - l * s[q]
            } else {
                s[q].mul_add(-l, acc[q])
            };
        }
    }
    dst[c0..c0 + W].copy_from_slice(&acc);
}

/// [`chunk`] over a whole row of `ld` (a multiple of 8) columns.
#[allow(clippy::too_many_arguments)] // one kernel, its operands
#[inline(always)]
fn gather<S: Simd>(
    dst: &mut [f64],
    base: Option<&[f64]>,
    scale: f64,
    src: &[f64],
    ld: usize,
    off: usize,
    cols: &[usize],
    coefs: &[f64],
) {
    let mut c0 = 0;
    while c0 + 32 <= ld {
        chunk::<S, 32>(c0, dst, base, scale, src, ld, off, cols, coefs);
        c0 += 32;
    }
    if c0 + 16 <= ld {
        chunk::<S, 16>(c0, dst, base, scale, src, ld, off, cols, coefs);
        c0 += 16;
    }
    while c0 + 8 <= ld {
        chunk::<S, 8>(c0, dst, base, scale, src, ld, off, cols, coefs);
        c0 += 8;
    }
}

/// `work <- (L D L')^-1 src` on `ld`-strided rows: the forward solve by the rows of
/// `L` (reading `src`, writing `work`), the backward solve (with `D^-1`) by its columns.
struct TriangularSolves<'a> {
    l_row_ptr: &'a [usize],
    l_row_col: &'a [usize],
    l_row_val: &'a [f64],
    col_ptr: &'a [usize],
    row_idx: &'a [usize],
    values: &'a [f64],
    src: &'a [f64],
    work: &'a mut [f64],
    ld: usize,
}

impl WithSimd for TriangularSolves<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Self {
            l_row_ptr,
            l_row_col,
            l_row_val,
            col_ptr: cp,
            row_idx: ri,
            values: lv,
            src,
            work,
            ld,
        } = self;
        let dim = cp.len() - 1;
        for i in 0..dim {
            let (head, tail) = work.split_at_mut(i * ld);
            let range = l_row_ptr[i]..l_row_ptr[i + 1];
            let base = &src[i * ld..(i + 1) * ld];
            if range.is_empty() {
                tail[..ld].copy_from_slice(base);
            } else {
                let (cols, coefs) = (&l_row_col[range.clone()], &l_row_val[range]);
                gather::<S>(&mut tail[..ld], Some(base), 1.0, head, ld, 0, cols, coefs);
            }
        }
        for k in (0..dim).rev() {
            let (head, tail) = work.split_at_mut((k + 1) * ld);
            let range = cp[k] + 1..cp[k + 1];
            let (cols, coefs) = (&ri[range.clone()], &lv[range]);
            let inv = 1.0 / lv[cp[k]];
            gather::<S>(&mut head[k * ld..], None, inv, tail, ld, k + 1, cols, coefs);
        }
    }
}

/// `resid = c - A y` on `ld`-strided rows, `A` by its full rows.
struct Residual<'a> {
    a_row_ptr: &'a [usize],
    a_row_col: &'a [usize],
    a_row_val: &'a [f64],
    c: &'a [f64],
    y: &'a [f64],
    resid: &'a mut [f64],
    ld: usize,
}

impl WithSimd for Residual<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let ld = self.ld;
        for i in 0..self.a_row_ptr.len() - 1 {
            let range = self.a_row_ptr[i]..self.a_row_ptr[i + 1];
            let (cols, coefs) = (&self.a_row_col[range.clone()], &self.a_row_val[range]);
            let row = i * ld..(i + 1) * ld;
            gather::<S>(
                &mut self.resid[row.clone()],
                Some(&self.c[row]),
                1.0,
                self.y,
                ld,
                0,
                cols,
                coefs,
            );
        }
    }
}

impl FinalSystem {
    /// Updates the Ruiz scaling for the exact matrix `kkt.ref_values` (starting from the
    /// previous call's) and writes `S K S` into `kkt.values`.
    fn equilibrate(&mut self, kkt: &mut KktMatrix) {
        let dim = kkt.dim;
        let (cp, ri, vals) = (&kkt.col_ptr, &kkt.row_idx, &kkt.ref_values);
        for _ in 0..RUIZ_SWEEPS {
            self.rowmax.fill(0.0);
            for c in 0..dim {
                let sc = self.ruiz[c];
                for p in cp[c]..cp[c + 1] {
                    let r = ri[p];
                    let v = (self.ruiz[r] * vals[p] * sc).abs();
                    self.rowmax[r] = self.rowmax[r].max(v);
                    self.rowmax[c] = self.rowmax[c].max(v);
                }
            }
            let mut done = true;
            for (s, &m) in self.ruiz.iter_mut().zip(&self.rowmax) {
                if m > 0.0 && m.is_finite() && (1.0 - m).abs() > RUIZ_TOL {
                    done = false;
                    *s /= m.sqrt();
                }
            }
            if done {
                break;
            }
        }
        for (s, &r) in self.scale.iter_mut().zip(&self.ruiz) {
            *s = pow2(r);
        }
        self.norm = 0.0;
        self.rowmax.fill(0.0);
        for c in 0..dim {
            let sc = self.scale[c];
            for p in cp[c]..cp[c + 1] {
                let r = ri[p];
                let v = self.scale[r] * vals[p] * sc;
                kkt.values[p] = v;
                self.rowmax[r] += v.abs();
                if r != c {
                    self.rowmax[c] += v.abs();
                }
            }
        }
        self.norm = self.rowmax.iter().fold(0.0f64, |a, &v| a.max(v));
    }

    /// Scratch for the factorisation and for solves of `nc` columns (allocates only when
    /// it grows). False when it cannot be allocated.
    fn ensure_mem(&mut self, nc: usize) -> bool {
        if self.mem.as_ref().is_some_and(|(_, cols)| *cols >= nc) {
            return true;
        }
        let Some(symbolic) = self.symbolic.as_ref() else {
            return false;
        };
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_ldlt_scratch::<f64>(
                Par::Seq,
                Spec::<LdltParams, f64>::default(),
            ),
            symbolic.solve_in_place_scratch::<f64>(nc, Par::Seq),
        ]);
        match MemBuffer::try_new(req) {
            Ok(m) => {
                self.mem = Some((m, nc));
                true
            }
            Err(_) => false,
        }
    }

    /// The workspace for the structure of `kkt` (the solver builds a new one when its
    /// structure changes): the rows of `L` and of the permuted `A`, the factor, and the
    /// buffers of a one-column solve, so that [`Solver::solve_kkt`] does not allocate.
    ///
    /// [`Solver::solve_kkt`]: super::Solver::solve_kkt
    pub fn new(kkt: &KktMatrix) -> Self {
        let mut sys = Self::default();
        let dim = kkt.dim;
        let pattern =
            SymbolicSparseColMatRef::new_checked(dim, dim, &kkt.col_ptr, None, &kkt.row_idx);
        let Ok(symbolic) = factorize_symbolic_cholesky(
            pattern,
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        ) else {
            return sys;
        };
        if let SymbolicCholeskyRaw::Simplicial(sym) = symbolic.raw() {
            csc_rows(
                sym.col_ptr(),
                sym.row_idx(),
                &mut sys.l_row_ptr,
                &mut sys.l_row_col,
                &mut sys.l_row_pos,
            );
            sys.l_row_val = vec![0.0; sys.l_row_pos.len()];
        }
        // Full rows of A = P K P' in permuted numbering: entry (r, c) of K (lower,
        // r >= c) is (inv[r], inv[c]) and its mirror.
        let (fwd, inv): (Vec<usize>, Vec<usize>) = match symbolic.perm() {
            Some(p) => (p.arrays().0.to_vec(), p.arrays().1.to_vec()),
            None => ((0..dim).collect(), (0..dim).collect()),
        };
        sys.perm = fwd;
        let ptr = &mut sys.a_row_ptr;
        ptr.resize(dim + 1, 0);
        for c in 0..dim {
            for p in kkt.col_ptr[c]..kkt.col_ptr[c + 1] {
                let r = kkt.row_idx[p];
                ptr[inv[r] + 1] += 1;
                if r != c {
                    ptr[inv[c] + 1] += 1;
                }
            }
        }
        for i in 0..dim {
            ptr[i + 1] += ptr[i];
        }
        let mut next = ptr[..dim].to_vec();
        let len = ptr[dim];
        sys.a_row_col = vec![0; len];
        sys.a_row_pos = vec![0; len];
        sys.a_row_val = vec![0.0; len];
        for c in 0..dim {
            for p in kkt.col_ptr[c]..kkt.col_ptr[c + 1] {
                let r = kkt.row_idx[p];
                let (pr, pc) = (inv[r], inv[c]);
                sys.a_row_col[next[pr]] = pc;
                sys.a_row_pos[next[pr]] = p;
                next[pr] += 1;
                if r != c {
                    sys.a_row_col[next[pc]] = pr;
                    sys.a_row_pos[next[pc]] = p;
                    next[pc] += 1;
                }
            }
        }
        sys.l_values = vec![0.0; symbolic.len_val()];
        sys.symbolic = Some(symbolic);
        sys.scale = vec![1.0; dim];
        sys.ruiz = vec![1.0; dim];
        sys.rowmax = vec![0.0; dim];
        for v in [&mut sys.rhs, &mut sys.sol, &mut sys.resid, &mut sys.corr] {
            *v = vec![0.0; dim * 8];
        }
        for v in [
            &mut sys.col_r,
            &mut sys.col_c,
            &mut sys.col_y,
            &mut sys.col_bad,
        ] {
            *v = vec![0.0; 8];
        }
        sys.ensure_mem(1);
        sys
    }

    /// Equilibrates the exact matrix (`kkt.ref_values`) into `kkt.values` and factorises
    /// it with dynamic regularisation (module docs). False when a value or a pivot is
    /// not finite.
    pub fn factor(&mut self, kkt: &mut KktMatrix) -> bool {
        self.factored = false;
        if kkt.ref_values.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.equilibrate(kkt);
        if !self.ensure_mem(1) {
            return false;
        }
        let Some(symbolic) = self.symbolic.as_ref() else {
            return false;
        };
        if self.l_values.len() != symbolic.len_val() {
            return false;
        }
        let Some((mem, _)) = self.mem.as_mut() else {
            return false;
        };
        let pattern = SymbolicSparseColMatRef::new_checked(
            kkt.dim,
            kkt.dim,
            &kkt.col_ptr,
            None,
            &kkt.row_idx,
        );
        let res = symbolic.factorize_numeric_ldlt::<f64>(
            &mut self.l_values,
            SparseColMatRef::new(pattern, &kkt.values),
            Side::Lower,
            LdltRegularization {
                dynamic_regularization_signs: None,
                dynamic_regularization_delta: PIVOT_DELTA,
                dynamic_regularization_epsilon: PIVOT_EPS,
            },
            Par::Seq,
            MemStack::new(mem),
            Spec::<LdltParams, f64>::default(),
        );
        if res.is_err() || self.l_values.iter().any(|v| !v.is_finite()) {
            return false;
        }
        for (v, &p) in self.l_row_val.iter_mut().zip(&self.l_row_pos) {
            *v = self.l_values[p];
        }
        for (v, &p) in self.a_row_val.iter_mut().zip(&self.a_row_pos) {
            *v = kkt.values[p];
        }
        self.factored = true;
        true
    }

    /// `y <- (L D L')^-1 c` or `corr <- (L D L')^-1 resid` (`dim x ld`, ld-strided, `nc`
    /// live columns).
    fn apply(&mut self, kkt: &KktMatrix, which: Buffer, ld: usize, nc: usize) {
        let Some(symbolic) = self.symbolic.as_ref() else {
            return;
        };
        let dim = kkt.dim;
        let (src, work) = match which {
            Buffer::Sol => (&self.rhs[..dim * ld], &mut self.sol[..dim * ld]),
            Buffer::Corr => (&self.resid[..dim * ld], &mut self.corr[..dim * ld]),
        };
        match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(sym) => {
                pulp::Arch::new().dispatch(TriangularSolves {
                    l_row_ptr: &self.l_row_ptr,
                    l_row_col: &self.l_row_col,
                    l_row_val: &self.l_row_val,
                    col_ptr: sym.col_ptr(),
                    row_idx: sym.row_idx(),
                    values: &self.l_values,
                    src,
                    work,
                    ld,
                });
            }
            SymbolicCholeskyRaw::Supernodal(sym) => {
                let Some((mem, _)) = self.mem.as_mut() else {
                    return;
                };
                fit(&mut self.colmajor, dim * nc);
                let cm = &mut self.colmajor[..dim * nc];
                for i in 0..dim {
                    for j in 0..nc {
                        cm[j * dim + i] = src[i * ld + j];
                    }
                }
                SupernodalLdltRef::new(sym, &self.l_values).solve_in_place_with_conj(
                    Conj::No,
                    MatMut::from_column_major_slice_mut(cm, dim, nc),
                    Par::Seq,
                    MemStack::new(mem),
                );
                for i in 0..dim {
                    for j in 0..nc {
                        work[i * ld + j] = cm[j * dim + i];
                    }
                }
            }
        }
    }

    /// `resid = c - A y` and the worst backward error over the `nc` columns
    /// (`col_c` holds the column maxima of `|c|`).
    fn residual(&mut self, dim: usize, ld: usize, nc: usize) -> f64 {
        pulp::Arch::new().dispatch(Residual {
            a_row_ptr: &self.a_row_ptr,
            a_row_col: &self.a_row_col,
            a_row_val: &self.a_row_val,
            c: &self.rhs[..dim * ld],
            y: &self.sol[..dim * ld],
            resid: &mut self.resid[..dim * ld],
            ld,
        });
        // Column maxima of |r| and |y| over all ld lanes (the padding is zero), lane by
        // lane so that the loop vectorises; `bad` turns non-finite on a NaN or infinity.
        let (cr, cy, bad) = (
            &mut self.col_r[..ld],
            &mut self.col_y[..ld],
            &mut self.col_bad[..ld],
        );
        cr.fill(0.0);
        cy.fill(0.0);
        bad.fill(0.0);
        for i in 0..dim {
            let (r, y) = (
                &self.resid[i * ld..(i + 1) * ld],
                &self.sol[i * ld..(i + 1) * ld],
            );
            for j in 0..ld {
                let (a, b) = (r[j].abs(), y[j].abs());
                cr[j] = if a > cr[j] { a } else { cr[j] };
                cy[j] = if b > cy[j] { b } else { cy[j] };
                bad[j] += (a + b) * 0.0;
            }
        }
        if bad.iter().any(|v| *v != 0.0) {
            return f64::INFINITY;
        }
        let cc = &self.col_c[..nc];
        let mut worst = 0.0f64;
        for j in 0..nc {
            let den = cc[j] + self.norm * cy[j];
            let e = if den > 0.0 { cr[j] / den } else { cr[j] };
            if !e.is_finite() {
                return f64::INFINITY;
            }
            worst = worst.max(e);
        }
        worst
    }

    /// Solves `K x = b` for the `nc` row-major columns of `b` in place (`cols`, in the
    /// caller's numbering), with up to `max_steps` refinement steps, stopping at a
    /// backward error of `tol`, or when a step gains less than a factor 2 (a step that
    /// makes it worse is undone). Returns the worst backward error over the columns
    /// (`inf` when the factor is unusable, `cols` then unchanged).
    pub fn solve(&mut self, kkt: &KktMatrix, cols: Columns<'_>, max_steps: usize, tol: f64) -> f64 {
        let nc = cols.nc;
        let dim = kkt.dim;
        if !self.factored || !self.ensure_mem(nc) {
            return f64::INFINITY;
        }
        let ld = nc.div_ceil(8) * 8;
        for v in [
            &mut self.rhs,
            &mut self.sol,
            &mut self.resid,
            &mut self.corr,
        ] {
            fit(v, dim * ld);
        }
        for v in [
            &mut self.col_r,
            &mut self.col_c,
            &mut self.col_y,
            &mut self.col_bad,
        ] {
            fit(v, ld);
        }
        // c = P S b (padding columns zero), y = c.
        let perm = std::mem::take(&mut self.perm);
        for k in 0..dim {
            let i = perm[k];
            let s = self.scale[i];
            let dst = &mut self.rhs[k * ld..(k + 1) * ld];
            for (d, v) in dst.iter_mut().zip(cols.row(i)) {
                *d = s * v;
            }
            dst[nc..].fill(0.0);
        }
        let cc = &mut self.col_c[..nc];
        cc.fill(0.0);
        for k in 0..dim {
            for (m, v) in cc.iter_mut().zip(&self.rhs[k * ld..k * ld + nc]) {
                *m = m.max(v.abs());
            }
        }
        self.apply(kkt, Buffer::Sol, ld, nc);
        let mut err = self.residual(dim, ld, nc);
        for _ in 0..max_steps {
            if err <= tol || !err.is_finite() {
                break;
            }
            self.apply(kkt, Buffer::Corr, ld, nc);
            for (y, d) in self.sol[..dim * ld].iter_mut().zip(&self.corr) {
                *y += d;
            }
            let new = self.residual(dim, ld, nc);
            if new.is_nan() || new > err {
                for (y, d) in self.sol[..dim * ld].iter_mut().zip(&self.corr) {
                    *y -= d;
                }
                break;
            }
            let gain = err / new.max(f64::MIN_POSITIVE);
            err = new;
            if gain < 2.0 {
                break;
            }
        }
        // x = S P' y.
        let mut cols = cols;
        for k in 0..dim {
            let i = perm[k];
            let s = self.scale[i];
            let src = &self.sol[k * ld..k * ld + nc];
            for (d, v) in cols.row_mut(i).iter_mut().zip(src) {
                *d = s * v;
            }
        }
        self.perm = perm;
        err
    }
}

/// Right-hand sides and solutions in the solver's numbering, row-major with `nc`
/// columns: node `a < nf` of the system is row `free[a]` of `x`, node `nf + k` is row
/// `active[k]` of `g`.
pub(crate) struct Columns<'a> {
    /// Rows of the variables.
    pub x: &'a mut [f64],
    /// Rows of the constraints.
    pub g: &'a mut [f64],
    /// Original index of each free variable.
    pub free: &'a [usize],
    /// Original index of each row in the system.
    pub active: &'a [usize],
    /// Number of columns.
    pub nc: usize,
}

impl Columns<'_> {
    fn row(&self, node: usize) -> &[f64] {
        let nc = self.nc;
        match self.free.get(node) {
            Some(&j) => &self.x[j * nc..(j + 1) * nc],
            None => {
                let i = self.active[node - self.free.len()];
                &self.g[i * nc..(i + 1) * nc]
            }
        }
    }

    fn row_mut(&mut self, node: usize) -> &mut [f64] {
        let nc = self.nc;
        match self.free.get(node) {
            Some(&j) => &mut self.x[j * nc..(j + 1) * nc],
            None => {
                let i = self.active[node - self.free.len()];
                &mut self.g[i * nc..(i + 1) * nc]
            }
        }
    }
}

/// Which buffer [`FinalSystem::apply`] works on.
#[derive(Debug, Clone, Copy)]
enum Buffer {
    Sol,
    Corr,
}

/// The equilibration's memory across calls ([`super::SolverMemory`]).
impl FinalSystem {
    /// The Ruiz iterate the next [`FinalSystem::factor`] starts from.
    pub(crate) fn ruiz_memory(&self) -> &[f64] {
        &self.ruiz
    }

    /// Replaces the Ruiz iterate; false (and nothing changed) unless `ruiz` has this
    /// system's dimension and positive finite entries.
    pub(crate) fn restore_ruiz_memory(&mut self, ruiz: &[f64]) -> bool {
        if ruiz.len() != self.ruiz.len() || ruiz.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return false;
        }
        self.ruiz.copy_from_slice(ruiz);
        true
    }
}
