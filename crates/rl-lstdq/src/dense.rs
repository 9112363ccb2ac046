//! The crate keeps matrices as row-major slices (`r x c` matrix `m` has entry `(i, j)` at
//! `m[i * c + j]`); the algebra on them is `faer`'s. This module holds the bridge (a view
//! of a slice, a matrix back to a slice) and the two spectral helpers built on `faer`'s
//! decompositions: symmetric eigenvalues and the truncated-SVD pseudo-inverse.

use faer::{Col, Mat, MatRef, Side};

/// `m` (`r x c`, row-major) as a `faer` view.
pub(crate) fn view(m: &[f64], r: usize, c: usize) -> MatRef<'_, f64> {
    MatRef::from_row_major_slice(m, r, c)
}

/// The entries of `m`, row by row.
pub(crate) fn row_major(m: MatRef<'_, f64>) -> Vec<f64> {
    (0..m.nrows())
        .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
        .collect()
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

/// The truncated-SVD pseudo-inverse `V S^+ U'` of the square matrix `a` (singular values
/// at most `rel_cutoff` times the largest are dropped).
pub(crate) fn pseudo_inverse(
    a: MatRef<'_, f64>,
    rel_cutoff: f64,
) -> Result<Mat<f64>, crate::LstdqError> {
    if a.nrows() == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    let svd = a
        .svd()
        .map_err(|e| crate::LstdqError::LinearAlgebra(format!("SVD: {e:?}")))?;
    let s = svd.S().column_vector();
    let smax = s[0];
    let s_plus = Col::from_fn(s.nrows(), |k| {
        if s[k] > rel_cutoff * smax && s[k] > 0.0 {
            1.0 / s[k]
        } else {
            0.0
        }
    });
    Ok(svd.V() * s_plus.as_diagonal() * svd.U().transpose())
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    #[test]
    fn bridge_and_factorisations() {
        // The row-major convention survives the round trip.
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(view(&a, 2, 3)[(1, 0)], 4.0);
        assert_eq!(row_major(view(&a, 2, 3)), a.to_vec());
        assert_eq!(
            row_major(view(&a, 2, 3).transpose()),
            [1.0, 4.0, 2.0, 5.0, 3.0, 6.0]
        );
        let p = view(&[1.0, 2.0], 1, 2) * view(&[3.0, 4.0], 2, 1);
        assert_eq!(p[(0, 0)], 11.0);
        // [[4,2],[2,3]] x = [2,1] -> x = [0.5, 0]; [[1,2],[2,1]] is indefinite.
        let llt = view(&[4.0, 2.0, 2.0, 3.0], 2, 2).llt(Side::Lower).unwrap();
        let x = llt.solve(view(&[2.0, 1.0], 2, 1));
        assert!((x[(0, 0)] - 0.5).abs() < 1e-15 && x[(1, 0)].abs() < 1e-15);
        assert!(view(&[1.0, 2.0, 2.0, 1.0], 2, 2).llt(Side::Lower).is_err());
        // diag(2, 0): the zero singular value is dropped.
        let pinv = pseudo_inverse(view(&[2.0, 0.0, 0.0, 0.0], 2, 2), 1e-12).unwrap();
        let want = [0.5, 0.0, 0.0, 0.0];
        let got = row_major(pinv.as_ref());
        assert!(
            got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-15),
            "{got:?}"
        );
    }
}
