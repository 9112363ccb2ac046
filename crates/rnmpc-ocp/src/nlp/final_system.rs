//! The final KKT system for sensitivities: symmetric equilibration, an `L D L^T` of the
//! equilibrated matrix with pivot pairs for every free variable, and solves for many
//! right-hand sides at once, checked (and if needed refined) against the exact matrix.
//!
//! At the converged points of interest the exact matrix `K` (see [`super::Solver`]) has
//! entries from about `1e-4` to `1e17` (`Sigma_x = z / (x - x_l)` of active bounds, and
//! `1 / D_g` of inactive rows). It is equilibrated symmetrically by Ruiz sweeps,
//! `s_i <- s_i / sqrt(max_j |(S K S)_ij|)`, until every row maximum of `S K S` is within
//! `RUIZ_TOL` of 1, with each `s_i` rounded to a power of two, so that `S K S` is `K`
//! scaled *exactly* (no rounding).
//!
//! **The factor.** Many variables have a (near) zero diagonal at the solution: the
//! covariance entries `Sigma_k` enter the Lagrangian almost linearly, and the states
//! sit next to equality rows with a zero diagonal. A pivot-free order then meets tiny
//! pivots (faer's AMD order with dynamic regularisation met 132 of 402 on the robot,
//! with a backward error of about `6e-8` that took a refinement step to remove). Here
//! every variable without finite bounds is paired with the lowest-numbered untaken
//! equality row through it (138 pairs on the robot), and the pairs are pivoted by the
//! iteration's factorisation ([`KktMatrix`]): a 1x1 or 2x2 pivot chosen per pair by
//! Bunch and Kaufman's test, on its own AMD order of the merged pattern (symbolic work
//! once per structure). With `A = P S K S P'`,
//!
//! ```text
//!   A y = c,   c = P S b,   x = S P' y,       A = L D L'   (L unit lower triangular,
//!                                                           D 1x1 and 2x2 blocks),
//! ```
//!
//! exactly, with no perturbed pivot: on the robot's robust OCP the first solve has a
//! backward error of about `1e-16`. Every solve is checked by its residual against the
//! exact `A`; above the caller's tolerance, iterative refinement
//!
//! ```text
//!   y <- y + (L D L')^-1 (c - A y)
//! ```
//!
//! follows. The accuracy reported is the normwise backward error of the equilibrated
//! system,
//!
//! ```text
//!   omega = ||c - A y||_inf / (||c||_inf + ||A||_inf ||y||_inf)
//!         = ||S (b - K x)|| / (||S b|| + ||S K S|| ||S^-1 x||),
//! ```
//!
//! per column, which neither hides behind the `1e17` entries (the normwise error with
//! `||K||` would be tiny for any `x`) nor is 1 for rows whose solution entries round to
//! zero next to a `1e17` diagonal (as the componentwise error is). A singular pivot (a
//! zero 1x1 pivot or a singular 2x2 block) makes the factorisation fail: the solver then
//! reports the final system as unavailable.
//!
//! Right-hand sides are row-major (`dim x ncols`, row `i` contiguous) and stored
//! internally with a stride padded to a multiple of 8. Every kernel is a gather
//! `row_i <- base_i - sum_j a_ij row_j` (forward solve with the rows of `L`, backward
//! solve with its columns, the residual with the rows of `A`) over chunks of up to 32
//! columns held in registers, dispatched by `pulp` to the widest vector instructions of
//! the machine (FMA where available); the `D` solve scales rows (1x1) or combines two
//! rows (2x2 blocks).
//!
//! **The Schur complement** `B' K^-1 B` of sparse columns `B` (the exact Hessian's
//! `L_theta,z K^-1 L_z,theta`) needs no solution: with `C = P S B`,
//!
//! ```text
//!   B' K^-1 B = C' (L D L')^-1 C = W' D^-1 W,    W = L^-1 C,
//! ```
//!
//! the forward solve and one symmetric product ([`FinalSystem::schur`]). Its accuracy is
//! checked on one combination of the columns (its solution completed from their forward
//! solves by one backward solve; residual and backward error as above), not column by
//! column.

use pulp::{Simd, WithSimd};

use super::kkt::KktMatrix;
use super::linear_solver::FactorOutcome;

/// Upper bound on the Ruiz sweeps (they stop once every row maximum is within
/// `RUIZ_TOL` of 1; the previous call's scaling is the starting point).
const RUIZ_SWEEPS: usize = 12;
/// Stop the Ruiz sweeps when `|1 - max_j |(S K S)_ij|| <= RUIZ_TOL` for every row (the
/// scaling is then rounded to powers of two, a factor `sqrt(2)` at most either way).
const RUIZ_TOL: f64 = 0.1;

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
    /// The pivot-pair `L D L^T` of `S K S` (its pattern is `K`'s; `None` if the symbolic
    /// analysis failed).
    factor: Option<KktMatrix>,
    /// Whether `factor` holds a usable factorisation.
    factored: bool,
    /// The elimination order: node `perm[k]` of `K` is eliminated `k`-th.
    perm: Vec<usize>,
    /// Its inverse: node `i` of `K` is eliminated `iperm[i]`-th.
    iperm: Vec<usize>,
    /// Rows of the strict lower triangle of `L`: `(column, position in the factor's
    /// column storage)`.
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
    /// `c`, `y`, the residual and the correction (`dim x ld`).
    rhs: Vec<f64>,
    sol: Vec<f64>,
    resid: Vec<f64>,
    corr: Vec<f64>,
    /// Per-column norms `||r||`, `||c||`, `||y||`, and a per-column flag of non-finite
    /// entries (0 while all are finite).
    col_r: Vec<f64>,
    col_c: Vec<f64>,
    col_y: Vec<f64>,
    col_bad: Vec<f64>,
    /// The check of [`FinalSystem::schur`]: the combined right-hand side (length `dim`)
    /// and the column weights (length `ld`).
    sketch: Vec<f64>,
    weights: Vec<f64>,
    /// [`FinalSystem::schur`]'s product `W' D^-1 W` (`nc x nc`, column-major lower
    /// triangle, in the sorted order).
    prod: Vec<f64>,
    /// [`FinalSystem::growth`] of the current factor, once computed, and its work
    /// vectors (length `dim`).
    growth: Option<f64>,
    growth_v: Vec<f64>,
    growth_w: Vec<f64>,
    /// The check's `g` in the sorted order (length `ld`) and `Z g` (length `dim`).
    check_g: Vec<f64>,
    check_y: Vec<f64>,
    /// `C` (`dim x c_ld`), zero but at `c_pos`.
    cmat: Vec<f64>,
    c_ld: usize,
    c_pos: Vec<usize>,
    /// The columns of row `k` of `W` that the forward solve covers (a multiple of 8).
    widths: Vec<usize>,
    /// The entries of `C`: (row, column, scaled value).
    entries: Vec<(usize, usize, f64)>,
    /// Each column's first row in `C` (`dim` if empty), the columns sorted by it, and
    /// each column's position in that order.
    first: Vec<usize>,
    order: Vec<usize>,
    slot: Vec<usize>,
    /// The inverse of the 2x2 block of `D` starting at each position (`None` for 1x1
    /// pivots and second positions).
    blocks: Vec<Option<(f64, f64, f64)>>,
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

/// [`chunk`] over the first `width` (a multiple of 8, at most `ld`) columns of a row
/// of `ld`-strided rows.
#[allow(clippy::too_many_arguments)] // one kernel, its operands
#[inline(always)]
fn gather<S: Simd>(
    dst: &mut [f64],
    base: Option<&[f64]>,
    scale: f64,
    src: &[f64],
    ld: usize,
    width: usize,
    off: usize,
    cols: &[usize],
    coefs: &[f64],
) {
    let mut c0 = 0;
    while c0 + 32 <= width {
        chunk::<S, 32>(c0, dst, base, scale, src, ld, off, cols, coefs);
        c0 += 32;
    }
    if c0 + 16 <= width {
        chunk::<S, 16>(c0, dst, base, scale, src, ld, off, cols, coefs);
        c0 += 16;
    }
    while c0 + 8 <= width {
        chunk::<S, 8>(c0, dst, base, scale, src, ld, off, cols, coefs);
        c0 += 8;
    }
}

/// `work <- (L D L')^-1 src` on `ld`-strided rows: the forward solve by the rows of
/// `L` (reading `src`, writing `work`), the `D` solve, and the backward solve by the
/// columns of `L`.
struct TriangularSolves<'a> {
    l_row_ptr: &'a [usize],
    l_row_col: &'a [usize],
    l_row_val: &'a [f64],
    l_ptr: &'a [usize],
    l_row: &'a [usize],
    l: &'a [f64],
    /// `1 / d_t` of the 1x1 pivots.
    dinv: &'a [f64],
    /// The inverse `(i11, i12, i22)` of the 2x2 block starting at each position, if any.
    blocks: &'a [Option<(f64, f64, f64)>],
    src: &'a [f64],
    work: &'a mut [f64],
    ld: usize,
    /// Which parts of the solve run.
    part: Part,
    /// With [`Part::Forward`]: the forward solve of row `i` covers its first `widths[i]`
    /// columns (a multiple of 8) and zeroes the others, which must be zero in `src` and
    /// in every row's solution (empty: all `ld` columns).
    widths: &'a [usize],
    /// With [`Part::Forward`]: also `D^-1 L^-1 src` here, row by row as the forward solve
    /// finishes them.
    scaled: Option<&'a mut [f64]>,
}

impl WithSimd for TriangularSolves<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        let Self {
            l_row_ptr,
            l_row_col,
            l_row_val,
            l_ptr,
            l_row,
            l,
            dinv,
            blocks,
            src,
            work,
            ld,
            part,
            widths,
            mut scaled,
        } = self;
        let dim = l_ptr.len() - 1;
        if part != Part::Backward {
            for i in 0..dim {
                let (head, tail) = work.split_at_mut(i * ld);
                let range = l_row_ptr[i]..l_row_ptr[i + 1];
                let base = &src[i * ld..(i + 1) * ld];
                let width = if widths.is_empty() { ld } else { widths[i] };
                if range.is_empty() {
                    tail[..width].copy_from_slice(&base[..width]);
                } else {
                    let (cols, coefs) = (&l_row_col[range.clone()], &l_row_val[range]);
                    gather::<S>(
                        &mut tail[..ld],
                        Some(base),
                        1.0,
                        head,
                        ld,
                        width,
                        0,
                        cols,
                        coefs,
                    );
                }
                tail[width..ld].fill(0.0);
                if let Some(z) = scaled.as_deref_mut() {
                    // D^-1 of the rows finished: a 1x1 pivot's, or a 2x2 block's two at its
                    // second row
                    if let Some(Some((i11, i12, i22))) = i.checked_sub(1).map(|t| blocks[t]) {
                        let (w1, w2) = work[(i - 1) * ld..(i + 1) * ld].split_at(ld);
                        let (z1, z2) = z[(i - 1) * ld..(i + 1) * ld].split_at_mut(ld);
                        for q in 0..ld {
                            let (u, v) = (w1[q], w2[q]);
                            z1[q] = i11 * u + i12 * v;
                            z2[q] = i12 * u + i22 * v;
                        }
                    } else if blocks[i].is_none() {
                        let s = dinv[i];
                        for (zq, wq) in z[i * ld..(i + 1) * ld]
                            .iter_mut()
                            .zip(&work[i * ld..(i + 1) * ld])
                        {
                            *zq = s * wq;
                        }
                    }
                }
            }
        }
        if part == Part::All {
            let mut t = 0;
            while t < dim {
                if let Some((i11, i12, i22)) = blocks[t] {
                    let (first, second) = work[t * ld..(t + 2) * ld].split_at_mut(ld);
                    for (a, b) in first.iter_mut().zip(second.iter_mut()) {
                        let (u, v) = (*a, *b);
                        *a = i11 * u + i12 * v;
                        *b = i12 * u + i22 * v;
                    }
                    t += 2;
                } else {
                    let s = dinv[t];
                    for a in &mut work[t * ld..(t + 1) * ld] {
                        *a *= s;
                    }
                    t += 1;
                }
            }
        }
        if part != Part::Forward {
            for k in (0..dim).rev() {
                let range = l_ptr[k]..l_ptr[k + 1];
                if range.is_empty() {
                    continue;
                }
                let (head, tail) = work.split_at_mut((k + 1) * ld);
                let (cols, coefs) = (&l_row[range.clone()], &l[range]);
                gather::<S>(
                    &mut head[k * ld..],
                    None,
                    1.0,
                    tail,
                    ld,
                    ld,
                    k + 1,
                    cols,
                    coefs,
                );
            }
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

    /// The workspace for the structure of `kkt` (the solver builds a new one when its
    /// structure changes): the pivot pairs, the symbolic factor, the rows of `L` and of
    /// the permuted `A`, and the buffers of a one-column solve, so that
    /// [`Solver::solve_kkt`] does not allocate.
    ///
    /// `unbounded[j]` (`j < nf`) tells the variables without finite bounds, `equality[k]`
    /// the constraint rows `nf + k` with equal bounds: each unbounded variable is paired
    /// with the lowest-numbered untaken equality row that has an entry in its column.
    ///
    /// [`Solver::solve_kkt`]: super::Solver::solve_kkt
    pub fn new(kkt: &KktMatrix, nf: usize, unbounded: &[bool], equality: &[bool]) -> Self {
        let mut sys = Self::default();
        let dim = kkt.dim;
        let mut taken = vec![false; dim];
        let mut pairs = Vec::new();
        for j in 0..nf.min(dim) {
            if !unbounded.get(j).copied().unwrap_or(false) {
                continue;
            }
            // rows of column j, ascending: the constraint rows come after the variables
            let rows = &kkt.row_idx[kkt.col_ptr[j]..kkt.col_ptr[j + 1]];
            if let Some(&r) = rows
                .iter()
                .find(|&&r| r >= nf && !taken[r] && equality.get(r - nf).copied().unwrap_or(false))
            {
                taken[r] = true;
                pairs.push((j, r));
            }
        }
        let Ok(factor) =
            KktMatrix::from_pattern(dim, nf, kkt.col_ptr.clone(), kkt.row_idx.clone(), &pairs)
        else {
            return sys;
        };
        let (fwd, inv, l_ptr, l_row) = factor.factor_pattern();
        csc_rows(
            l_ptr,
            l_row,
            &mut sys.l_row_ptr,
            &mut sys.l_row_col,
            &mut sys.l_row_pos,
        );
        sys.l_row_val = vec![0.0; sys.l_row_pos.len()];
        // Full rows of A = P K P' in permuted numbering: entry (r, c) of K (lower,
        // r >= c) is (inv[r], inv[c]) and its mirror.
        sys.perm = fwd.to_vec();
        sys.iperm = inv.to_vec();
        sys.sketch = vec![0.0; dim];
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
        sys.factor = Some(factor);
        sys.scale = vec![1.0; dim];
        sys.ruiz = vec![1.0; dim];
        sys.rowmax = vec![0.0; dim];
        sys.blocks = vec![None; dim];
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
        sys
    }

    /// Equilibrates the exact matrix (`kkt.ref_values`) into `kkt.values` and factorises
    /// it (module docs). False when a value is not finite or a pivot is singular.
    pub fn factor(&mut self, kkt: &mut KktMatrix) -> bool {
        self.factored = false;
        self.growth = None;
        if kkt.ref_values.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.equilibrate(kkt);
        let Some(factor) = self.factor.as_mut() else {
            return false;
        };
        factor.values.copy_from_slice(&kkt.values);
        if !matches!(factor.factor(), FactorOutcome::Ok(_)) {
            return false;
        }
        let Some(parts) = factor.factor_parts() else {
            return false;
        };
        if parts.l.iter().any(|v| !v.is_finite()) || parts.dinv.iter().any(|v| !v.is_finite()) {
            return false;
        }
        for (v, &p) in self.l_row_val.iter_mut().zip(&self.l_row_pos) {
            *v = parts.l[p];
        }
        for (t, b) in self.blocks.iter_mut().enumerate() {
            *b = parts.block_inverse(t);
        }
        if self
            .blocks
            .iter()
            .flatten()
            .any(|&(a, b, c)| !(a.is_finite() && b.is_finite() && c.is_finite()))
        {
            return false;
        }
        for (v, &p) in self.a_row_val.iter_mut().zip(&self.a_row_pos) {
            *v = kkt.values[p];
        }
        self.factored = true;
        true
    }

    /// `y <- (L D L')^-1 c` or `corr <- (L D L')^-1 resid` (`dim x ld`, ld-strided), or
    /// the `part` of it: [`Part::Forward`] `L^-1` alone over the row widths
    /// `self.widths`, [`Part::Backward`] `L^-T` alone on `y` in place.
    fn apply(&mut self, dim: usize, which: Buffer, ld: usize, part: Part) {
        let Some(parts) = self.factor.as_ref().and_then(KktMatrix::factor_parts) else {
            return;
        };
        let (src, work, scaled) = match which {
            Buffer::Sol => (&self.rhs[..dim * ld], &mut self.sol[..dim * ld], None),
            Buffer::Corr => (&self.resid[..dim * ld], &mut self.corr[..dim * ld], None),
            Buffer::Schur => (
                &self.cmat[..dim * ld],
                &mut self.sol[..dim * ld],
                Some(&mut self.corr[..dim * ld]),
            ),
        };
        pulp::Arch::new().dispatch(TriangularSolves {
            l_row_ptr: &self.l_row_ptr,
            l_row_col: &self.l_row_col,
            l_row_val: &self.l_row_val,
            l_ptr: parts.l_ptr,
            l_row: parts.l_row,
            l: parts.l,
            dinv: parts.dinv,
            blocks: &self.blocks,
            src,
            work,
            ld,
            part,
            widths: if part == Part::Forward {
                &self.widths[..dim]
            } else {
                &[]
            },
            scaled,
        });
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
        if !self.factored {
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
        self.apply(dim, Buffer::Sol, ld, Part::All);
        let mut err = self.residual(dim, ld, nc);
        for _ in 0..max_steps {
            if err <= tol || !err.is_finite() {
                break;
            }
            self.apply(dim, Buffer::Corr, ld, Part::All);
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

/// The sign of column `t` in the check of [`FinalSystem::schur`]: a fixed pseudo-random
/// sequence (SplitMix64 of `t`), so that the check is the same in every run.
fn check_sign(t: usize) -> f64 {
    let mut z = (t as u64)
        .wrapping_add(1)
        .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    if z & 1 == 0 { 1.0 } else { -1.0 }
}

impl FinalSystem {
    /// `out = B' K^-1 B` (`nc x nc`, row-major, exactly symmetric) for the `nc` sparse
    /// columns of `B` (`b`), by the factor's forward solve alone:
    ///
    /// ```text
    ///   C = P S B,   W = L^-1 C,   B' K^-1 B = C' A^-1 C = W' D^-1 W,
    /// ```
    ///
    /// the lower triangle by matrix products (faer's), mirrored. Column `t` of `W` is
    /// zero above the first row `f_t` of `C`'s column (`L^-1` fills downwards only), so
    /// the columns are ordered by `f_t`, the forward solve of row `k` covers the columns
    /// started by then (71 % of the lanes on the robot) and the product runs over blocks
    /// of [`SCHUR_ROWS`] rows, each with the leading columns that have started (65 % of
    /// the dense lower triangle's multiply-adds on the robot). `D^-1 W` is formed by the
    /// forward solve as it finishes each row.
    ///
    /// This is half the triangular solves of [`FinalSystem::solve`] and no residual of
    /// the `nc` columns: the accuracy is checked instead on one combination of them,
    /// `c = C g` with `g_t = +-1 / ||C_t||_inf` (fixed signs, [`check_sign`]). Its
    /// solution is completed from the columns' own forward solves,
    /// `y = L^-T (Z g)`, and measured as [`FinalSystem::solve`] measures a column
    /// (backward error of the residual `c - A y`), so the forward solves actually used
    /// are checked, and with random signs every column's directions are in the
    /// combination. A caller that needs more (or refined columns) solves the columns.
    /// Returns that backward error (`inf` when the factor is unusable or a value is not
    /// finite; `out` is then unspecified).
    ///
    /// First, though, the factor's growth `g` ([`FinalSystem::growth`]): when
    /// `eps g > max_error`, nothing is computed and `eps g` is returned (`out`
    /// unchanged). A first-order bound of a solve's backward error is a modest multiple
    /// of `eps g`, and on the robot the two classes are far apart: under the learner's
    /// exploration (an instrumented `rl-rnmpc learn --transitions 300`) `g` was at most
    /// 204 on the 248 of 300 `Q` systems whose check then read 4e-17 to 5e-16, and at
    /// least 4.2e9 on the 52 whose check read 5.6e-10 to 2.8e-7 (tiny pivots), which need
    /// refined columns anyway.
    pub fn schur(
        &mut self,
        kkt: &KktMatrix,
        b: SparseColumns<'_>,
        out: &mut [f64],
        max_error: f64,
    ) -> f64 {
        let nc = b.nc;
        let dim = kkt.dim;
        if !self.factored || out.len() != nc * nc {
            return f64::INFINITY;
        }
        if nc == 0 {
            return 0.0;
        }
        let predicted = f64::EPSILON * self.growth();
        if predicted > max_error {
            return predicted;
        }
        let ld = nc.div_ceil(8) * 8;
        fit(&mut self.sol, dim * ld);
        fit(&mut self.corr, dim * ld);
        // the check's one column
        fit(&mut self.rhs, dim * 8);
        fit(&mut self.resid, dim * 8);
        fit(&mut self.prod, nc * nc);
        for v in [
            &mut self.col_r,
            &mut self.col_c,
            &mut self.col_y,
            &mut self.col_bad,
            &mut self.weights,
        ] {
            fit(v, ld);
        }
        fit(&mut self.sketch, dim);
        fit(&mut self.check_y, dim);
        fit(&mut self.check_g, ld);
        // The entries as (row of C, column, scaled value): node `a < nf` of the system is
        // variable `col_free^-1[a]`, node `nf + k` constraint row `row_act^-1[k]`.
        self.entries.clear();
        let none = super::kkt::NONE;
        for &(j, t, v) in b.x {
            let a = b.col_free[j];
            if a != none {
                self.entries.push((self.iperm[a], t, self.scale[a] * v));
            }
        }
        for &(i, t, v) in b.g {
            let a = b.row_act[i];
            if a != none {
                let node = b.nf + a;
                self.entries
                    .push((self.iperm[node], t, self.scale[node] * v));
            }
        }
        // The columns' first rows, their order by it (position `slot[t]`), and each
        // column's largest entry (the check's weights).
        self.first.clear();
        self.first.resize(nc, dim);
        let g = &mut self.weights[..ld];
        g.fill(0.0);
        for &(k, t, v) in &self.entries {
            self.first[t] = self.first[t].min(k);
            g[t] = g[t].max(v.abs());
        }
        self.order.clear();
        self.order.extend(0..nc);
        let first = &self.first;
        self.order.sort_by_key(|&t| (first[t], t));
        self.slot.clear();
        self.slot.resize(nc, 0);
        for (q, &t) in self.order.iter().enumerate() {
            self.slot[t] = q;
        }
        // Row k of W has the columns started by row k (a prefix of the sorted order).
        self.widths.clear();
        let mut m = 0;
        for k in 0..dim {
            while m < nc && self.first[self.order[m]] <= k {
                m += 1;
            }
            self.widths.push((m.div_ceil(8) * 8).min(ld));
        }
        // C = P S B in `cmat`, columns in `order` (row k of C is node perm[k]), and the
        // check's combination c = C g, g_t = +-1 / max_k |C_kt| (with fixed signs).
        // `cmat` is zero but for the positions of the last call (`c_pos`, at `c_ld`).
        if self.c_ld == ld {
            for &q in &self.c_pos {
                self.cmat[q] = 0.0;
            }
        } else {
            fit(&mut self.cmat, dim * ld);
            self.cmat.fill(0.0);
            self.c_ld = ld;
        }
        self.c_pos.clear();
        let c = &mut self.cmat[..dim * ld];
        let sketch = &mut self.sketch[..dim];
        sketch.fill(0.0);
        for (t, m) in g.iter_mut().enumerate().take(nc) {
            *m = if *m > 0.0 { check_sign(t) / *m } else { 0.0 };
        }
        for &(k, t, v) in &self.entries {
            let q = k * ld + self.slot[t];
            c[q] += v;
            self.c_pos.push(q);
            sketch[k] += g[t] * v;
        }
        // W = L^-1 C in `sol` and Z = D^-1 W in `corr`; then, by blocks of rows,
        // prod += W' Z over the columns started (the lower triangle of the sorted order).
        self.apply(dim, Buffer::Schur, ld, Part::Forward);
        let (w, z) = (&self.sol[..dim * ld], &self.corr[..dim * ld]);
        let blocks = &self.blocks;
        {
            use faer::linalg::matmul::triangular::{BlockStructure, matmul};
            let prod = &mut self.prod[..nc * nc];
            prod.fill(0.0);
            let mut r0 = self.first[self.order[0]];
            if r0 > 0 && r0 < dim && blocks[r0 - 1].is_some() {
                r0 -= 1; // the pair's first row (zero) goes with its second
            }
            while r0 < dim {
                let mut r1 = (r0 + SCHUR_ROWS).min(dim);
                if r1 < dim && blocks[r1 - 1].is_some() {
                    r1 += 1; // a 2x2 block of D stays in one block of rows
                }
                // the columns started before r1: a prefix of the sorted order
                let m = self.order.partition_point(|&t| self.first[t] < r1);
                let rows = r1 - r0;
                let wt =
                    faer::MatRef::from_column_major_slice_with_stride(&w[r0 * ld..], m, rows, ld);
                let zm = faer::MatRef::from_row_major_slice_with_stride(&z[r0 * ld..], rows, m, ld);
                // column-major: faer 0.24 writes the upper triangle of a row-major
                // destination asked for its lower one
                let dst = faer::MatMut::from_column_major_slice_with_stride_mut(prod, m, m, nc);
                matmul(
                    dst,
                    BlockStructure::TriangularLower,
                    faer::Accum::Add,
                    wt,
                    BlockStructure::Rectangular,
                    zm,
                    BlockStructure::Rectangular,
                    1.0,
                    faer::Par::Seq,
                );
                r0 = r1;
            }
            for a in 0..nc {
                for bb in 0..=a {
                    // entry (row i >= column j) of the column-major lower triangle
                    let (i, j) = (
                        self.slot[a].max(self.slot[bb]),
                        self.slot[a].min(self.slot[bb]),
                    );
                    let v = prod[j * nc + i];
                    out[a * nc + bb] = v;
                    out[bb * nc + a] = v;
                }
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            return f64::INFINITY;
        }
        // The check: c = C g is solved with the forward solve already done,
        // D^-1 L^-1 c = Z g (g in the sorted order), then L^-T (one column, ld 8), and
        // its residual measured: the columns' own forward solves are checked.
        let gs = &mut self.check_g[..ld];
        gs.fill(0.0);
        for (t, &v) in self.weights[..nc].iter().enumerate() {
            gs[self.slot[t]] = v;
        }
        for (k, y) in self.check_y[..dim].iter_mut().enumerate() {
            // eight partial sums (Z's padding is zero), then their total
            let mut acc = [0.0f64; 8];
            for (zz, gg) in z[k * ld..(k + 1) * ld]
                .chunks_exact(8)
                .zip(gs.chunks_exact(8))
            {
                for q in 0..8 {
                    acc[q] += zz[q] * gg[q];
                }
            }
            *y = acc.iter().sum();
        }
        let mut cmax = 0.0f64;
        for k in 0..dim {
            let (c, y) = (self.sketch[k], self.check_y[k]);
            let row = &mut self.rhs[k * 8..(k + 1) * 8];
            row.fill(0.0);
            row[0] = c;
            let row = &mut self.sol[k * 8..(k + 1) * 8];
            row.fill(0.0);
            row[0] = y;
            cmax = cmax.max(c.abs());
        }
        self.col_c[0] = cmax;
        self.apply(dim, Buffer::Sol, 8, Part::Backward);
        self.residual(dim, 8, 1)
    }
}

impl FinalSystem {
    /// The growth of the factor, `g = || |L| |D| |L'| ||_inf / ||A||_inf` (`|D|` with the
    /// absolute values of its 2x2 blocks): the componentwise backward error of a solve
    /// with an `L D L'` factor is bounded to first order by a modest multiple of
    /// `eps |L| |D| |L'|` (Higham, *Accuracy and Stability of Numerical Algorithms*,
    /// ch. 11), so `eps g` predicts the normwise one. Two passes over `L`, once per
    /// factorisation.
    pub fn growth(&mut self) -> f64 {
        if let Some(g) = self.growth {
            return g;
        }
        let Some(parts) = self.factor.as_ref().and_then(KktMatrix::factor_parts) else {
            return f64::INFINITY;
        };
        let dim = self.scale.len();
        // v = |L'| 1, w = |D| v, r = |L| w; g = max r / ||A||.
        let (v, w) = (&mut self.growth_v, &mut self.growth_w);
        fit(v, dim);
        fit(w, dim);
        for (j, vj) in v[..dim].iter_mut().enumerate() {
            *vj = 1.0
                + parts.l[parts.l_ptr[j]..parts.l_ptr[j + 1]]
                    .iter()
                    .map(|x| x.abs())
                    .sum::<f64>();
        }
        let mut t = 0;
        while t < dim {
            if let Some((d1, e, d2)) = parts.block(t) {
                w[t] = d1.abs() * v[t] + e.abs() * v[t + 1];
                w[t + 1] = e.abs() * v[t] + d2.abs() * v[t + 1];
                t += 2;
            } else {
                w[t] = parts.d[t].abs() * v[t];
                t += 1;
            }
        }
        // r overwrites v (v is no longer needed): r_i = w_i + sum_j |L_ij| w_j
        v[..dim].copy_from_slice(&w[..dim]);
        for j in 0..dim {
            let wj = w[j];
            for p in parts.l_ptr[j]..parts.l_ptr[j + 1] {
                v[parts.l_row[p]] += parts.l[p].abs() * wj;
            }
        }
        let rmax = v[..dim].iter().fold(0.0f64, |a, &x| a.max(x));
        let g = if self.norm > 0.0 {
            rmax / self.norm
        } else {
            f64::INFINITY
        };
        self.growth = Some(g);
        g
    }
}

/// Rows per block of the product in [`FinalSystem::schur`].
const SCHUR_ROWS: usize = 48;

/// Sparse columns for [`FinalSystem::schur`] in the solver's numbering: triplets
/// `(variable, column, value)` and `(constraint row, column, value)` (duplicates summed;
/// fixed variables and rows outside the system are skipped), with the maps into the
/// system's nodes.
pub(crate) struct SparseColumns<'a> {
    /// Entries in the variables' rows.
    pub x: &'a [(usize, usize, f64)],
    /// Entries in the constraints' rows.
    pub g: &'a [(usize, usize, f64)],
    /// Free index of each variable ([`super::kkt::NONE`] if fixed).
    pub col_free: &'a [usize],
    /// Active index of each constraint row ([`super::kkt::NONE`] if outside).
    pub row_act: &'a [usize],
    /// Number of free variables (the first constraint node).
    pub nf: usize,
    /// Number of columns.
    pub nc: usize,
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

/// Which parts of `(L D L')^-1` [`FinalSystem::apply`] applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    /// All three: forward, `D`, backward.
    All,
    /// The forward solve `L^-1` (with `D^-1` of it on the side for [`Buffer::Schur`]).
    Forward,
    /// The backward solve `L^-T` alone, in place.
    Backward,
}

/// Which buffer [`FinalSystem::apply`] works on.
#[derive(Debug, Clone, Copy)]
enum Buffer {
    Sol,
    Corr,
    /// `sol <- L^-1 cmat` and `corr <- D^-1 L^-1 cmat` ([`FinalSystem::schur`]).
    Schur,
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
