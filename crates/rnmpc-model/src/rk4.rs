//! The classic fourth-order Runge-Kutta step as a [`Dynamics`] combinator.
//!
//! With the input `u` and the disturbance `d` held over the step of length `h`:
//!
//! ```text
//!   k1 = f_c(x, u, d)            k2 = f_c(x + h/2 k1, u, d)
//!   k3 = f_c(x + h/2 k2, u, d)   k4 = f_c(x + h k3, u, d)
//!   x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
//! ```
//!
//! The local error is `O(h^5)`, the global error `O(h^4)`.

use smallvec::SmallVec;

use crate::{ContinuousDynamics, Dims, Dynamics, Scalar};

/// Inline capacity of the stage buffers (larger states spill to the heap).
const INLINE: usize = 8;

/// One RK4 step of `model` from `x` over `h`, with `u` and `d` held; result in `x_next`.
pub fn rk4_step<S: Scalar, C: ContinuousDynamics + ?Sized>(
    model: &C,
    h: f64,
    x: &[S],
    u: &[S],
    d: &[S],
    x_next: &mut [S],
) {
    let nx = x.len();
    let zero = S::cst(0.0);
    let mut k: SmallVec<[S; INLINE]> = SmallVec::from_elem(zero, nx);
    let mut stage: SmallVec<[S; INLINE]> = SmallVec::from_elem(zero, nx);
    // k1
    model.rate(x, u, d, &mut k);
    for i in 0..nx {
        x_next[i] = k[i];
        stage[i] = x[i] + k[i] * (0.5 * h);
    }
    // k2
    model.rate(&stage, u, d, &mut k);
    for i in 0..nx {
        x_next[i] += k[i] * 2.0;
        stage[i] = x[i] + k[i] * (0.5 * h);
    }
    // k3
    model.rate(&stage, u, d, &mut k);
    for i in 0..nx {
        x_next[i] += k[i] * 2.0;
        stage[i] = x[i] + k[i] * h;
    }
    // k4
    model.rate(&stage, u, d, &mut k);
    for i in 0..nx {
        x_next[i] = x[i] + (x_next[i] + k[i]) * (h / 6.0);
    }
}

/// Discrete dynamics by one RK4 step of length `step` of a continuous model.
#[derive(Debug, Clone, PartialEq)]
pub struct Rk4<C> {
    /// The continuous model.
    pub model: C,
    /// Step length (the sampling time).
    pub step: f64,
}

impl<C: ContinuousDynamics> Rk4<C> {
    /// Wraps `model` with step length `step`.
    pub fn new(model: C, step: f64) -> Self {
        Self { model, step }
    }
}

impl<C: ContinuousDynamics> Dynamics for Rk4<C> {
    fn dims(&self) -> Dims {
        self.model.dims()
    }

    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]) {
        rk4_step(&self.model, self.step, x, u, d, x_next);
    }
}
