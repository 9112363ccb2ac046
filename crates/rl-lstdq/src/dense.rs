//! Small dense kernels on row-major slices (`r x c` matrix `m` has entry `(i, j)` at
//! `m[i * c + j]`): products, symmetric eigenvalues through `faer`, and a Cholesky
//! solve `S x = y` for symmetric positive definite `S`.

use faer::{Mat, Side};

/// `m` (r x c, row-major) as a faer matrix.
pub(crate) fn to_mat(m: &[f64], r: usize, c: usize) -> Mat<f64> {
    Mat::from_fn(r, c, |i, j| m[i * c + j])
}

/// `C = A B` with `A` r x k and `B` k x c.
pub(crate) fn matmul(a: &[f64], b: &[f64], r: usize, k: usize, c: usize) -> Vec<f64> {
    let mut out = vec![0.0; r * c];
    for i in 0..r {
        for l in 0..k {
            let ail = a[i * k + l];
            for j in 0..c {
                out[i * c + j] += ail * b[l * c + j];
            }
        }
    }
    out
}

/// `A'` for `A` r x c.
pub(crate) fn transpose(a: &[f64], r: usize, c: usize) -> Vec<f64> {
    let mut out = vec![0.0; r * c];
    for i in 0..r {
        for j in 0..c {
            out[j * r + i] = a[i * c + j];
        }
    }
    out
}

/// Eigenvalues (nondecreasing) of the symmetric part of the `n x n` matrix `m`.
pub(crate) fn sym_eigenvalues(m: &[f64], n: usize) -> Result<Vec<f64>, crate::LstdqError> {
    if n == 0 {
        return Ok(Vec::new());
    }
    let s = Mat::from_fn(n, n, |i, j| 0.5 * (m[i * n + j] + m[j * n + i]));
    s.self_adjoint_eigenvalues(Side::Lower)
        .map_err(|e| crate::LstdqError::LinearAlgebra(format!("symmetric eigenvalues: {e:?}")))
}

/// The truncated-SVD pseudo-inverse of the `n x n` matrix `a` (singular values at most
/// `rel_cutoff` times the largest are dropped), row-major.
pub(crate) fn pseudo_inverse(
    a: &[f64],
    n: usize,
    rel_cutoff: f64,
) -> Result<Vec<f64>, crate::LstdqError> {
    let mut out = vec![0.0; n * n];
    if n == 0 {
        return Ok(out);
    }
    let svd = to_mat(a, n, n)
        .svd()
        .map_err(|e| crate::LstdqError::LinearAlgebra(format!("SVD: {e:?}")))?;
    let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
    let smax = s[0];
    for k in 0..n {
        if !(s[k] > rel_cutoff * smax && s[k] > 0.0) {
            continue;
        }
        let inv = 1.0 / s[k];
        for i in 0..n {
            let vi = v[(i, k)] * inv;
            for j in 0..n {
                out[i * n + j] += vi * u[(j, k)];
            }
        }
    }
    Ok(out)
}

/// Lower Cholesky factor of the symmetric `n x n` matrix `s`, or `None` when `s` is
/// not (numerically) positive definite.
pub(crate) fn cholesky(s: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for j in 0..n {
        let mut d = s[j * n + j];
        for k in 0..j {
            d -= l[j * n + k] * l[j * n + k];
        }
        if !d.is_finite() || d <= 0.0 {
            return None;
        }
        let d = d.sqrt();
        l[j * n + j] = d;
        for i in j + 1..n {
            let mut v = s[i * n + j];
            for k in 0..j {
                v -= l[i * n + k] * l[j * n + k];
            }
            l[i * n + j] = v / d;
        }
    }
    Some(l)
}

/// Solves `L L' x = y` in place for `y` with `rhs` columns (row-major `n x rhs`).
pub(crate) fn cholesky_solve(l: &[f64], n: usize, y: &mut [f64], rhs: usize) {
    for c in 0..rhs {
        for i in 0..n {
            let mut v = y[i * rhs + c];
            for k in 0..i {
                v -= l[i * n + k] * y[k * rhs + c];
            }
            y[i * rhs + c] = v / l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut v = y[i * rhs + c];
            for k in i + 1..n {
                v -= l[k * n + i] * y[k * rhs + c];
            }
            y[i * rhs + c] = v / l[i * n + i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_and_rejects_indefinite() {
        let s = [4.0, 2.0, 2.0, 3.0];
        let l = cholesky(&s, 2).unwrap();
        let mut y = [2.0, 1.0];
        cholesky_solve(&l, 2, &mut y, 1);
        // 4x + 2y = 2, 2x + 3y = 1 -> x = 0.5, y = 0.
        assert!((y[0] - 0.5).abs() < 1e-15 && y[1].abs() < 1e-15);
        assert!(cholesky(&[1.0, 2.0, 2.0, 1.0], 2).is_none());
        assert_eq!(matmul(&[1.0, 2.0], &[3.0, 4.0], 1, 2, 1), vec![11.0]);
        assert_eq!(transpose(&[1.0, 2.0, 3.0], 1, 3), vec![1.0, 2.0, 3.0]);
    }
}
