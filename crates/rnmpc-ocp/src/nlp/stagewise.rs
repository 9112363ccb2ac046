//! The structure-exploiting backend of the KKT system for problems that declare their
//! stages ([`Nlp::stages`](super::Nlp::stages)): a block-tridiagonal `L D L^T` with
//! dense stage blocks, eliminated from the last stage to the first like a Riccati
//! recursion.
//!
//! Every node of `K` (a free variable or an active constraint row) carries the stage of
//! its variable or row; an entry of `K` may join nodes of the same stage or of adjacent
//! stages only (checked by the analysis). Numbering the stages backwards (block 0 is
//! the last stage) makes `K` block tridiagonal,
//!
//! ```text
//!     K = [ K_00  E_0'              ]
//!         [ E_0   K_11  E_1'        ]
//!         [       E_1   K_22  ...   ]
//! ```
//!
//! and the factorisation is the block recursion `S_0 = K_00`,
//! `S_{t+1} = K_{t+1,t+1} - E_t S_t^-1 E_t'`, each `S_t = L_t D_t L_t'` factorised
//! densely. For an OCP, block `t` holds stage `k`'s states, inputs and rows and the
//! dynamics rows that define `x_k`; eliminating it passes the cost-to-go to the
//! previous stage's states and inputs, and an input is pivoted once the cost-to-go of
//! everything after it is in its Hessian (`R + B' P B`), so an input that only acts
//! through the dynamics still has a non-zero pivot. Only the nodes of block `t + 1`
//! that `E_t` touches (the coupling set `C_t`: the previous stage's states and inputs)
//! receive an update, so each block works on one dense matrix `W_t` of its nodes
//! followed by `C_t`: eliminating the block's columns of `W_t` leaves
//! `-E_t S_t^-1 E_t'` in its trailing `C_t x C_t` block, which is added to the next
//! block's matrix. The cost is `b^3 / 3 + b^2 c + b c^2` per stage for `b` nodes and
//! `c` coupling nodes, linear in the number of stages.
//!
//! Pivoting is the sparse backend's ([`Ldlt`](super::ldlt::Ldlt)): none, except for
//! pivot pairs, which sit next to each other in their stage (variable, then row) and are
//! pivoted as two 1x1 pivots when `|s11| >= alpha |s12|` (Bunch and Kaufman's `alpha`)
//! and as one 2x2 block otherwise. The signs of `D` (the determinant and trace of a 2x2
//! block) give the inertia of `K` by Sylvester's law, exactly as the sparse backend's,
//! for the interior-point iteration's inertia correction. Within a stage the order is:
//! each paired variable followed by its row, the other variables, the other rows, each
//! group in the order of `K`.
//!
//! **Kernels.** Each `W_t` is a lower triangle stored by columns, column `j` holding
//! rows `4 floor(j / 4)` to `n_pad` (`n` rounded up to a multiple of 4, the padding rows
//! zero): every column operation then runs over whole groups of four rows, which the
//! vector instructions of the machine take at once (dispatched by `pulp`; the few rows
//! above the diagonal that this touches hold nothing the factor reads). The
//! elimination is right-looking over panels of four columns, each panel factorised
//! left-looking and applied to every later column with four columns' multipliers at a
//! time; the solves go over the same groups of four. The operations are plain
//! multiplications and additions in a fixed order, so the results are the same on every
//! machine. The symbolic analysis (the block of every slot of `K`, the dense positions,
//! the transfer of each Schur update) is done once; a factorisation zeroes each block's
//! matrix, scatters the values and runs the recursion, without allocating.

use pulp::Simd;

use super::kkt::NONE;
use super::linear_solver::{FactorOutcome, Inertia, KktPattern, LinearSolver, solve_block};
use super::types::SolverError;

/// Bunch and Kaufman's `alpha = (1 + sqrt 17) / 8`, the pivot-pair test's threshold.
const ALPHA: f64 = 0.640_388_203_202_208_4;

/// Rows per group of the kernels (the vector width in `f64` of the widest vector
/// instructions `pulp` dispatches to on x86-64).
const GROUP: usize = 4;

/// Columns per panel of the elimination (a pivot pair at a panel's end widens it by one).
const PANEL: usize = 4;

/// Row stride of the panel's entries before scaling.
const PANEL_LD: usize = PANEL + 1;

/// The first row stored in column `j`.
#[inline(always)]
fn first_row(j: usize) -> usize {
    j & !(GROUP - 1)
}

/// One block of the recursion: its nodes in elimination order, then the coupling set of
/// the next block, and where its dense matrix lives.
#[derive(Debug, Clone)]
struct StageBlock {
    /// Nodes of the block (`own` of them), in elimination order.
    own: usize,
    /// Dimension of the block's dense matrix: `own` plus the coupling set.
    n: usize,
    /// `n` rounded up to a multiple of [`GROUP`].
    n_pad: usize,
    /// Offset of the block's matrix in the value buffer.
    offset: usize,
    /// Length of the block's matrix.
    len: usize,
    /// Offset of the block's first node in the eliminated numbering.
    start: usize,
    /// Eliminated positions of the coupling set (nodes of the next block).
    coupling: Vec<usize>,
    /// Start of each column in the block's matrix (column `j` holds rows
    /// `first_row(j)..n_pad`).
    cols: Vec<usize>,
    /// The slots of `K` scattered into this block's matrix: `slots[slot_range]`.
    slot_range: (usize, usize),
    /// `(source in this block's matrix, destination in the next block's)` of each
    /// lower-triangle entry of the Schur update, both relative to the blocks' offsets.
    transfer: Vec<(usize, usize)>,
}

impl StageBlock {
    /// Position of entry `(i, j)`, `i >= j`, in the block's matrix.
    fn at(&self, i: usize, j: usize) -> usize {
        self.cols[j] + i - first_row(j)
    }

    /// The block's part of a solve's vector `y` (eliminated numbering) into `z`: its own
    /// nodes, the coupling set, zero padding.
    #[inline(always)]
    fn gather(&self, y: &[f64], z: &mut [f64]) {
        z[..self.own].copy_from_slice(&y[self.start..self.start + self.own]);
        for (zq, &q) in z[self.own..self.n].iter_mut().zip(&self.coupling) {
            *zq = y[q];
        }
        z[self.n..].fill(0.0);
    }
}

/// The block-tridiagonal `L D L^T` over the stages (see the module docs).
#[derive(Debug)]
pub(crate) struct StagewiseLdlt {
    dim: usize,
    stages: Vec<StageBlock>,
    /// `fwd[p]`: the node of `K` eliminated at position `p`.
    fwd: Vec<usize>,
    /// Whether position `p` is the variable of a pivot pair (its row is at `p + 1`).
    pair_first: Vec<bool>,
    /// Whether the pair at `p` was pivoted as one 2x2 block (last factorisation; false
    /// outside pivot pairs).
    block: Vec<bool>,
    /// Pivots: `d[p]`, and the off-diagonal of a 2x2 block at its first position.
    d: Vec<f64>,
    off: Vec<f64>,
    /// The blocks' dense matrices (the factor after a factorisation).
    values: Vec<f64>,
    /// `(slot of K, position in its block's matrix)`, grouped by block.
    slots: Vec<(usize, usize)>,
    /// The permuted right-hand side of a solve.
    y: Vec<f64>,
    /// One block's part of a solve: its nodes, then its coupling set, then zero padding.
    z: Vec<f64>,
    /// The current panel's entries before scaling ([`StageMatrix::u`]).
    panel: Vec<f64>,
}

impl StagewiseLdlt {
    /// The analysis of `p` with `stage[i]` the stage of node `i`.
    fn analyse_stages(p: &KktPattern<'_>, stage: &[usize]) -> Result<Self, SolverError> {
        let dim = p.dim;
        let fail = |what: String| Err(SolverError::SymbolicFactorization(what));
        if stage.len() != dim {
            return fail(format!(
                "stage structure of {} nodes for a KKT matrix of dimension {dim}",
                stage.len()
            ));
        }
        // stages present, numbered densely in increasing order
        let mut ids: Vec<usize> = stage.to_vec();
        ids.sort_unstable();
        ids.dedup();
        // blocks are eliminated from the last stage to the first (block 0 is the last
        // stage), the order of a Riccati recursion
        let nb = ids.len();
        let block_of = |i: usize| nb - 1 - ids.binary_search(&stage[i]).unwrap_or(0);
        let node_block: Vec<usize> = (0..dim).map(block_of).collect();
        for c in 0..dim {
            for &r in &p.row_idx[p.col_ptr[c]..p.col_ptr[c + 1]] {
                let (a, b) = (node_block[r], node_block[c]);
                if a.abs_diff(b) > 1 || ids[nb - 1 - a].abs_diff(ids[nb - 1 - b]) > 1 {
                    return fail(format!(
                        "KKT entry ({r}, {c}) joins stages {} and {}, which are not adjacent",
                        stage[r], stage[c]
                    ));
                }
            }
        }
        for &(j, i) in p.pivot_pairs {
            if node_block[j] != node_block[i] {
                return fail(format!(
                    "pivot pair ({j}, {i}) spans stages {} and {}",
                    stage[j], stage[i]
                ));
            }
        }
        // elimination order: per stage, paired variables each followed by its row, the
        // other primal nodes, the other rows
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); nb];
        for i in 0..dim {
            members[node_block[i]].push(i);
        }
        let mut fwd = Vec::with_capacity(dim);
        let mut pair_first = vec![false; dim];
        let mut starts = Vec::with_capacity(nb);
        for nodes in &members {
            starts.push(fwd.len());
            for &i in nodes {
                if i < p.n_primal && p.partner[i] != NONE {
                    pair_first[fwd.len()] = true;
                    fwd.push(i);
                    fwd.push(p.partner[i]);
                }
            }
            for &i in nodes {
                if i < p.n_primal && p.partner[i] == NONE {
                    fwd.push(i);
                }
            }
            for &i in nodes {
                if i >= p.n_primal && p.partner[i] == NONE {
                    fwd.push(i);
                }
            }
        }
        let mut inv = vec![NONE; dim];
        for (pos, &i) in fwd.iter().enumerate() {
            inv[i] = pos;
        }
        // coupling sets: nodes of stage t + 1 with an entry into stage t
        let mut coupling: Vec<Vec<usize>> = vec![Vec::new(); nb];
        for c in 0..dim {
            for &r in &p.row_idx[p.col_ptr[c]..p.col_ptr[c + 1]] {
                let (a, b) = (node_block[r], node_block[c]);
                if a != b {
                    let (t, later) = if a < b { (a, c) } else { (b, r) };
                    coupling[t].push(inv[later]);
                }
            }
        }
        for set in &mut coupling {
            set.sort_unstable();
            set.dedup();
        }
        let mut stages = Vec::with_capacity(nb);
        let mut offset = 0;
        for t in 0..nb {
            let own = members[t].len();
            let n = own + coupling[t].len();
            let n_pad = n.div_ceil(GROUP) * GROUP;
            let mut cols = Vec::with_capacity(n);
            let mut len = 0;
            for j in 0..n {
                cols.push(len);
                len += n_pad - first_row(j);
            }
            stages.push(StageBlock {
                own,
                n,
                n_pad,
                offset,
                len,
                start: starts[t],
                coupling: std::mem::take(&mut coupling[t]),
                cols,
                slot_range: (0, 0),
                transfer: Vec::new(),
            });
            offset += len;
        }
        // local position of an eliminated position `pos` in block `t`'s matrix
        let local = |stages: &[StageBlock], t: usize, pos: usize| -> usize {
            let s = &stages[t];
            if pos >= s.start && pos < s.start + s.own {
                pos - s.start
            } else {
                s.own + s.coupling.binary_search(&pos).expect("coupling node")
            }
        };
        let dest = |stages: &[StageBlock], t: usize, a: usize, b: usize| -> usize {
            let (la, lb) = (local(stages, t, a), local(stages, t, b));
            stages[t].at(la.max(lb), la.min(lb))
        };
        let mut by_stage: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nb];
        for c in 0..dim {
            for slot in p.col_ptr[c]..p.col_ptr[c + 1] {
                let r = p.row_idx[slot];
                let t = node_block[r].min(node_block[c]);
                by_stage[t].push((slot, dest(&stages, t, inv[r], inv[c])));
            }
        }
        let mut slots = Vec::with_capacity(p.row_idx.len());
        for (t, list) in by_stage.iter().enumerate() {
            let a = slots.len();
            slots.extend_from_slice(list);
            stages[t].slot_range = (a, slots.len());
        }
        for t in 0..nb.saturating_sub(1) {
            let mut transfer = Vec::new();
            let s = &stages[t];
            for (qc, &pc) in s.coupling.iter().enumerate() {
                for (qr, &pr) in s.coupling.iter().enumerate().skip(qc) {
                    let src = s.at(s.own + qr, s.own + qc);
                    transfer.push((src, dest(&stages, t + 1, pr, pc)));
                }
            }
            stages[t].transfer = transfer;
        }
        let max_pad = stages.iter().map(|s| s.n_pad).max().unwrap_or(0);
        Ok(Self {
            dim,
            stages,
            fwd,
            pair_first,
            block: vec![false; dim],
            d: vec![0.0; dim],
            off: vec![0.0; dim],
            values: vec![0.0; offset],
            slots,
            y: vec![0.0; dim],
            z: vec![0.0; max_pad],
            panel: vec![0.0; max_pad * PANEL_LD],
        })
    }

    /// Number of stages.
    #[cfg(test)]
    pub(crate) fn num_stages(&self) -> usize {
        self.stages.len()
    }
}

/// `dst -= sum_c f[c] head[offs[c]..][..len]` (`len = dst.len()`), four sources at a
/// time in the machine's vector registers (`S`); a group of four zero `f` is skipped.
/// Each element is `x - ((f0 a0 + f1 a1) + (f2 a2 + f3 a3))`, whatever the vector
/// width.
#[inline(always)]
fn fused<S: Simd>(simd: S, dst: &mut [f64], head: &[f64], offs: &[usize], f: &[f64]) {
    let len = dst.len();
    let src = |c: usize| S::as_simd_f64s(&head[offs[c]..offs[c] + len]);
    let (dv, dt) = S::as_mut_simd_f64s(dst);
    let end = f.len();
    let mut c = 0;
    while c + 4 <= end {
        let (f0, f1, f2, f3) = (f[c], f[c + 1], f[c + 2], f[c + 3]);
        if f0 != 0.0 || f1 != 0.0 || f2 != 0.0 || f3 != 0.0 {
            let ((v0, t0), (v1, t1), (v2, t2), (v3, t3)) =
                (src(c), src(c + 1), src(c + 2), src(c + 3));
            let (g0, g1, g2, g3) = (
                simd.splat_f64s(f0),
                simd.splat_f64s(f1),
                simd.splat_f64s(f2),
                simd.splat_f64s(f3),
            );
            for ((((x, &a0), &a1), &a2), &a3) in dv.iter_mut().zip(v0).zip(v1).zip(v2).zip(v3) {
                let l = simd.add_f64s(simd.mul_f64s(g0, a0), simd.mul_f64s(g1, a1));
                let r = simd.add_f64s(simd.mul_f64s(g2, a2), simd.mul_f64s(g3, a3));
                *x = simd.sub_f64s(*x, simd.add_f64s(l, r));
            }
            for ((((x, &a0), &a1), &a2), &a3) in dt.iter_mut().zip(t0).zip(t1).zip(t2).zip(t3) {
                *x -= (f0 * a0 + f1 * a1) + (f2 * a2 + f3 * a3);
            }
        }
        c += 4;
    }
    match end - c {
        3 => {
            let (f0, f1, f2) = (f[c], f[c + 1], f[c + 2]);
            let ((v0, t0), (v1, t1), (v2, t2)) = (src(c), src(c + 1), src(c + 2));
            let (g0, g1, g2) = (
                simd.splat_f64s(f0),
                simd.splat_f64s(f1),
                simd.splat_f64s(f2),
            );
            for (((x, &a0), &a1), &a2) in dv.iter_mut().zip(v0).zip(v1).zip(v2) {
                let l = simd.add_f64s(simd.mul_f64s(g0, a0), simd.mul_f64s(g1, a1));
                *x = simd.sub_f64s(*x, simd.add_f64s(l, simd.mul_f64s(g2, a2)));
            }
            for (((x, &a0), &a1), &a2) in dt.iter_mut().zip(t0).zip(t1).zip(t2) {
                *x -= (f0 * a0 + f1 * a1) + f2 * a2;
            }
        }
        2 => {
            let (f0, f1) = (f[c], f[c + 1]);
            if f0 != 0.0 || f1 != 0.0 {
                let ((v0, t0), (v1, t1)) = (src(c), src(c + 1));
                let (g0, g1) = (simd.splat_f64s(f0), simd.splat_f64s(f1));
                for ((x, &a0), &a1) in dv.iter_mut().zip(v0).zip(v1) {
                    let l = simd.add_f64s(simd.mul_f64s(g0, a0), simd.mul_f64s(g1, a1));
                    *x = simd.sub_f64s(*x, l);
                }
                for ((x, &a0), &a1) in dt.iter_mut().zip(t0).zip(t1) {
                    *x -= f0 * a0 + f1 * a1;
                }
            }
        }
        1 => {
            let f0 = f[c];
            if f0 != 0.0 {
                let (v0, t0) = src(c);
                let g0 = simd.splat_f64s(f0);
                for (x, &a0) in dv.iter_mut().zip(v0) {
                    *x = simd.sub_f64s(*x, simd.mul_f64s(g0, a0));
                }
                for (x, &a0) in dt.iter_mut().zip(t0) {
                    *x -= f0 * a0;
                }
            }
        }
        _ => {}
    }
}

/// `out[a] = sum_i w[starts[a] + i] z[i]` for up to four columns (`z.len()` a multiple
/// of [`GROUP`]), group by group of rows, sharing the loads of `z`.
#[inline(always)]
fn dots(w: &[f64], starts: &[usize], z: &[f64], out: &mut [f64; 4]) {
    let len = z.len();
    let mut acc = [[0.0f64; GROUP]; 4];
    for (a, &st) in starts.iter().enumerate() {
        let col = &w[st..st + len];
        for (cz, cc) in z.chunks_exact(GROUP).zip(col.chunks_exact(GROUP)) {
            for l in 0..GROUP {
                acc[a][l] += cc[l] * cz[l];
            }
        }
    }
    for a in 0..starts.len() {
        let s = &acc[a];
        out[a] = (s[0] + s[1]) + (s[2] + s[3]);
    }
}

/// The pivots of one block (slices of the positions `0..own`).
struct Pivots<'a> {
    pair_first: &'a [bool],
    block: &'a mut [bool],
    d: &'a mut [f64],
    off: &'a mut [f64],
}

/// One block's dense matrix and the current panel's entries before scaling, for
/// [`eliminate`].
struct StageMatrix<'a, S: Simd> {
    /// The vector instructions.
    simd: S,
    /// The matrix (see [`StageBlock::cols`]).
    w: &'a mut [f64],
    /// Column starts of `w`.
    cs: &'a [usize],
    /// Rows of `w`, padded.
    n_pad: usize,
    /// Row `i`'s entries in the panel's pivot columns before scaling,
    /// `u[i * PANEL_LD + c]` for the panel's `c`-th column (`D L'` by rows).
    u: &'a mut [f64],
}

impl<S: Simd> StageMatrix<'_, S> {
    /// Position of entry `(i, j)`.
    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> usize {
        self.cs[j] + i - first_row(j)
    }

    /// `W[k.., k] -= sum_c L[k.., first + c] f_c` over the panel's pivots
    /// `first..first + count`, with `f_c = d_c L_kc` (1x1) or `D_b [L_kc, L_k,c+1]` (2x2
    /// block `D_b`): row `k` of `u`. Runs over the whole groups of rows from
    /// `first_row(k)`.
    #[inline(always)]
    fn update(&mut self, k: usize, first: usize, count: usize) {
        if count == 0 {
            return;
        }
        let k0 = first_row(k);
        let len = self.n_pad - k0;
        let mut offs = [0usize; PANEL_LD];
        for (c, o) in offs[..count].iter_mut().enumerate() {
            *o = self.at(k0, first + c);
        }
        let f = &self.u[k * PANEL_LD..k * PANEL_LD + count];
        let (head, tail) = self.w.split_at_mut(self.cs[k]);
        fused(self.simd, &mut tail[..len], head, &offs[..count], f);
    }

    /// The panel `first..first + count` applied to the columns `from..n` (right-looking):
    /// `W[.., k] -= sum_c L[.., first + c] f_c(k)` with `f_c(k)` row `k` of `u`. Columns
    /// whose storage starts in the same group of rows are stored one after the other
    /// with the same length, so each such group of up to four targets takes one pass
    /// over the rows with the sources' vectors loaded once (a 4 x 4 product per group
    /// of rows).
    #[inline(always)]
    fn update_trailing(&mut self, first: usize, count: usize, from: usize, n: usize) {
        let simd = self.simd;
        let mut k = from;
        while k < n {
            let k0 = first_row(k);
            let kend = (k0 + GROUP).min(n);
            let nt = kend - k;
            let len = self.n_pad - k0;
            let mut offs = [0usize; PANEL_LD];
            for (c, o) in offs[..count].iter_mut().enumerate() {
                *o = self.at(k0, first + c);
            }
            let mut f = [[0.0f64; PANEL_LD]; GROUP];
            for (t, ft) in f[..nt].iter_mut().enumerate() {
                let row = &self.u[(k + t) * PANEL_LD..(k + t) * PANEL_LD + count];
                ft[..count].copy_from_slice(row);
            }
            debug_assert!(len.is_multiple_of(S::F64_LANES), "whole vectors per column");
            let (head, tail) = self.w.split_at_mut(self.cs[k]);
            let block = &mut tail[..nt * len];
            let mut c = 0;
            while c < count {
                let width = (count - c).min(4);
                let mut src: [&[S::f64s]; 4] = [&[]; 4];
                for a in 0..width {
                    src[a] = S::as_simd_f64s(&head[offs[c + a]..offs[c + a] + len]).0;
                }
                let mut g = [[simd.splat_f64s(0.0); 4]; GROUP];
                for t in 0..nt {
                    for a in 0..width {
                        g[t][a] = simd.splat_f64s(f[t][c + a]);
                    }
                }
                if nt == GROUP && width == 4 {
                    // the 4 x 4 product, row group by row group
                    let (c0, rest) = block.split_at_mut(len);
                    let (c1, rest) = rest.split_at_mut(len);
                    let (c2, c3) = rest.split_at_mut(len);
                    let (d0, d1, d2, d3) = (
                        S::as_mut_simd_f64s(c0).0,
                        S::as_mut_simd_f64s(c1).0,
                        S::as_mut_simd_f64s(c2).0,
                        S::as_mut_simd_f64s(&mut c3[..len]).0,
                    );
                    let rows = d0
                        .iter_mut()
                        .zip(d1.iter_mut())
                        .zip(d2.iter_mut())
                        .zip(d3.iter_mut())
                        .zip(src[0].iter().zip(src[1]).zip(src[2]).zip(src[3]));
                    for ((((x0, x1), x2), x3), (((&a0, &a1), &a2), &a3)) in rows {
                        for (x, gt) in [x0, x1, x2, x3].into_iter().zip(&g) {
                            let l =
                                simd.add_f64s(simd.mul_f64s(gt[0], a0), simd.mul_f64s(gt[1], a1));
                            let r =
                                simd.add_f64s(simd.mul_f64s(gt[2], a2), simd.mul_f64s(gt[3], a3));
                            *x = simd.sub_f64s(*x, simd.add_f64s(l, r));
                        }
                    }
                    c += width;
                    continue;
                }
                for (t, col) in block.chunks_exact_mut(len).enumerate() {
                    let gt = &g[t];
                    let dv = S::as_mut_simd_f64s(col).0;
                    match width {
                        4 => {
                            let rows = dv
                                .iter_mut()
                                .zip(src[0])
                                .zip(src[1])
                                .zip(src[2])
                                .zip(src[3]);
                            for ((((x, &a0), &a1), &a2), &a3) in rows {
                                let l = simd
                                    .add_f64s(simd.mul_f64s(gt[0], a0), simd.mul_f64s(gt[1], a1));
                                let r = simd
                                    .add_f64s(simd.mul_f64s(gt[2], a2), simd.mul_f64s(gt[3], a3));
                                *x = simd.sub_f64s(*x, simd.add_f64s(l, r));
                            }
                        }
                        3 => {
                            let rows = dv.iter_mut().zip(src[0]).zip(src[1]).zip(src[2]);
                            for (((x, &a0), &a1), &a2) in rows {
                                let l = simd
                                    .add_f64s(simd.mul_f64s(gt[0], a0), simd.mul_f64s(gt[1], a1));
                                *x = simd.sub_f64s(*x, simd.add_f64s(l, simd.mul_f64s(gt[2], a2)));
                            }
                        }
                        2 => {
                            for ((x, &a0), &a1) in dv.iter_mut().zip(src[0]).zip(src[1]) {
                                let l = simd
                                    .add_f64s(simd.mul_f64s(gt[0], a0), simd.mul_f64s(gt[1], a1));
                                *x = simd.sub_f64s(*x, l);
                            }
                        }
                        _ => {
                            for (x, &a0) in dv.iter_mut().zip(src[0]) {
                                *x = simd.sub_f64s(*x, simd.mul_f64s(gt[0], a0));
                            }
                        }
                    }
                }
                c += width;
            }
            k = kend;
        }
    }

    /// Records column `j`'s entries in rows `from..n_pad` before scaling as the panel's
    /// column `c`.
    #[inline(always)]
    fn record(&mut self, j: usize, c: usize, from: usize) {
        let base = self.at(from, j);
        let col = &self.w[base..base + self.n_pad - from];
        for (i, &v) in (from..self.n_pad).zip(col) {
            self.u[i * PANEL_LD + c] = v;
        }
    }

    /// `W[from.., j] *= s`.
    #[inline(always)]
    fn scale(&mut self, j: usize, from: usize, s: f64) {
        let base = self.at(from, j);
        for v in &mut self.w[base..base + self.n_pad - from] {
            *v *= s;
        }
    }
}

/// Factorises the first `own` columns of one block's matrix and leaves the Schur
/// complement of the rest in its trailing `(n - own) x (n - own)` block: right-looking
/// over panels of [`PANEL`] columns, each panel factorised left-looking and then
/// applied to every later column at once.
#[inline(always)]
fn eliminate<S: Simd>(
    mut m: StageMatrix<'_, S>,
    own: usize,
    n: usize,
    piv: Pivots<'_>,
    inertia: &mut Inertia,
) -> FactorOutcome {
    let mut p = 0;
    while p < own {
        let mut q = (p + PANEL).min(own);
        if piv.pair_first[q - 1] {
            q += 1;
        }
        let mut j = p;
        while j < q {
            m.update(j, p, j - p);
            let cj = m.at(j, j);
            if piv.pair_first[j] {
                m.update(j + 1, p, j - p);
                let cq = m.at(j + 1, j + 1);
                let (s11, s12, s22) = (m.w[cj], m.w[cj + 1], m.w[cq]);
                if s11.abs() < ALPHA * s12.abs() {
                    // one 2x2 block: [L_ij, L_i,j+1] = [a_i, b_i] D_b^-1 below it
                    let det = s11 * s22 - s12 * s12;
                    if !det.is_finite() {
                        return FactorOutcome::NonFinite;
                    }
                    if !inertia.count_block(det, s11 + s22) {
                        return FactorOutcome::Singular;
                    }
                    piv.block[j] = true;
                    piv.d[j] = s11;
                    piv.d[j + 1] = s22;
                    piv.off[j] = s12;
                    m.record(j, j - p, j + 2);
                    m.record(j + 1, j + 1 - p, j + 2);
                    let (a0, b0) = (m.at(j + 2, j), m.at(j + 2, j + 1));
                    let w = &mut *m.w;
                    for i in 0..m.n_pad - j - 2 {
                        let (a, b) = (w[a0 + i], w[b0 + i]);
                        w[a0 + i] = (s22 * a - s12 * b) / det;
                        w[b0 + i] = (s11 * b - s12 * a) / det;
                    }
                    w[cj + 1] = 0.0;
                    j += 2;
                    continue;
                }
                piv.block[j] = false;
            }
            let dj = m.w[cj];
            if !dj.is_finite() {
                return FactorOutcome::NonFinite;
            }
            if !inertia.count_single(dj) {
                return FactorOutcome::Singular;
            }
            piv.d[j] = dj;
            m.record(j, j - p, j + 1);
            m.scale(j, j + 1, 1.0 / dj);
            if piv.pair_first[j] {
                // the pair's row was updated by the panel's pivots before `j`; add `j`'s
                // part, then pivot on it
                let f = m.u[(j + 1) * PANEL_LD + j - p];
                let (src0, dst0) = (m.at(j + 1, j), m.at(j + 1, j + 1));
                let len = m.n_pad - j - 1;
                if f != 0.0 {
                    let (head, tail) = m.w.split_at_mut(dst0);
                    for (x, &v) in tail[..len].iter_mut().zip(&head[src0..src0 + len]) {
                        *x -= f * v;
                    }
                }
                let dq = m.w[dst0];
                if !dq.is_finite() {
                    return FactorOutcome::NonFinite;
                }
                if !inertia.count_single(dq) {
                    return FactorOutcome::Singular;
                }
                piv.d[j + 1] = dq;
                m.record(j + 1, j + 1 - p, j + 2);
                m.scale(j + 1, j + 2, 1.0 / dq);
                j += 2;
                continue;
            }
            j += 1;
        }
        // the panel applied to every later column (the coupling set's columns too:
        // the Schur complement)
        m.update_trailing(p, q - p, q, n);
        p = q;
    }
    FactorOutcome::Ok(Inertia::default())
}

impl StagewiseLdlt {
    /// The factorisation (see [`LinearSolver::factor`]), compiled for the machine's
    /// vector instructions by the caller.
    #[inline(always)]
    fn factor_kernel<S: Simd>(&mut self, simd: S, values: &[f64]) -> FactorOutcome {
        let mut inertia = Inertia::default();
        let nb = self.stages.len();
        for t in 0..nb {
            let s = &self.stages[t];
            let (offset, len, own, start) = (s.offset, s.len, s.own, s.start);
            let rest = &mut self.values[offset..];
            let w = &mut rest[..len];
            // this block's entries of K, on top of the previous block's Schur update
            // (already added into `w`, which the previous block zeroed first)
            if t == 0 {
                w.fill(0.0);
            }
            for &(slot, pos) in &self.slots[s.slot_range.0..s.slot_range.1] {
                w[pos] += values[slot];
            }
            let piv = Pivots {
                pair_first: &self.pair_first[start..start + own],
                block: &mut self.block[start..start + own],
                d: &mut self.d[start..start + own],
                off: &mut self.off[start..start + own],
            };
            let m = StageMatrix {
                simd,
                w,
                cs: &s.cols,
                n_pad: s.n_pad,
                u: &mut self.panel[..s.n_pad * PANEL_LD],
            };
            match eliminate(m, own, s.n, piv, &mut inertia) {
                FactorOutcome::Ok(_) => {}
                other => return other,
            }
            if t + 1 < nb {
                let next = &self.stages[t + 1];
                let (cur, after) = rest.split_at_mut(len);
                let wn = &mut after[..next.len];
                wn.fill(0.0);
                for &(src, dst) in &s.transfer {
                    wn[dst] += cur[src];
                }
            }
        }
        FactorOutcome::Ok(inertia)
    }

    /// The solve (see [`LinearSolver::solve_in_place`]), compiled for the machine's
    /// vector instructions by the caller.
    #[inline(always)]
    fn solve_kernel<S: Simd>(&mut self, simd: S, rhs: &mut [f64]) {
        let y = &mut self.y;
        for (p, &i) in self.fwd.iter().enumerate() {
            y[p] = rhs[i];
        }
        // forward: L^-1, block by block on [own nodes | coupling set | padding], four
        // columns of L at a time
        for s in &self.stages {
            let (n, own, st, n_pad) = (s.n, s.own, s.start, s.n_pad);
            let w = &self.values[s.offset..s.offset + s.len];
            let z = &mut self.z[..n_pad];
            s.gather(y, z);
            let mut p = 0;
            while p < own {
                let g = (own - p).min(GROUP);
                // the group's own rows and those up to the next group boundary
                let top = (p + GROUP).min(n_pad);
                for a in 0..g {
                    let v = z[p + a];
                    if v != 0.0 {
                        let ca = s.at(p + a + 1, p + a);
                        for (b, zb) in z[p + a + 1..top].iter_mut().enumerate() {
                            *zb -= w[ca + b] * v;
                        }
                    }
                }
                if top < n_pad {
                    let mut offs = [0usize; PANEL_LD];
                    let mut f = [0.0; PANEL_LD];
                    for a in 0..g {
                        offs[a] = s.at(top, p + a);
                        f[a] = z[p + a];
                    }
                    let (_, tail) = z.split_at_mut(top);
                    fused(simd, tail, w, &offs[..g], &f[..g]);
                }
                p += g;
            }
            y[st..st + own].copy_from_slice(&z[..own]);
            for (&zq, &q) in z[own..n].iter().zip(&s.coupling) {
                y[q] = zq;
            }
        }
        // D^-1
        let mut p = 0;
        while p < self.dim {
            if self.block[p] {
                let (head, tail) = y.split_at_mut(p + 1);
                solve_block(
                    self.d[p],
                    self.d[p + 1],
                    self.off[p],
                    &mut head[p],
                    &mut tail[0],
                );
                p += 2;
            } else {
                y[p] /= self.d[p];
                p += 1;
            }
        }
        // backward: L^-T, the same groups of four columns in reverse
        for s in self.stages.iter().rev() {
            let (own, st, n_pad) = (s.own, s.start, s.n_pad);
            let w = &self.values[s.offset..s.offset + s.len];
            let z = &mut self.z[..n_pad];
            s.gather(y, z);
            let groups = own.div_ceil(GROUP);
            for gi in (0..groups).rev() {
                let p = gi * GROUP;
                let g = (own - p).min(GROUP);
                let top = (p + GROUP).min(n_pad);
                if top < n_pad {
                    let mut starts = [0usize; 4];
                    for a in 0..g {
                        starts[a] = s.at(top, p + a);
                    }
                    let mut out = [0.0; 4];
                    dots(w, &starts[..g], &z[top..n_pad], &mut out);
                    for a in 0..g {
                        z[p + a] -= out[a];
                    }
                }
                for a in (0..g).rev() {
                    let ca = s.at(p + a + 1, p + a);
                    let mut acc = z[p + a];
                    for (b, &zb) in z[p + a + 1..top].iter().enumerate() {
                        acc -= w[ca + b] * zb;
                    }
                    z[p + a] = acc;
                }
            }
            y[st..st + own].copy_from_slice(&z[..own]);
        }
        for (p, &i) in self.fwd.iter().enumerate() {
            rhs[i] = y[p];
        }
    }
}

/// [`StagewiseLdlt::factor_kernel`] under `pulp`'s dispatch.
struct FactorOp<'a> {
    ldlt: &'a mut StagewiseLdlt,
    values: &'a [f64],
}

impl pulp::WithSimd for FactorOp<'_> {
    type Output = FactorOutcome;
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> FactorOutcome {
        // the kernels run over whole groups of rows: vectors wider than a group (an
        // AVX-512 build of pulp) take the scalar path
        if !GROUP.is_multiple_of(S::F64_LANES) {
            return self.ldlt.factor_kernel(pulp::Scalar::new(), self.values);
        }
        self.ldlt.factor_kernel(simd, self.values)
    }
}

/// [`StagewiseLdlt::solve_kernel`] under `pulp`'s dispatch.
struct SolveOp<'a> {
    ldlt: &'a mut StagewiseLdlt,
    rhs: &'a mut [f64],
}

impl pulp::WithSimd for SolveOp<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        if !GROUP.is_multiple_of(S::F64_LANES) {
            return self.ldlt.solve_kernel(pulp::Scalar::new(), self.rhs);
        }
        self.ldlt.solve_kernel(simd, self.rhs);
    }
}

impl LinearSolver for StagewiseLdlt {
    fn analyse(p: &KktPattern<'_>) -> Result<Self, SolverError> {
        match p.stage {
            Some(stage) => Self::analyse_stages(p, stage),
            None => Err(SolverError::SymbolicFactorization(
                "the stagewise backend needs the stage of every node".into(),
            )),
        }
    }

    fn factor(&mut self, values: &[f64]) -> FactorOutcome {
        pulp::Arch::new().dispatch(FactorOp { ldlt: self, values })
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        pulp::Arch::new().dispatch(SolveOp { ldlt: self, rhs });
    }

    fn factor_nnz(&self) -> usize {
        self.stages
            .iter()
            .map(|s| s.own * (s.own - 1) / 2 + s.own * (s.n - s.own))
            .sum::<usize>()
            + self.dim
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nlp::kkt::KktMatrix;
    use crate::nlp::kkt::tests::{dense_inertia, rng};
    use crate::nlp::ldlt::Ldlt;
    use crate::nlp::linear_solver::Staged;

    /// The pattern of an OCP's Newton matrix over `stages` stages: per stage `nx` states
    /// and `nu` inputs (no input at the last stage), `ni` inequality rows on them, and the
    /// `nx` rows that define the stage's states (from the previous stage's states and
    /// inputs; an initial-state row at stage 0). Returns the dimension, `n_primal`, the
    /// Hessian and Jacobian entries, the pivot pairs (each state with its defining row)
    /// and the stage of every node.
    #[allow(clippy::type_complexity)]
    fn ocp_pattern(
        stages: usize,
        nx: usize,
        nu: usize,
        ni: usize,
    ) -> (
        usize,
        usize,
        Vec<(usize, usize)>,
        Vec<(usize, usize)>,
        Vec<(usize, usize)>,
        Vec<usize>,
    ) {
        let mut var = Vec::new(); // (stage, is_state)
        let mut x_of = Vec::new();
        let mut u_of = Vec::new();
        for t in 0..stages {
            x_of.push((var.len()..var.len() + nx).collect::<Vec<_>>());
            var.extend((0..nx).map(|_| (t, true)));
            let nu_t = if t + 1 < stages { nu } else { 0 };
            u_of.push((var.len()..var.len() + nu_t).collect::<Vec<_>>());
            var.extend((0..nu_t).map(|_| (t, false)));
        }
        let nf = var.len();
        let mut stage: Vec<usize> = var.iter().map(|v| v.0).collect();
        let mut hess = Vec::new();
        for t in 0..stages {
            let z: Vec<usize> = x_of[t].iter().chain(&u_of[t]).copied().collect();
            for (a, &i) in z.iter().enumerate() {
                for &j in &z[..=a] {
                    hess.push((i, j));
                }
            }
        }
        let mut jac = Vec::new();
        let mut pairs = Vec::new();
        let mut row = nf;
        for t in 0..stages {
            // the rows defining x_t
            for (i, &xi) in x_of[t].iter().enumerate() {
                jac.push((row, xi));
                if t > 0 {
                    for &j in x_of[t - 1].iter().chain(&u_of[t - 1]) {
                        jac.push((row, j));
                    }
                }
                let _ = i;
                pairs.push((xi, row));
                stage.push(t);
                row += 1;
            }
            for _ in 0..ni {
                for &j in x_of[t].iter().chain(&u_of[t]) {
                    jac.push((row, j));
                }
                stage.push(t);
                row += 1;
            }
        }
        (row, nf, hess, jac, pairs, stage)
    }

    /// Random values on the pattern: Hessians with a diagonal of either sign (some
    /// zero, so that pivot pairs take 2x2 blocks), Jacobians, and `-D` on the rows
    /// (zero on the defining rows, negative on the inequality rows).
    fn fill(kkt: &mut KktMatrix<impl LinearSolver>, nf: usize, ineq: &[bool], st: &mut u64) {
        for v in kkt.values.iter_mut() {
            *v = rng(st);
        }
        for i in 0..nf {
            let r = rng(st);
            kkt.values[kkt.diag_slot[i]] = if r > 0.6 { 0.0 } else { 3.0 * r };
        }
        for (k, &is_ineq) in ineq.iter().enumerate() {
            kkt.values[kkt.diag_slot[nf + k]] = if is_ineq { -0.1 * (1.5 + rng(st)) } else { 0.0 };
        }
    }

    /// Random OCP-shaped matrices (1 to 4 stages, up to 3 states, inputs and inequality
    /// rows, with and without pivot pairs, diagonals of either sign and some exactly
    /// zero): wherever the sparse backend solves to a backward error of 1e-12, the
    /// stagewise one does too, with the same inertia (the dense eigenvalues') and the
    /// same solution to rounding; and every inertia it reports is the dense one.
    #[test]
    fn stagewise_and_sparse_backends_agree_on_inertia_and_solutions() {
        let mut st = 11u64;
        let (mut compared, mut sparse_failed) = (0, 0);
        for stages in 1..5 {
            for nx in 1..4 {
                for nu in 0..3 {
                    for ni in 0..3 {
                        for (rep, with_pairs) in [(0, true), (1, true), (2, false), (3, true)] {
                            let trial =
                                format!("stages {stages} nx {nx} nu {nu} ni {ni} rep {rep}");
                            let (dim, nf, hess, jac, pairs, stage) =
                                ocp_pattern(stages, nx, nu, ni);
                            let ineq: Vec<bool> = (nf..dim)
                                .map(|r| !pairs.iter().any(|&(_, pr)| pr == r))
                                .collect();
                            let pairs = if with_pairs { pairs } else { Vec::new() };
                            let mut sparse: KktMatrix<Ldlt> =
                                KktMatrix::new(dim, nf, &hess, &jac, &pairs, None).unwrap();
                            let mut staged: KktMatrix<StagewiseLdlt> = KktMatrix::new(
                                dim,
                                nf,
                                &hess,
                                &jac,
                                &pairs,
                                Some((&stage, Staged::Blocks)),
                            )
                            .unwrap();
                            assert_eq!(staged.backend().num_stages(), stages);
                            fill(&mut sparse, nf, &ineq, &mut st);
                            if !with_pairs {
                                // no zero diagonals without pairs
                                for i in 0..nf {
                                    sparse.values[sparse.diag_slot[i]] += 4.0;
                                }
                            }
                            staged.values.copy_from_slice(&sparse.values);
                            let rhs: Vec<f64> = (0..dim).map(|_| rng(&mut st)).collect();
                            let (mut xa, mut xb) = (vec![0.0; dim], vec![0.0; dim]);
                            let fb = staged.factor();
                            if let FactorOutcome::Ok(ib) = fb {
                                assert_eq!(ib, dense_inertia(&staged), "{trial}: inertia");
                            }
                            let FactorOutcome::Ok(ia) = sparse.factor() else {
                                sparse_failed += 1;
                                continue;
                            };
                            let ra = sparse.solve_refined(&rhs, &mut xa, 10, 1e-15);
                            if ra > 1e-12 {
                                sparse_failed += 1;
                                continue;
                            }
                            let FactorOutcome::Ok(ib) = fb else {
                                panic!(
                                    "{trial}: the sparse backend factorises, the stagewise one not"
                                );
                            };
                            assert_eq!(ia, ib, "{trial}: inertia");
                            let rb = staged.solve_refined(&rhs, &mut xb, 10, 1e-15);
                            assert!(rb < 1e-12, "{trial}: backward error {rb}");
                            let scale = xa.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                            for i in 0..dim {
                                assert!(
                                    (xa[i] - xb[i]).abs() <= 1e-8 * scale,
                                    "{trial} row {i}: {} vs {}",
                                    xa[i],
                                    xb[i]
                                );
                            }
                            compared += 1;
                        }
                    }
                }
            }
        }
        assert!(
            compared > 250 && sparse_failed < 40,
            "{compared} compared, {sparse_failed}"
        );
    }

    /// An input without a Hessian entry of its own that acts only through the dynamics:
    /// the sparse backend's order meets its zero pivot, the stagewise order pivots it
    /// after the cost-to-go (`B' P B`) is in it.
    #[test]
    fn an_input_that_acts_only_through_the_dynamics_has_a_pivot() {
        let (dim, nf, hess, jac, pairs, stage) = ocp_pattern(3, 1, 1, 0);
        let mut staged: KktMatrix<StagewiseLdlt> =
            KktMatrix::new(dim, nf, &hess, &jac, &pairs, Some((&stage, Staged::Blocks))).unwrap();
        // states with cost 1, inputs with none, no cross terms; x_{k+1} = x_k + u_k
        for v in staged.values.iter_mut() {
            *v = 0.0;
        }
        let (col_ptr, row_idx) = (staged.col_ptr.clone(), staged.row_idx.clone());
        for c in 0..dim {
            for s in col_ptr[c]..col_ptr[c + 1] {
                let r = row_idx[s];
                if r >= nf && c < nf {
                    // a dynamics row: +1 on the state it defines, -1 on the previous
                    // state and input
                    let defines = pairs.iter().any(|&(x, pr)| pr == r && x == c);
                    staged.values[s] = if defines { 1.0 } else { -1.0 };
                }
            }
        }
        let is_state: Vec<bool> = (0..nf)
            .map(|j| pairs.iter().any(|&(x, _)| x == j))
            .collect();
        for j in 0..nf {
            staged.values[staged.diag_slot[j]] = if is_state[j] { 1.0 } else { 0.0 };
        }
        let mut sparse: KktMatrix<Ldlt> =
            KktMatrix::new(dim, nf, &hess, &jac, &pairs, None).unwrap();
        sparse.values.copy_from_slice(&staged.values);
        assert_eq!(sparse.factor(), FactorOutcome::Singular);
        let FactorOutcome::Ok(inertia) = staged.factor() else {
            panic!("the stagewise backend meets a zero pivot");
        };
        assert_eq!(inertia, dense_inertia(&staged));
        assert_eq!((inertia.positive, inertia.negative), (nf, dim - nf));
    }

    /// The kernels on the machine's vectors and on plain scalars give the same factor
    /// and the same solution, bit for bit (the results do not depend on the machine).
    #[test]
    fn vector_and_scalar_kernels_agree_bit_for_bit() {
        let (dim, nf, hess, jac, pairs, stage) = ocp_pattern(5, 3, 2, 2);
        let ineq: Vec<bool> = (nf..dim)
            .map(|r| !pairs.iter().any(|&(_, pr)| pr == r))
            .collect();
        let mut staged: KktMatrix<StagewiseLdlt> =
            KktMatrix::new(dim, nf, &hess, &jac, &pairs, Some((&stage, Staged::Blocks))).unwrap();
        let mut st = 29u64;
        fill(&mut staged, nf, &ineq, &mut st);
        let values = staged.values.clone();
        let rhs: Vec<f64> = (0..dim).map(|_| rng(&mut st)).collect();
        let ldlt = staged.backend_mut();
        let a = ldlt.factor(&values);
        assert!(matches!(a, FactorOutcome::Ok(_)), "{a:?}");
        let (fa, da) = (ldlt.values.clone(), ldlt.d.clone());
        let mut xa = rhs.clone();
        ldlt.solve_in_place(&mut xa);
        let b = ldlt.factor_kernel(pulp::Scalar::new(), &values);
        assert_eq!(a, b);
        assert!(
            fa.iter()
                .zip(&ldlt.values)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        assert!(
            da.iter()
                .zip(&ldlt.d)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        let mut xb = rhs.clone();
        ldlt.solve_kernel(pulp::Scalar::new(), &mut xb);
        assert!(xa.iter().zip(&xb).all(|(x, y)| x.to_bits() == y.to_bits()));
    }

    #[test]
    fn an_unsolvable_structure_is_refused_by_the_analysis() {
        // an entry between stages 0 and 2
        let (dim, nf, hess, mut jac, pairs, stage) = ocp_pattern(3, 2, 1, 1);
        let last_row = dim - 1;
        jac.push((last_row, 0));
        let e = KktMatrix::<StagewiseLdlt>::new(
            dim,
            nf,
            &hess,
            &jac,
            &pairs,
            Some((&stage, Staged::Blocks)),
        )
        .unwrap_err();
        assert!(e.to_string().contains("not adjacent"), "{e}");
        // a pivot pair across stages
        let (dim, nf, hess, jac, mut pairs, stage) = ocp_pattern(3, 2, 1, 0);
        let (x1, r1) = pairs[2];
        let (x0, r0) = pairs[0];
        pairs[0] = (x0, r1);
        pairs[2] = (x1, r0);
        let jac2: Vec<(usize, usize)> = jac.iter().copied().chain([(r1, x0), (r0, x1)]).collect();
        let e = KktMatrix::<StagewiseLdlt>::new(
            dim,
            nf,
            &hess,
            &jac2,
            &pairs,
            Some((&stage, Staged::Blocks)),
        )
        .unwrap_err();
        assert!(e.to_string().contains("spans stages"), "{e}");
        // a stage vector of the wrong length
        let e = KktMatrix::<StagewiseLdlt>::new(
            dim,
            nf,
            &hess,
            &jac,
            &[],
            Some((&stage[1..], Staged::Blocks)),
        )
        .unwrap_err();
        assert!(e.to_string().contains("dimension"), "{e}");
    }

    #[test]
    fn non_finite_values_and_zero_pivots_are_reported() {
        let (dim, nf, hess, jac, pairs, stage) = ocp_pattern(3, 2, 1, 1);
        let mut staged: KktMatrix<StagewiseLdlt> =
            KktMatrix::new(dim, nf, &hess, &jac, &pairs, Some((&stage, Staged::Blocks))).unwrap();
        // all zero: the first pivot pair's block is singular
        assert_eq!(staged.factor(), FactorOutcome::Singular);
        let mut st = 5u64;
        let ineq = vec![true; dim - nf];
        fill(&mut staged, nf, &ineq, &mut st);
        let huge = staged.diag_slot[0];
        staged.values[huge] = f64::MAX;
        let near = staged.col_ptr[0] + 1;
        staged.values[near] = f64::MAX;
        let o = staged.factor();
        assert!(
            matches!(o, FactorOutcome::NonFinite | FactorOutcome::Ok(_)),
            "{o:?}"
        );
        staged.values[huge] = f64::NAN;
        assert_eq!(staged.factor(), FactorOutcome::NonFinite);
    }
}
