//! The covariance propagation against a direct dense computation on a linear model.

use rnmpc_model::covariance::{
    pack_symmetric, packed_index, packed_len, propagate_covariance, unpack_symmetric,
};
use rnmpc_model::{Dims, Dynamics, Scalar};

/// `x+ = A x + B u + G d` with fixed matrices.
struct Linear;

const A: [f64; 9] = [1.0, 0.2, 0.0, 0.0, 1.0, 0.3, 0.1, 0.0, 0.9];
const B: [f64; 6] = [0.0, 0.1, 1.0, 0.0, 0.5, 0.2];
const G: [f64; 6] = [1.0, 0.0, 0.3, 1.0, 0.0, 2.0];

impl Dynamics for Linear {
    fn dims(&self) -> Dims {
        Dims {
            nx: 3,
            nu: 2,
            nd: 2,
        }
    }
    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], out: &mut [S]) {
        for i in 0..3 {
            let mut acc = S::cst(0.0);
            for j in 0..3 {
                acc += x[j] * A[i * 3 + j];
            }
            for j in 0..2 {
                acc += u[j] * B[i * 2 + j] + d[j] * G[i * 2 + j];
            }
            out[i] = acc;
        }
    }
}

fn matmul(a: &[f64], b: &[f64], n: usize, k: usize, m: usize) -> Vec<f64> {
    let mut c = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            c[i * m + j] = (0..k).map(|l| a[i * k + l] * b[l * m + j]).sum();
        }
    }
    c
}

fn transpose(a: &[f64], n: usize, m: usize) -> Vec<f64> {
    let mut t = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            t[j * n + i] = a[i * m + j];
        }
    }
    t
}

#[test]
fn packing_is_the_upper_triangle_row_by_row() {
    let order: Vec<(usize, usize)> = vec![(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)];
    for (k, (i, j)) in order.into_iter().enumerate() {
        assert_eq!(packed_index(3, i, j), k);
        assert_eq!(packed_index(3, j, i), k);
    }
    assert_eq!(packed_len(4), 10);
    assert_eq!(packed_index(4, 3, 3), 9);
    let full = [1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, 6.0];
    let mut packed = [0.0; 6];
    pack_symmetric(3, &full, &mut packed);
    assert_eq!(packed, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    let mut back = [0.0; 9];
    unpack_symmetric(3, &packed, &mut back);
    assert_eq!(back, full);
}

#[test]
fn linear_model_gives_the_textbook_recursion() {
    let k = [0.5, -0.2, 0.1, 0.3, 0.0, -0.4];
    let sigma_full = [0.5, 0.1, 0.0, 0.1, 0.4, 0.05, 0.0, 0.05, 0.3];
    let lambda_full = [0.04, 0.01, 0.01, 0.16];
    let mut sigma = [0.0; 6];
    pack_symmetric(3, &sigma_full, &mut sigma);
    let lambda = [lambda_full[0], lambda_full[1], lambda_full[3]];
    let mut next = [0.0; 6];
    let (x, u, d) = ([0.3, -1.0, 2.0], [0.4, 0.1], [0.0, 0.0]);
    propagate_covariance(&Linear, &x, &u, &d, &k, &sigma, &lambda, &mut next);

    let bk = matmul(&B, &k, 3, 2, 3);
    let acl: Vec<f64> = A.iter().zip(&bk).map(|(a, b)| a - b).collect();
    let t1 = matmul(
        &matmul(&acl, &sigma_full, 3, 3, 3),
        &transpose(&acl, 3, 3),
        3,
        3,
        3,
    );
    let t2 = matmul(
        &matmul(&G, &lambda_full, 3, 2, 2),
        &transpose(&G, 3, 2),
        3,
        2,
        3,
    );
    let want: Vec<f64> = t1.iter().zip(&t2).map(|(a, b)| a + b).collect();
    let mut got = [0.0; 9];
    unpack_symmetric(3, &next, &mut got);
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).abs() < 1e-14, "{g} vs {w}");
    }
}
