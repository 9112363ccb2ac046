//! Forward-mode automatic differentiation of functions written over [`Scalar`].
//!
//! For `F: R^n -> R^m` and `phi: R^n -> R`:
//!
//! * [`jacobian`]: `J_ij = dF_i/dz_j` by `n` passes with `Dual<S>` (seed `e_j`);
//! * [`gradient`]: `grad phi` by `n` passes with `Dual<S>`;
//! * [`hessian`]: `grad phi` and `H_ij = d2 phi / dz_i dz_j` by `n (n + 1) / 2` passes with
//!   `HyperDual<S>` (seeds `e_i`, `e_j`);
//! * [`WeightedSum`] turns `F` and weights `w` into `phi = w' F`, so that
//!   `hessian(&WeightedSum { .. })` is the Hessian of a weighted sum (a Lagrangian's
//!   contribution).
//!
//! Every routine is generic over the scalar `S` it differentiates *at*: calling it with
//! `S = Dual64` or `S = HyperDual64` gives derivatives of derivatives. This is how the
//! covariance propagation `A Sigma A'`, where `A = df/dx`, gets its own Hessian (third
//! derivatives of `f`): the inner Jacobian runs on `Dual<HyperDual64>`.
//!
//! Buffers are small-vector scratch on the stack (inline up to 16 entries); the routines
//! do not allocate for inputs and outputs of that size.

use num_dual::{Dual, HyperDual};
use smallvec::SmallVec;

use crate::{Dims, Dynamics, InequalityConstraints, Scalar, StageCost, TerminalCost};

/// Inline capacity of the scratch buffers.
const INLINE: usize = 16;

type Buf<T> = SmallVec<[T; INLINE]>;

/// A vector-valued function `F: R^n -> R^m` written over [`Scalar`].
pub trait VectorFunction {
    /// `n`.
    fn input_dim(&self) -> usize;
    /// `m`.
    fn output_dim(&self) -> usize;
    /// Writes `F(z)` into `out`.
    fn eval<S: Scalar>(&self, z: &[S], out: &mut [S]);
}

/// A scalar function `phi: R^n -> R` written over [`Scalar`].
pub trait ScalarFunction {
    /// `n`.
    fn input_dim(&self) -> usize;
    /// `phi(z)`.
    fn eval<S: Scalar>(&self, z: &[S]) -> S;
}

/// `phi(z) = sum_i w_i F_i(z)`.
#[derive(Debug, Clone, Copy)]
pub struct WeightedSum<'a, F: ?Sized> {
    /// The vector function `F`.
    pub function: &'a F,
    /// The weights `w` (length `m`).
    pub weights: &'a [f64],
}

impl<F: VectorFunction + ?Sized> ScalarFunction for WeightedSum<'_, F> {
    fn input_dim(&self) -> usize {
        self.function.input_dim()
    }

    fn eval<S: Scalar>(&self, z: &[S]) -> S {
        let m = self.function.output_dim();
        let mut out: Buf<S> = SmallVec::from_elem(S::cst(0.0), m);
        self.function.eval(z, &mut out);
        let mut acc = S::cst(0.0);
        for (o, w) in out.iter().zip(self.weights) {
            acc += *o * *w;
        }
        acc
    }
}

/// Jacobian of `f` at `z`: writes `F(z)` into `value` (length `m`) and
/// `J_ij = dF_i/dz_j` row-major into `jac` (length `m n`).
pub fn jacobian<S: Scalar, F: VectorFunction + ?Sized>(
    f: &F,
    z: &[S],
    value: &mut [S],
    jac: &mut [S],
) {
    let n = f.input_dim();
    let m = f.output_dim();
    debug_assert_eq!(z.len(), n);
    debug_assert_eq!(value.len(), m);
    debug_assert_eq!(jac.len(), m * n);
    let zero = Dual::from_re(S::cst(0.0));
    let mut zd: Buf<Dual<S>> = z.iter().map(|&v| Dual::from_re(v)).collect();
    let mut out: Buf<Dual<S>> = SmallVec::from_elem(zero, m);
    if n == 0 {
        let zs: Buf<S> = SmallVec::new();
        f.eval(&zs, value);
        return;
    }
    for j in 0..n {
        zd[j].eps = S::cst(1.0);
        f.eval(&zd, &mut out);
        zd[j].eps = S::cst(0.0);
        for i in 0..m {
            jac[i * n + j] = out[i].eps;
        }
        if j == 0 {
            for i in 0..m {
                value[i] = out[i].re;
            }
        }
    }
}

/// Like [`jacobian`], but only the columns `j` with `columns(j)` true are evaluated (one
/// pass each); the others are set to zero. `value` is written only if some column is
/// evaluated.
pub fn jacobian_masked<S: Scalar, F: VectorFunction + ?Sized>(
    f: &F,
    z: &[S],
    value: &mut [S],
    jac: &mut [S],
    columns: impl Fn(usize) -> bool,
) {
    let n = f.input_dim();
    let m = f.output_dim();
    let zero = Dual::from_re(S::cst(0.0));
    let mut zd: Buf<Dual<S>> = z.iter().map(|&v| Dual::from_re(v)).collect();
    let mut out: Buf<Dual<S>> = SmallVec::from_elem(zero, m);
    for j in 0..n {
        if !columns(j) {
            for i in 0..m {
                jac[i * n + j] = S::cst(0.0);
            }
            continue;
        }
        zd[j].eps = S::cst(1.0);
        f.eval(&zd, &mut out);
        zd[j].eps = S::cst(0.0);
        for i in 0..m {
            jac[i * n + j] = out[i].eps;
            value[i] = out[i].re;
        }
    }
}

/// Gradient of `phi` at `z` into `grad` (length `n`); returns `phi(z)`.
pub fn gradient<S: Scalar, F: ScalarFunction + ?Sized>(f: &F, z: &[S], grad: &mut [S]) -> S {
    let n = f.input_dim();
    debug_assert_eq!(z.len(), n);
    debug_assert_eq!(grad.len(), n);
    let mut zd: Buf<Dual<S>> = z.iter().map(|&v| Dual::from_re(v)).collect();
    if n == 0 {
        return f.eval(z);
    }
    let mut value = S::cst(0.0);
    for j in 0..n {
        zd[j].eps = S::cst(1.0);
        let out = f.eval(&zd);
        zd[j].eps = S::cst(0.0);
        grad[j] = out.eps;
        value = out.re;
    }
    value
}

/// Gradient and Hessian of `phi` at `z`: `grad` (length `n`), `hess` the full symmetric
/// matrix row-major (length `n n`); returns `phi(z)`.
pub fn hessian<S: Scalar, F: ScalarFunction + ?Sized>(
    f: &F,
    z: &[S],
    grad: &mut [S],
    hess: &mut [S],
) -> S {
    let n = f.input_dim();
    debug_assert_eq!(z.len(), n);
    debug_assert_eq!(grad.len(), n);
    debug_assert_eq!(hess.len(), n * n);
    let zero = S::cst(0.0);
    let one = S::cst(1.0);
    let mut zd: Buf<HyperDual<S>> = z
        .iter()
        .map(|&v| HyperDual::new(v, zero, zero, zero))
        .collect();
    if n == 0 {
        return f.eval(z);
    }
    let mut value = zero;
    for i in 0..n {
        for j in i..n {
            zd[i].eps1 = one;
            zd[j].eps2 = one;
            let out = f.eval(&zd);
            zd[i].eps1 = zero;
            zd[j].eps2 = zero;
            hess[i * n + j] = out.eps1eps2;
            hess[j * n + i] = out.eps1eps2;
            if i == j {
                grad[i] = out.eps1;
                value = out.re;
            }
        }
    }
    value
}

/// Like [`hessian`], but only the pairs `(i, j)`, `i <= j`, with `pairs(i, j)` true are
/// evaluated (one pass each); the others are set to zero. Use it where a block of the
/// Hessian is known to vanish (a function linear in some inputs). `grad[i]` is computed
/// when `pairs(i, i)` holds and left at zero otherwise. Returns `phi(z)` (zero if no
/// diagonal pair is evaluated).
pub fn hessian_masked<S: Scalar, F: ScalarFunction + ?Sized>(
    f: &F,
    z: &[S],
    grad: &mut [S],
    hess: &mut [S],
    pairs: impl Fn(usize, usize) -> bool,
) -> S {
    let n = f.input_dim();
    debug_assert_eq!(z.len(), n);
    let zero = S::cst(0.0);
    let one = S::cst(1.0);
    let mut zd: Buf<HyperDual<S>> = z
        .iter()
        .map(|&v| HyperDual::new(v, zero, zero, zero))
        .collect();
    let mut value = zero;
    for i in 0..n {
        for j in i..n {
            if !pairs(i, j) {
                hess[i * n + j] = zero;
                hess[j * n + i] = zero;
                if i == j {
                    grad[i] = zero;
                }
                continue;
            }
            zd[i].eps1 = one;
            zd[j].eps2 = one;
            let out = f.eval(&zd);
            zd[i].eps1 = zero;
            zd[j].eps2 = zero;
            hess[i * n + j] = out.eps1eps2;
            hess[j * n + i] = out.eps1eps2;
            if i == j {
                grad[i] = out.eps1;
                value = out.re;
            }
        }
    }
    value
}

/// The dynamics as a function of the stacked argument `z = (x, u, d)`.
#[derive(Debug, Clone, Copy)]
pub struct StackedDynamics<'a, F: ?Sized> {
    /// The model.
    pub model: &'a F,
}

impl<F: Dynamics + ?Sized> VectorFunction for StackedDynamics<'_, F> {
    fn input_dim(&self) -> usize {
        self.model.dims().total()
    }
    fn output_dim(&self) -> usize {
        self.model.dims().nx
    }
    fn eval<S: Scalar>(&self, z: &[S], out: &mut [S]) {
        let Dims { nx, nu, .. } = self.model.dims();
        self.model
            .next_state(&z[..nx], &z[nx..nx + nu], &z[nx + nu..], out);
    }
}

/// The Jacobians of `f` at `(x, u, d)`, computed in the scalar `S` (so they nest).
///
/// Writes `f(x, u, d)` into `x_next` and row-major `df/dx` (`nx x nx`), `df/du`
/// (`nx x nu`), `df/dd` (`nx x nd`).
#[allow(clippy::too_many_arguments)] // the four outputs of one AD sweep
pub fn dynamics_jacobians<S: Scalar, F: Dynamics + ?Sized>(
    model: &F,
    x: &[S],
    u: &[S],
    d: &[S],
    x_next: &mut [S],
    jx: &mut [S],
    ju: &mut [S],
    jd: &mut [S],
) {
    let Dims { nx, nu, nd } = model.dims();
    let n = nx + nu + nd;
    let mut z: Buf<S> = SmallVec::with_capacity(n);
    z.extend_from_slice(x);
    z.extend_from_slice(u);
    z.extend_from_slice(d);
    let mut jac: SmallVec<[S; 64]> = SmallVec::from_elem(S::cst(0.0), nx * n);
    jacobian(&StackedDynamics { model }, &z, x_next, &mut jac);
    for i in 0..nx {
        let row = &jac[i * n..(i + 1) * n];
        jx[i * nx..(i + 1) * nx].copy_from_slice(&row[..nx]);
        ju[i * nu..(i + 1) * nu].copy_from_slice(&row[nx..nx + nu]);
        jd[i * nd..(i + 1) * nd].copy_from_slice(&row[nx + nu..]);
    }
}

/// A stage cost as a function of `z = (x, u)` at a fixed reference.
#[derive(Debug, Clone, Copy)]
pub struct StageCostFn<'a, L: ?Sized> {
    /// The cost.
    pub cost: &'a L,
    /// State reference.
    pub x_ref: &'a [f64],
    /// Input reference.
    pub u_ref: &'a [f64],
}

impl<L: StageCost + ?Sized> ScalarFunction for StageCostFn<'_, L> {
    fn input_dim(&self) -> usize {
        self.x_ref.len() + self.u_ref.len()
    }
    fn eval<S: Scalar>(&self, z: &[S]) -> S {
        let nx = self.x_ref.len();
        self.cost
            .stage_cost(&z[..nx], &z[nx..], self.x_ref, self.u_ref)
    }
}

/// A terminal cost as a function of `x` at a fixed reference.
#[derive(Debug, Clone, Copy)]
pub struct TerminalCostFn<'a, T: ?Sized> {
    /// The cost.
    pub cost: &'a T,
    /// State reference.
    pub x_ref: &'a [f64],
}

impl<T: TerminalCost + ?Sized> ScalarFunction for TerminalCostFn<'_, T> {
    fn input_dim(&self) -> usize {
        self.x_ref.len()
    }
    fn eval<S: Scalar>(&self, z: &[S]) -> S {
        self.cost.terminal_cost(z, self.x_ref)
    }
}

/// Inequality constraints as a function of `z = (x, u)`.
#[derive(Debug, Clone, Copy)]
pub struct ConstraintsFn<'a, H: ?Sized> {
    /// The constraints.
    pub constraints: &'a H,
    /// `nx` (the split of `z`).
    pub nx: usize,
    /// `nu`.
    pub nu: usize,
}

impl<H: InequalityConstraints + ?Sized> VectorFunction for ConstraintsFn<'_, H> {
    fn input_dim(&self) -> usize {
        self.nx + self.nu
    }
    fn output_dim(&self) -> usize {
        self.constraints.count()
    }
    fn eval<S: Scalar>(&self, z: &[S], out: &mut [S]) {
        self.constraints.eval(&z[..self.nx], &z[self.nx..], out);
    }
}
