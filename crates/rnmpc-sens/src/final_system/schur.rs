//! The Schur complement `B' K^-1 B` of sparse columns `B` by the forward solve alone,
//! `B' K^-1 B = W' D^-1 W` with `W = L^-1 P S B`, its accuracy check on one signed
//! combination of the columns, and the factor's growth that decides beforehand whether
//! the check can pass.

use rnmpc_ocp::nlp::{NOT_IN_SYSTEM, PivotPairLdlt};

use super::{Buffer, FinalSystem, Part, fit};

/// The sign of column `t` in the check of [`FinalSystem::schur_complement`]: a fixed pseudo-random
/// sequence (SplitMix64 of `t`), so that the check is the same in every run.
pub(super) fn check_sign(t: usize) -> f64 {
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
    /// This is half the triangular solves of [`FinalSystem::solve_columns`] and no residual of
    /// the `nc` columns: the accuracy is checked instead on one combination of them,
    /// `c = C g` with `g_t = +-1 / ||C_t||_inf` (fixed signs, [`check_sign`]). Its
    /// solution is completed from the columns' own forward solves,
    /// `y = L^-T (Z g)`, and measured as [`FinalSystem::solve_columns`] measures a column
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
    pub(super) fn schur_in(
        &mut self,
        b: SparseColumns<'_>,
        out: &mut [f64],
        max_error: f64,
    ) -> f64 {
        let nc = b.nc;
        let dim = self.scale.len();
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
        let none = NOT_IN_SYSTEM;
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
    pub(super) fn growth(&mut self) -> f64 {
        if let Some(g) = self.growth {
            return g;
        }
        let Some(parts) = self.factor.as_ref().and_then(PivotPairLdlt::parts) else {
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

/// Rows per block of the product in [`FinalSystem::schur_complement`].
pub(super) const SCHUR_ROWS: usize = 48;

/// Sparse columns for [`FinalSystem::schur_complement`] in the solver's numbering: triplets
/// `(variable, column, value)` and `(constraint row, column, value)` (duplicates summed;
/// fixed variables and rows outside the system are skipped), with the maps into the
/// system's nodes.
pub(super) struct SparseColumns<'a> {
    /// Entries in the variables' rows.
    pub(super) x: &'a [(usize, usize, f64)],
    /// Entries in the constraints' rows.
    pub(super) g: &'a [(usize, usize, f64)],
    /// Free index of each variable ([`NOT_IN_SYSTEM`] if fixed).
    pub(super) col_free: &'a [usize],
    /// Active index of each constraint row ([`NOT_IN_SYSTEM`] if outside).
    pub(super) row_act: &'a [usize],
    /// Number of free variables (the first constraint node).
    pub(super) nf: usize,
    /// Number of columns.
    pub(super) nc: usize,
}
