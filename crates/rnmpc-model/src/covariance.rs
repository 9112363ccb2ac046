//! First-order propagation of the state covariance along a nominal trajectory.
//!
//! With a linear feedback `du = -K dx` on the deviation from the nominal trajectory and
//! an i.i.d. disturbance deviation of covariance `Lambda`,
//!
//! ```text
//!   Sigma+ = A Sigma A' + B Lambda B',   A = df/dx - df/du K,   B = df/dd,
//! ```
//!
//! all Jacobians at the nominal `(x, u, d)`. `K` is data (a gain computed beforehand),
//! not a function of the decision variables.
//!
//! Symmetric matrices are stored **packed**: the upper triangle row by row,
//! `(0,0), (0,1), .., (0,n-1), (1,1), .., (n-1,n-1)`, `n (n + 1) / 2` entries (for
//! `n = 3`: `11, 12, 13, 22, 23, 33`).
//!
//! [`CovariancePropagation`] is `Sigma+` as a [`VectorFunction`] of
//! `z = (x, u, d, Sigma, Lambda)`; its Jacobian and Hessians (through [`crate::ad`])
//! involve second and third derivatives of `f`, obtained by nesting dual numbers.

use smallvec::SmallVec;

use crate::ad::VectorFunction;
use crate::{Dims, Dynamics, Scalar};

type Buf<T> = SmallVec<[T; 16]>;

/// Number of unique entries of a symmetric `n x n` matrix.
pub const fn packed_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Position of entry `(i, j)` (either order) in the packed storage of an `n x n` matrix.
pub const fn packed_index(n: usize, i: usize, j: usize) -> usize {
    let (r, c) = if i <= j { (i, j) } else { (j, i) };
    r * (2 * n + 1 - r) / 2 + (c - r)
}

/// Expands packed storage into a full row-major `n x n` matrix.
pub fn unpack_symmetric<S: Copy>(n: usize, packed: &[S], full: &mut [S]) {
    for i in 0..n {
        for j in 0..n {
            full[i * n + j] = packed[packed_index(n, i, j)];
        }
    }
}

/// Packs the upper triangle of a full row-major `n x n` matrix.
pub fn pack_symmetric<S: Copy>(n: usize, full: &[S], packed: &mut [S]) {
    for i in 0..n {
        for j in i..n {
            packed[packed_index(n, i, j)] = full[i * n + j];
        }
    }
}

/// `f(x, u, d)`, the closed-loop `A = df/dx - df/du K` (`nx x nx`), `df/du` and
/// `B = df/dd`, row-major, in the scalar `S` (through [`Dynamics::jacobians`]).
#[allow(clippy::too_many_arguments)] // the model's arguments, the gain and four outputs
pub fn closed_loop_jacobians<S: Scalar, F: Dynamics>(
    model: &F,
    x: &[S],
    u: &[S],
    d: &[S],
    gain: &[f64],
    x_next: &mut [S],
    a: &mut [S],
    ju: &mut [S],
    b: &mut [S],
) {
    let Dims { nx, nu, .. } = model.dims();
    model.jacobians(x, u, d, x_next, a, ju, b);
    for i in 0..nx {
        for j in 0..nx {
            let mut acc = a[i * nx + j];
            for k in 0..nu {
                acc -= ju[i * nu + k] * gain[k * nx + j];
            }
            a[i * nx + j] = acc;
        }
    }
}

/// `Sigma+ = A Sigma A' + B Lambda B'` with `A = df/dx - df/du K`, `B = df/dd` at
/// `(x, u, d)`.
///
/// `gain` is `K`, row-major `nu x nx`; `sigma` is packed `nx x nx`, `lambda` packed
/// `nd x nd`, and the result is written packed into `sigma_next`.
#[allow(clippy::too_many_arguments)] // the model's arguments plus the three matrices
pub fn propagate_covariance<S: Scalar, F: Dynamics>(
    model: &F,
    x: &[S],
    u: &[S],
    d: &[S],
    gain: &[f64],
    sigma: &[S],
    lambda: &[S],
    sigma_next: &mut [S],
) {
    let mut x_next: Buf<S> = SmallVec::from_elem(S::cst(0.0), model.dims().nx);
    propagate_with_next_state(model, x, u, d, gain, sigma, lambda, &mut x_next, sigma_next);
}

/// [`propagate_covariance`] that also writes the `f(x, u, d)` of
/// [`Dynamics::jacobians`] into `x_next`: one model evaluation for the dynamics and the
/// covariance rows of a stage. (`f` is [`Dynamics::next_state`]'s bit for bit for the
/// default AD Jacobians and for [`crate::unicycle::DisturbedUnicycle`]; a hand-written
/// `jacobians` may round it differently.)
#[allow(clippy::too_many_arguments)] // the model's arguments, the matrices and two outputs
pub fn propagate_with_next_state<S: Scalar, F: Dynamics>(
    model: &F,
    x: &[S],
    u: &[S],
    d: &[S],
    gain: &[f64],
    sigma: &[S],
    lambda: &[S],
    x_next: &mut [S],
    sigma_next: &mut [S],
) {
    let Dims { nx, nu, nd } = model.dims();
    let zero = S::cst(0.0);
    let mut a: Buf<S> = SmallVec::from_elem(zero, nx * nx);
    let mut ju: Buf<S> = SmallVec::from_elem(zero, nx * nu);
    let mut b: Buf<S> = SmallVec::from_elem(zero, nx * nd);
    closed_loop_jacobians(model, x, u, d, gain, x_next, &mut a, &mut ju, &mut b);
    let (a, b) = (&a[..], &b[..]);
    // T1 = A Sigma (nx x nx), T2 = B Lambda (nx x nd)
    let mut t1_buf: Buf<S> = SmallVec::from_elem(zero, nx * nx);
    let t1 = &mut t1_buf[..];
    for i in 0..nx {
        for j in 0..nx {
            let mut acc = zero;
            for k in 0..nx {
                acc += a[i * nx + k] * sigma[packed_index(nx, k, j)];
            }
            t1[i * nx + j] = acc;
        }
    }
    let mut t2_buf: Buf<S> = SmallVec::from_elem(zero, nx * nd);
    let t2 = &mut t2_buf[..];
    for i in 0..nx {
        for j in 0..nd {
            let mut acc = zero;
            for k in 0..nd {
                acc += b[i * nd + k] * lambda[packed_index(nd, k, j)];
            }
            t2[i * nd + j] = acc;
        }
    }
    for i in 0..nx {
        for j in i..nx {
            let mut acc = zero;
            for k in 0..nx {
                acc += t1[i * nx + k] * a[j * nx + k];
            }
            for k in 0..nd {
                acc += t2[i * nd + k] * b[j * nd + k];
            }
            sigma_next[packed_index(nx, i, j)] = acc;
        }
    }
}

/// `Sigma+` as a function of `z = (x, u, d, Sigma packed, Lambda packed)`, for
/// differentiation: its Jacobian needs second derivatives of `f`, its Hessian third ones.
#[derive(Debug, Clone, Copy)]
pub struct CovariancePropagation<'a, F: ?Sized> {
    /// The model.
    pub model: &'a F,
    /// The feedback gain `K`, row-major `nu x nx`.
    pub gain: &'a [f64],
}

impl<F: Dynamics> VectorFunction for CovariancePropagation<'_, F> {
    fn input_dim(&self) -> usize {
        let Dims { nx, nu, nd } = self.model.dims();
        nx + nu + nd + packed_len(nx) + packed_len(nd)
    }
    fn output_dim(&self) -> usize {
        packed_len(self.model.dims().nx)
    }
    fn eval<S: Scalar>(&self, z: &[S], out: &mut [S]) {
        let Dims { nx, nu, nd } = self.model.dims();
        let (x, rest) = z.split_at(nx);
        let (u, rest) = rest.split_at(nu);
        let (d, rest) = rest.split_at(nd);
        let (sigma, lambda) = rest.split_at(packed_len(nx));
        propagate_covariance(self.model, x, u, d, self.gain, sigma, lambda, out);
    }
}
