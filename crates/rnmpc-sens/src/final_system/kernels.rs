//! The kernels of the final system's solves: every one a gather
//! `row_i <- base_i - sum_j a_ij row_j` over `ld`-strided rows, in chunks of up to 32
//! columns held in registers, dispatched by `pulp` to the widest vector instructions of
//! the machine: the triangular solves with the rows and the columns of `L` (and the `D`
//! solve between them), and the residual `c - A y` with the rows of `A`.

use pulp::{Simd, WithSimd};

use super::Part;

/// `dst[c0..c0 + W] = scale * base[c0..c0 + W] - sum_t coef[t] src[(cols[t] - off) ld + c0..]`
/// (`base` is `dst` itself when `None`), accumulated in registers.
#[allow(clippy::too_many_arguments)] // one kernel, its operands
#[inline(always)]
pub(super) fn chunk<S: Simd, const W: usize>(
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
pub(super) fn gather<S: Simd>(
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
pub(super) struct TriangularSolves<'a> {
    pub(super) l_row_ptr: &'a [usize],
    pub(super) l_row_col: &'a [usize],
    pub(super) l_row_val: &'a [f64],
    pub(super) l_ptr: &'a [usize],
    pub(super) l_row: &'a [usize],
    pub(super) l: &'a [f64],
    /// `1 / d_t` of the 1x1 pivots.
    pub(super) dinv: &'a [f64],
    /// The inverse `(i11, i12, i22)` of the 2x2 block starting at each position, if any.
    pub(super) blocks: &'a [Option<(f64, f64, f64)>],
    pub(super) src: &'a [f64],
    pub(super) work: &'a mut [f64],
    pub(super) ld: usize,
    /// Which parts of the solve run.
    pub(super) part: Part,
    /// With [`Part::Forward`]: the forward solve of row `i` covers its first `widths[i]`
    /// columns (a multiple of 8) and zeroes the others, which must be zero in `src` and
    /// in every row's solution (empty: all `ld` columns).
    pub(super) widths: &'a [usize],
    /// With [`Part::Forward`]: also `D^-1 L^-1 src` here, row by row as the forward solve
    /// finishes them.
    pub(super) scaled: Option<&'a mut [f64]>,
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
pub(super) struct Residual<'a> {
    pub(super) a_row_ptr: &'a [usize],
    pub(super) a_row_col: &'a [usize],
    pub(super) a_row_val: &'a [f64],
    pub(super) c: &'a [f64],
    pub(super) y: &'a [f64],
    pub(super) resid: &'a mut [f64],
    pub(super) ld: usize,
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
