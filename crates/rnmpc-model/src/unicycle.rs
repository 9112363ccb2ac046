//! The wheeled mobile robot: a unicycle with velocity disturbances.
//!
//! Continuous kinematics, state `x = (px, py, psi)`, input `u = (v, omega)`:
//!
//! ```text
//!   pxdot = v cos psi,   pydot = v sin psi,   psidot = omega.
//! ```
//!
//! [`Unicycle`] is that model; `f_d(x, u)` is one RK4 step of it over the sampling time
//! `Ts` with `u` held. [`DisturbedUnicycle`] is the MPC model with a three-dimensional
//! disturbance `d = (d_a, d_b, d_c)` scaled by the applied speed `v`:
//!
//! ```text
//!   f(x, u, d) = f_d(x, u + v (d_a, d_b)) + Ts v (0, 0, d_c).
//! ```
//!
//! The real plant of the reproduction is the same map with `d = (d1, d2, d2)`: one
//! heading disturbance `d2` enters both the turn rate and the heading directly.

use crate::{ContinuousDynamics, Dims, Dynamics, Scalar, rk4_step};

/// Unicycle kinematics `xdot = (v cos psi, v sin psi, omega)` (no disturbance input).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Unicycle;

impl ContinuousDynamics for Unicycle {
    fn dims(&self) -> Dims {
        Dims {
            nx: 3,
            nu: 2,
            nd: 0,
        }
    }

    fn rate<S: Scalar>(&self, x: &[S], u: &[S], _d: &[S], xdot: &mut [S]) {
        let (s, c) = x[2].sin_cos();
        xdot[0] = u[0] * c;
        xdot[1] = u[0] * s;
        xdot[2] = u[1];
    }
}

/// The disturbed discrete unicycle `f(x, u, d) = f_d(x, u + v (d_a, d_b)) + Ts v (0, 0, d_c)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbedUnicycle {
    /// Sampling time `Ts` (the RK4 step).
    pub sampling_time: f64,
}

impl DisturbedUnicycle {
    /// The model with sampling time `sampling_time`.
    pub fn new(sampling_time: f64) -> Self {
        Self { sampling_time }
    }
}

impl Dynamics for DisturbedUnicycle {
    fn dims(&self) -> Dims {
        Dims {
            nx: 3,
            nu: 2,
            nd: 3,
        }
    }

    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]) {
        let v = u[0];
        let u_eff = [v + v * d[0], u[1] + v * d[1]];
        let no_d: [S; 0] = [];
        rk4_step(&Unicycle, self.sampling_time, x, &u_eff, &no_d, x_next);
        x_next[2] += v * d[2] * self.sampling_time;
    }
}
