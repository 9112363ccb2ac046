//! The traits that an MPC needs from a model.
//!
//! ```text
//!   discrete dynamics      x+ = f(x, u, d)           x in R^nx, u in R^nu, d in R^nd
//!   continuous dynamics    xdot = f_c(x, u, d)       (d held constant over a step)
//!   stage cost             l(x, u; x_ref, u_ref)
//!   terminal cost          T(x; x_ref)
//!   inequality constraints h(x, u) <= 0              h in R^nh
//! ```
//!
//! Every evaluation is generic over the [`Scalar`] type so that derivatives come from
//! automatic differentiation (see [`crate::ad`]). Implementations write their outputs into
//! caller-owned slices and must not allocate.

use crate::Scalar;
use crate::jet::{CrossJet, Jet};

/// Dimensions of a model: states, inputs and disturbances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Dims {
    /// Number of states `nx`.
    pub nx: usize,
    /// Number of inputs `nu`.
    pub nu: usize,
    /// Number of disturbance components `nd` (0 for an undisturbed model).
    pub nd: usize,
}

/// The model's dimensions `(nx, nu, nd)` as dense kernels read them: at run time
/// ([`RuntimeDims`]) or as constants ([`FixedDims`]). The same kernel code serves both.
pub trait StageDims: Copy {
    /// Number of states.
    fn nx(self) -> usize;
    /// Number of inputs.
    fn nu(self) -> usize;
    /// Number of disturbance components.
    fn nd(self) -> usize;
}

/// Dimensions known at run time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RuntimeDims(pub usize, pub usize, pub usize);

impl StageDims for RuntimeDims {
    #[inline(always)]
    fn nx(self) -> usize {
        self.0
    }
    #[inline(always)]
    fn nu(self) -> usize {
        self.1
    }
    #[inline(always)]
    fn nd(self) -> usize {
        self.2
    }
}

/// Dimensions known at compile time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedDims<const NX: usize, const NU: usize, const ND: usize>;

impl<const NX: usize, const NU: usize, const ND: usize> StageDims for FixedDims<NX, NU, ND> {
    #[inline(always)]
    fn nx(self) -> usize {
        NX
    }
    #[inline(always)]
    fn nu(self) -> usize {
        NU
    }
    #[inline(always)]
    fn nd(self) -> usize {
        ND
    }
}

/// A computation generic over how the dimensions are known ([`Dynamics::with_dims`]).
pub trait DimsKernel {
    /// What it returns.
    type Output;
    /// Runs with `dims`.
    fn run<D: StageDims>(self, dims: D) -> Self::Output;
}

impl Dims {
    /// `nx + nu + nd`: the length of the stacked argument `(x, u, d)`.
    pub fn total(&self) -> usize {
        self.nx + self.nu + self.nd
    }
}

/// Discrete-time dynamics with a disturbance: `x+ = f(x, u, d)`.
pub trait Dynamics {
    /// The model's dimensions.
    fn dims(&self) -> Dims;

    /// Runs `kernel` with the model's dimensions as its kernels should read them: the
    /// default passes them as run-time values ([`RuntimeDims`]); a model whose dimensions
    /// are fixed passes them as constants ([`FixedDims`]), for which the compiler unrolls
    /// the small dense loops of the transcription's closed-form derivatives (about half
    /// the instructions for the unicycle).
    fn with_dims<K: DimsKernel>(&self, kernel: K) -> K::Output {
        let d = self.dims();
        kernel.run(RuntimeDims(d.nx, d.nu, d.nd))
    }

    /// Writes `f(x, u, d)` into `x_next`; slices have lengths `nx, nu, nd, nx`.
    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]);

    /// Writes `f(x, u, d)` and the row-major Jacobians `df/dx` (`nx x nx`), `df/du`
    /// (`nx x nu`), `df/dd` (`nx x nd`), in the scalar `S` (so that they can themselves be
    /// differentiated).
    ///
    /// The default differentiates [`Dynamics::next_state`] by forward-mode AD
    /// (`nx + nu + nd` passes of `Dual<S>`); a model may override it with hand-written
    /// derivatives, which must then be checked against the default.
    #[allow(clippy::too_many_arguments)] // the model's arguments and the four outputs
    fn jacobians<S: Scalar>(
        &self,
        x: &[S],
        u: &[S],
        d: &[S],
        x_next: &mut [S],
        jx: &mut [S],
        ju: &mut [S],
        jd: &mut [S],
    ) {
        crate::ad::dynamics_jacobians(self, x, u, d, x_next, jx, ju, jd);
    }

    /// [`Dynamics::jacobians`] evaluated on second-order [`Jet`]s (value, first and
    /// second derivatives along `N` directions in one pass), if the model provides it:
    /// returns `false` (and writes nothing) by default, and callers then differentiate
    /// [`Dynamics::jacobians`] with `HyperDual64` passes instead. A model that writes
    /// its Jacobians over [`crate::jet::Arithmetic`] overrides this with the same code,
    /// so that both agree bit for bit.
    #[allow(clippy::too_many_arguments)] // as `jacobians`
    fn jacobians_jet<const N: usize>(
        &self,
        _x: &[Jet<N>],
        _u: &[Jet<N>],
        _d: &[Jet<N>],
        _x_next: &mut [Jet<N>],
        _jx: &mut [Jet<N>],
        _ju: &mut [Jet<N>],
        _jd: &mut [Jet<N>],
    ) -> bool {
        false
    }

    /// [`Dynamics::jacobians`] evaluated on [`CrossJet`]s (value, first derivatives and
    /// the second ones of the pairs with an `r` direction in one pass), if the model
    /// provides it: as [`Dynamics::jacobians_jet`], `false` by default (callers then make
    /// `HyperDual64` passes), and a model with Jacobians over [`crate::jet::Arithmetic`]
    /// overrides it with the same code.
    #[allow(clippy::too_many_arguments)] // as `jacobians`
    fn jacobians_cross<const A: usize, const B: usize>(
        &self,
        _x: &[CrossJet<A, B>],
        _u: &[CrossJet<A, B>],
        _d: &[CrossJet<A, B>],
        _x_next: &mut [CrossJet<A, B>],
        _jx: &mut [CrossJet<A, B>],
        _ju: &mut [CrossJet<A, B>],
        _jd: &mut [CrossJet<A, B>],
    ) -> bool {
        false
    }
}

/// Continuous-time dynamics `xdot = f_c(x, u, d)`.
pub trait ContinuousDynamics {
    /// The model's dimensions.
    fn dims(&self) -> Dims;

    /// Writes `f_c(x, u, d)` into `xdot`.
    fn rate<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], xdot: &mut [S]);
}

/// A stage cost `l(x, u; x_ref, u_ref)` with the stage's reference as data.
pub trait StageCost {
    /// Evaluates the cost.
    fn stage_cost<S: Scalar>(&self, x: &[S], u: &[S], x_ref: &[f64], u_ref: &[f64]) -> S;
}

/// A terminal cost `T(x; x_ref)`.
pub trait TerminalCost {
    /// Evaluates the cost.
    fn terminal_cost<S: Scalar>(&self, x: &[S], x_ref: &[f64]) -> S;
}

/// Inequality constraints `h(x, u) <= 0`.
pub trait InequalityConstraints {
    /// Number of rows `nh`.
    fn count(&self) -> usize;

    /// Writes `h(x, u)` into `h` (length [`InequalityConstraints::count`]).
    fn eval<S: Scalar>(&self, x: &[S], u: &[S], h: &mut [S]);

    /// Writes `h(x, u)` and the row-major Jacobians `dh/dx` (`nh x nx`) and `dh/du`
    /// (`nh x nu`) in the scalar `S`. The default uses forward-mode AD; a hand-written
    /// override must be checked against it.
    fn jacobians<S: Scalar>(&self, x: &[S], u: &[S], h: &mut [S], hx: &mut [S], hu: &mut [S]) {
        let (nx, nu, nh) = (x.len(), u.len(), self.count());
        let f = crate::ad::ConstraintsFn {
            constraints: self,
            nx,
            nu,
        };
        let z: smallvec::SmallVec<[S; 16]> = x.iter().chain(u).copied().collect();
        let mut jac: smallvec::SmallVec<[S; 48]> =
            smallvec::SmallVec::from_elem(S::cst(0.0), nh * (nx + nu));
        crate::ad::jacobian(&f, &z, h, &mut jac);
        for j in 0..nh {
            let row = &jac[j * (nx + nu)..(j + 1) * (nx + nu)];
            hx[j * nx..(j + 1) * nx].copy_from_slice(&row[..nx]);
            hu[j * nu..(j + 1) * nu].copy_from_slice(&row[nx..]);
        }
    }

    /// [`InequalityConstraints::jacobians`] on second-order [`Jet`]s, if the model
    /// provides it (see [`Dynamics::jacobians_jet`]); `false` by default.
    fn jacobians_jet<const N: usize>(
        &self,
        _x: &[Jet<N>],
        _u: &[Jet<N>],
        _h: &mut [Jet<N>],
        _hx: &mut [Jet<N>],
        _hu: &mut [Jet<N>],
    ) -> bool {
        false
    }
}
