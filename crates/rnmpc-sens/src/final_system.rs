//! The final KKT system for sensitivities: symmetric equilibration, an `L D L^T` of the
//! equilibrated matrix with pivot pairs for every free variable, and solves for many
//! right-hand sides at once, checked (and if needed refined) against the exact matrix.
//!
//! The solver gives the exact matrix `K` of its last solve ([`Solver::final_kkt`]: the
//! pattern, the values, the maps to the problem's variables and rows);
//! [`FinalSystem`] keeps everything built from its structure (the pivot pairs, the
//! symbolic factor, the rows of `L` and of the permuted matrix, the buffers) across
//! solves and refactorises only when the values change.
//!
//! At the converged points of interest the exact matrix `K` has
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
//! iteration's factorisation ([`PivotPairLdlt`]): a 1x1 or 2x2 pivot chosen per pair by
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
//! the forward solve and one symmetric product ([`FinalSystem::schur_complement`]). Its accuracy is
//! checked on one combination of the columns (its solution completed from their forward
//! solves by one backward solve; residual and backward error as above), not column by
//! column.

use rnmpc_ocp::nlp::{FinalKkt, NOT_IN_SYSTEM, PivotPairLdlt, Solver, SolverError};

mod kernels;
mod schur;

use kernels::{Residual, TriangularSolves};
use schur::SparseColumns;

/// Upper bound on the Ruiz sweeps (they stop once every row maximum is within
/// `RUIZ_TOL` of 1; the previous call's scaling is the starting point).
const RUIZ_SWEEPS: usize = 12;
/// Stop the Ruiz sweeps when `|1 - max_j |(S K S)_ij|| <= RUIZ_TOL` for every row (the
/// scaling is then rounded to powers of two, a factor `sqrt(2)` at most either way).
const RUIZ_TOL: f64 = 0.1;

/// The equilibration, the factor and the solve buffers of the final KKT system of a
/// [`Solver`], reused across its solves: a call on a solution of the same structure
/// allocates nothing (unless the number of columns grows).
#[derive(Default)]
pub struct FinalSystem {
    /// [`FinalKkt::structure`] of the structure built (0: none).
    structure: u64,
    /// [`FinalKkt::version`] of the values last factorised (0: none).
    version: u64,
    /// Problem sizes `n`, `m` and the number of free variables of the structure.
    n: usize,
    m: usize,
    nf: usize,
    /// The unknown of each variable and of each row (copies of the solver's maps), and
    /// the variable and row of each unknown.
    free_index: Vec<usize>,
    active_index: Vec<usize>,
    free_variables: Vec<usize>,
    active_rows: Vec<usize>,
    /// The equilibrated values `S K S` (in the pattern's order).
    scaled: Vec<f64>,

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
    factor: Option<PivotPairLdlt>,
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
    /// The check of [`FinalSystem::schur_complement`]: the combined right-hand side (length `dim`)
    /// and the column weights (length `ld`).
    sketch: Vec<f64>,
    weights: Vec<f64>,
    /// [`FinalSystem::schur_complement`]'s product `W' D^-1 W` (`nc x nc`, column-major lower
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

impl FinalSystem {
    /// Updates the Ruiz scaling for the exact matrix `kkt` (starting from the previous
    /// call's) and writes `S K S` into `self.scaled`.
    fn equilibrate(&mut self, kkt: &FinalKkt<'_>) {
        let k = &kkt.matrix;
        let dim = k.dim;
        let (cp, ri, vals) = (k.col_ptr, k.row_idx, k.values);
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
                self.scaled[p] = v;
                self.rowmax[r] += v.abs();
                if r != c {
                    self.rowmax[c] += v.abs();
                }
            }
        }
        self.norm = self.rowmax.iter().fold(0.0f64, |a, &v| a.max(v));
    }

    /// The workspace for the structure of `kkt`: the pivot pairs, the symbolic factor,
    /// the rows of `L` and of the permuted `A`, and the buffers of a one-column solve, so
    /// that a later solve does not allocate.
    ///
    /// Each free variable without finite bounds (`kkt.unbounded`) is paired with the
    /// lowest-numbered untaken equality row (`kkt.equality`) that has an entry in its
    /// column.
    fn build(kkt: &FinalKkt<'_>) -> Self {
        let k = &kkt.matrix;
        let nf = k.free_variables.len();
        let (unbounded, equality) = (kkt.unbounded, kkt.equality);
        let mut sys = Self {
            structure: kkt.structure,
            n: kkt.n_variables,
            m: kkt.n_constraints,
            nf,
            free_index: kkt.free_index.to_vec(),
            active_index: kkt.active_index.to_vec(),
            free_variables: k.free_variables.to_vec(),
            active_rows: k.active_rows.to_vec(),
            scaled: vec![0.0; k.values.len()],
            ..Self::default()
        };
        let dim = k.dim;
        let mut taken = vec![false; dim];
        let mut pairs = Vec::new();
        for j in 0..nf.min(dim) {
            if !unbounded.get(j).copied().unwrap_or(false) {
                continue;
            }
            // rows of column j, ascending: the constraint rows come after the variables
            let rows = &k.row_idx[k.col_ptr[j]..k.col_ptr[j + 1]];
            if let Some(&r) = rows
                .iter()
                .find(|&&r| r >= nf && !taken[r] && equality.get(r - nf).copied().unwrap_or(false))
            {
                taken[r] = true;
                pairs.push((j, r));
            }
        }
        let Ok(factor) = PivotPairLdlt::analyse(dim, nf, k.col_ptr, k.row_idx, &pairs) else {
            return sys;
        };
        let (fwd, inv) = factor.order();
        let (l_ptr, l_row) = factor.l_pattern();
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
            for p in k.col_ptr[c]..k.col_ptr[c + 1] {
                let r = k.row_idx[p];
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
            for p in k.col_ptr[c]..k.col_ptr[c + 1] {
                let r = k.row_idx[p];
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

    /// Equilibrates the exact matrix into `self.scaled` and factorises it (module
    /// docs). False when a value is not finite or a pivot is singular.
    fn factor_values(&mut self, kkt: &FinalKkt<'_>) -> bool {
        self.factored = false;
        self.growth = None;
        if kkt.matrix.values.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.equilibrate(kkt);
        let Some(factor) = self.factor.as_mut() else {
            return false;
        };
        factor.values_mut().copy_from_slice(&self.scaled);
        if !factor.factor() {
            return false;
        }
        let Some(parts) = factor.parts() else {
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
            *v = self.scaled[p];
        }
        self.factored = true;
        true
    }

    /// `y <- (L D L')^-1 c` or `corr <- (L D L')^-1 resid` (`dim x ld`, ld-strided), or
    /// the `part` of it: [`Part::Forward`] `L^-1` alone over the row widths
    /// `self.widths`, [`Part::Backward`] `L^-T` alone on `y` in place.
    fn apply(&mut self, dim: usize, which: Buffer, ld: usize, part: Part) {
        let Some(parts) = self.factor.as_ref().and_then(PivotPairLdlt::parts) else {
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
    fn solve_in(&mut self, cols: Columns<'_>, max_steps: usize, tol: f64) -> f64 {
        let nc = cols.nc;
        let dim = self.scale.len();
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

/// Right-hand sides and solutions in the solver's numbering, row-major with `nc`
/// columns: node `a < nf` of the system is row `free[a]` of `x`, node `nf + k` is row
/// `active[k]` of `g`.
struct Columns<'a> {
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
    /// `sol <- L^-1 cmat` and `corr <- D^-1 L^-1 cmat` ([`FinalSystem::schur_complement`]).
    Schur,
}

/// The public interface: the solves, the Schur complement and the equilibration's memory.
impl FinalSystem {
    /// An empty workspace (built from the solver's structure on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Rebuilds the structure-dependent parts when `kkt` has another structure than the
    /// one built (allocates; keeps nothing of the old structure, the equilibration
    /// starts from 1).
    fn ensure_structure(&mut self, kkt: &FinalKkt<'_>) {
        if kkt.structure != self.structure {
            *self = Self::build(kkt);
        }
    }

    /// The structure of the solver's final system and its values factorised (once per
    /// solve; again when `force`).
    fn prepare(&mut self, solver: &mut Solver, force: bool) -> Result<(), SolverError> {
        let kkt = solver.final_kkt()?;
        self.ensure_structure(&kkt);
        if force || kkt.version != self.version {
            self.version = kkt.version;
            self.factor_values(&kkt);
        }
        if self.factored {
            Ok(())
        } else {
            Err(SolverError::KktUnavailable("final KKT matrix is singular"))
        }
    }

    /// Equilibrates and factorises the final KKT system of the solver's last solve now
    /// (even if it is factorised already). The solves do this on their first call after
    /// a solve; call this to choose when the work happens, or to time it.
    ///
    /// # Errors
    /// As [`FinalSystem::solve`].
    pub fn factor(&mut self, solver: &mut Solver) -> Result<(), SolverError> {
        self.prepare(solver, true)
    }

    /// Solves the final KKT system of the solver's last solve ([`Solver::final_kkt`]) in
    /// place: on entry `r_x` (length `n`) and `r_g` (length `m`) hold the right-hand
    /// side, on return `dx` and `dlambda`. Returns the backward error reached,
    /// `||S (b - K x)||_inf / (||S b||_inf + ||S K S||_inf ||S^-1 x||_inf)` in the
    /// system's numbering, `S` the symmetric equilibration of `K` (module docs).
    ///
    /// The first call after a solve factorises the matrix (no allocation).
    ///
    /// # Errors
    /// [`SolverError::KktUnavailable`] when no finite final iterate exists or the
    /// matrix is singular; [`SolverError::DimensionMismatch`] for wrong lengths.
    pub fn solve(
        &mut self,
        solver: &mut Solver,
        r_x: &mut [f64],
        r_g: &mut [f64],
    ) -> Result<f64, SolverError> {
        self.solve_columns(solver, r_x, r_g, 1, 1e-14)
    }

    /// Solves the final KKT system for `ncols` right-hand sides at once, in place and
    /// row-major: entry `(j, c)` of `r_x` (`n x ncols`) is `r_x[j * ncols + c]`, likewise
    /// `r_g` (`m x ncols`). Returns the worst backward error over the columns (as
    /// [`FinalSystem::solve`], which uses `tolerance = 1e-14`); the columns are refined
    /// together until every error is at most `tolerance` or the worst stops improving.
    /// Entries of fixed variables and of rows outside the system are zero on return.
    ///
    /// Allocates only when `ncols` (or the structure) grows beyond an earlier call.
    ///
    /// # Errors
    /// As [`FinalSystem::solve`].
    pub fn solve_columns(
        &mut self,
        solver: &mut Solver,
        r_x: &mut [f64],
        r_g: &mut [f64],
        ncols: usize,
        tolerance: f64,
    ) -> Result<f64, SolverError> {
        self.prepare(solver, false)?;
        let (n, m) = (self.n, self.m);
        if r_x.len() != n * ncols {
            return Err(SolverError::DimensionMismatch {
                what: "r_x",
                expected: n * ncols,
                got: r_x.len(),
            });
        }
        if r_g.len() != m * ncols {
            return Err(SolverError::DimensionMismatch {
                what: "r_g",
                expected: m * ncols,
                got: r_g.len(),
            });
        }
        if ncols == 0 {
            return Ok(0.0);
        }
        let nc = ncols;
        let (free, active) = (
            std::mem::take(&mut self.free_variables),
            std::mem::take(&mut self.active_rows),
        );
        let rel = self.solve_in(
            Columns {
                x: r_x,
                g: r_g,
                free: &free,
                active: &active,
                nc,
            },
            10,
            tolerance,
        );
        (self.free_variables, self.active_rows) = (free, active);
        // Fixed variables and rows outside the system: zero.
        for (j, &f) in self.free_index.iter().enumerate() {
            if f == NOT_IN_SYSTEM {
                r_x[j * nc..(j + 1) * nc].fill(0.0);
            }
        }
        for (i, &a) in self.active_index.iter().enumerate() {
            if a == NOT_IN_SYSTEM {
                r_g[i * nc..(i + 1) * nc].fill(0.0);
            }
        }
        if !rel.is_finite() {
            return Err(SolverError::KktUnavailable("final KKT solve is not finite"));
        }
        Ok(rel)
    }

    /// The Schur complement `B' K^-1 B` of the final KKT matrix `K` for `ncols` sparse
    /// columns `B = [B_x; B_g]`, given as triplets `(variable, column, value)` in `b_x`
    /// and `(constraint row, column, value)` in `b_g` (duplicates summed), written into
    /// `out` (`ncols x ncols`, row-major, exactly symmetric). Entries in the rows of fixed
    /// variables and of rows outside the system are left out, as the solves leave those
    /// rows' solutions zero.
    ///
    /// This takes the forward solve of the factor alone (`W' D^-1 W`, `W = L^-1 P S B`,
    /// module docs), half the triangular solves of [`FinalSystem::solve_columns`] and no
    /// residual per column. Returns the backward error of one combination of the columns
    /// with fixed pseudo-random signs, its solution completed from the columns' forward
    /// solves and measured as [`FinalSystem::solve`] measures a column: a check of these
    /// columns together, not of each column. Callers that need more solve the columns.
    ///
    /// Before any of it, the factor's growth `g` predicts the backward error as `eps g`
    /// (module docs): when that exceeds `max_error`, nothing is computed, `out` is left
    /// as it is and `eps g` is returned. Callers compare the result with `max_error`
    /// either way.
    ///
    /// Allocates only when `ncols` (or the structure) grows beyond an earlier call.
    ///
    /// # Errors
    /// As [`FinalSystem::solve`], and [`SolverError::ColumnEntryOutOfRange`] for an
    /// entry outside the blocks; [`SolverError::KktUnavailable`] also when a value of
    /// the result is not finite.
    pub fn schur_complement(
        &mut self,
        solver: &mut Solver,
        b_x: &[(usize, usize, f64)],
        b_g: &[(usize, usize, f64)],
        ncols: usize,
        out: &mut [f64],
        max_error: f64,
    ) -> Result<f64, SolverError> {
        if out.len() != ncols * ncols {
            return Err(SolverError::DimensionMismatch {
                what: "out",
                expected: ncols * ncols,
                got: out.len(),
            });
        }
        self.prepare(solver, false)?;
        for (what, entries, rows) in [("b_x", b_x, self.n), ("b_g", b_g, self.m)] {
            if let Some((entry, &(row, col, _))) = entries
                .iter()
                .enumerate()
                .find(|(_, e)| e.0 >= rows || e.1 >= ncols)
            {
                return Err(SolverError::ColumnEntryOutOfRange {
                    what,
                    entry,
                    row,
                    col,
                    rows,
                    ncols,
                });
            }
        }
        let (col_free, row_act) = (
            std::mem::take(&mut self.free_index),
            std::mem::take(&mut self.active_index),
        );
        let nf = self.nf;
        let err = self.schur_in(
            SparseColumns {
                x: b_x,
                g: b_g,
                col_free: &col_free,
                row_act: &row_act,
                nf,
                nc: ncols,
            },
            out,
            max_error,
        );
        (self.free_index, self.active_index) = (col_free, row_act);
        if !err.is_finite() {
            return Err(SolverError::KktUnavailable(
                "the final KKT system's Schur complement is not finite",
            ));
        }
        Ok(err)
    }

    /// The Ruiz iterate the next factorisation of the solver's final system starts its
    /// equilibration from (one entry per unknown of the system): this workspace's, or 1
    /// everywhere when it has not been built for the solver's structure yet. With
    /// [`FinalSystem::restore_equilibration`] it carries the rounding of later
    /// sensitivities across a checkpoint.
    pub fn equilibration(&self, solver: &Solver) -> Vec<f64> {
        let kkt = solver.final_kkt_structure();
        if kkt.structure == self.structure {
            self.ruiz.clone()
        } else {
            vec![1.0; kkt.matrix.dim]
        }
    }

    /// Replaces the Ruiz iterate with one from [`FinalSystem::equilibration`] of a
    /// workspace of the same structure (allocation-free once the structure is built).
    ///
    /// # Errors
    /// [`SolverError::DimensionMismatch`] when `ruiz` does not have the final system's
    /// dimension, or [`SolverError::InvalidSetting`] (field `equilibration`, with the
    /// entry) when an entry of it is not positive and finite; nothing is changed then.
    pub fn restore_equilibration(
        &mut self,
        solver: &Solver,
        ruiz: &[f64],
    ) -> Result<(), SolverError> {
        self.ensure_structure(&solver.final_kkt_structure());
        if ruiz.len() != self.ruiz.len() {
            return Err(SolverError::DimensionMismatch {
                what: "equilibration",
                expected: self.ruiz.len(),
                got: ruiz.len(),
            });
        }
        if let Some(&bad) = ruiz.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(SolverError::InvalidSetting {
                field: "equilibration",
                value: bad,
            });
        }
        self.ruiz.copy_from_slice(ruiz);
        Ok(())
    }
}
