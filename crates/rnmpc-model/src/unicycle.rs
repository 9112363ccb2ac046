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
//!
//! With the input held, the heading rate is constant, so one RK4 step has a closed form:
//! with `v' = v (1 + d_a)`, `w' = omega + v d_b`, `t_i = psi + i Ts w' / 2`,
//!
//! ```text
//!   C = cos t_0 + 4 cos t_1 + cos t_2,     S = sin t_0 + 4 sin t_1 + sin t_2,
//!   f = (px + Ts/6 v' C,  py + Ts/6 v' S,  psi + Ts w' + Ts v d_c).
//! ```
//!
//! [`DisturbedUnicycle`] evaluates that form and its hand-written Jacobians (checked
//! against RK4 and against AD in the tests); with `dC/dpsi = -S`, `dS/dpsi = C`,
//! `dC/dw' = -Ts (2 sin t_1 + sin t_2)`, `dS/dw' = Ts (2 cos t_1 + cos t_2)` and the chain
//! rule through `v'` and `w'`. The same code runs on [`Jet`]s
//! ([`Dynamics::jacobians_jet`]) and [`CrossJet`]s ([`Dynamics::jacobians_cross`]): the
//! Jacobians' first and second derivatives in one pass.

use crate::jet::{Arithmetic, CrossJet, Jet};
use crate::{ContinuousDynamics, Dims, DimsKernel, Dynamics, FixedDims, Scalar, rk4_step};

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

    fn with_dims<K: DimsKernel>(&self, kernel: K) -> K::Output {
        kernel.run(FixedDims::<3, 2, 3>)
    }

    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]) {
        let t = self.trig(x, u, d);
        let h6 = self.sampling_time / 6.0;
        x_next[0] = x[0] + t.v_eff * t.c * h6;
        x_next[1] = x[1] + t.v_eff * t.s * h6;
        x_next[2] = x[2] + (t.w_eff + u[0] * d[2]) * self.sampling_time;
    }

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
        self.jacobians_of(x, u, d, x_next, jx, ju, jd);
    }

    fn jacobians_jet<const N: usize>(
        &self,
        x: &[Jet<N>],
        u: &[Jet<N>],
        d: &[Jet<N>],
        x_next: &mut [Jet<N>],
        jx: &mut [Jet<N>],
        ju: &mut [Jet<N>],
        jd: &mut [Jet<N>],
    ) -> bool {
        self.jacobians_of(x, u, d, x_next, jx, ju, jd);
        true
    }

    fn jacobians_cross<const A: usize, const B: usize>(
        &self,
        x: &[CrossJet<A, B>],
        u: &[CrossJet<A, B>],
        d: &[CrossJet<A, B>],
        x_next: &mut [CrossJet<A, B>],
        jx: &mut [CrossJet<A, B>],
        ju: &mut [CrossJet<A, B>],
        jd: &mut [CrossJet<A, B>],
    ) -> bool {
        self.jacobians_of(x, u, d, x_next, jx, ju, jd);
        true
    }
}

impl DisturbedUnicycle {
    /// The hand-written Jacobians over any [`Arithmetic`]: [`Dynamics::jacobians`] for
    /// a [`Scalar`] and [`Dynamics::jacobians_jet`] for a [`Jet`] run this same code.
    #[allow(clippy::too_many_arguments)] // as `Dynamics::jacobians`
    fn jacobians_of<S: Arithmetic>(
        &self,
        x: &[S],
        u: &[S],
        d: &[S],
        x_next: &mut [S],
        jx: &mut [S],
        ju: &mut [S],
        jd: &mut [S],
    ) {
        let h = self.sampling_time;
        let h6 = h / 6.0;
        let t = self.trig(x, u, d);
        let (v, one, zero) = (u[0], S::constant(1.0), S::constant(0.0));
        x_next[0] = x[0] + t.v_eff * t.c * h6;
        x_next[1] = x[1] + t.v_eff * t.s * h6;
        x_next[2] = x[2] + (t.w_eff + v * d[2]) * h;
        // d(C, S)/dw'
        let dc_dw = -t.ps * h;
        let ds_dw = t.pc * h;
        // df/dx
        let jx_vals = [
            one,
            zero,
            -t.v_eff * t.s * h6,
            zero,
            one,
            t.v_eff * t.c * h6,
            zero,
            zero,
            one,
        ];
        jx[..9].copy_from_slice(&jx_vals);
        // dv'/dv = 1 + d_a, dw'/dv = d_b, dw'/domega = 1.
        let dva = one + d[0];
        ju[0] = (t.c * dva + t.v_eff * dc_dw * d[1]) * h6;
        ju[1] = t.v_eff * dc_dw * h6;
        ju[2] = (t.s * dva + t.v_eff * ds_dw * d[1]) * h6;
        ju[3] = t.v_eff * ds_dw * h6;
        ju[4] = (d[1] + d[2]) * h;
        ju[5] = S::constant(h);
        // dv'/dd_a = v, dw'/dd_b = v.
        jd[0] = t.c * v * h6;
        jd[1] = t.v_eff * dc_dw * v * h6;
        jd[2] = zero;
        jd[3] = t.s * v * h6;
        jd[4] = t.v_eff * ds_dw * v * h6;
        jd[5] = zero;
        jd[6] = zero;
        jd[7] = v * h;
        jd[8] = v * h;
    }
}

/// The trigonometric sums of the closed-form RK4 step.
struct Trig<S> {
    v_eff: S,
    w_eff: S,
    c: S,
    s: S,
    /// `2 cos t_1 + cos t_2`.
    pc: S,
    /// `2 sin t_1 + sin t_2`.
    ps: S,
}

impl DisturbedUnicycle {
    fn trig<S: Arithmetic>(&self, x: &[S], u: &[S], d: &[S]) -> Trig<S> {
        let v = u[0];
        let v_eff = v + v * d[0];
        let w_eff = u[1] + v * d[1];
        let half = w_eff * (0.5 * self.sampling_time);
        let (s0, c0) = x[2].sine_cosine();
        let (s1, c1) = (x[2] + half).sine_cosine();
        let (s2, c2) = (x[2] + half * 2.0).sine_cosine();
        Trig {
            v_eff,
            w_eff,
            c: c0 + c1 * 4.0 + c2,
            s: s0 + s1 * 4.0 + s2,
            pc: c1 * 2.0 + c2,
            ps: s1 * 2.0 + s2,
        }
    }

    /// One RK4 step of the unicycle with the disturbed inputs, by the generic
    /// [`rk4_step`] (the definition the closed form reproduces).
    pub fn next_state_rk4<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]) {
        let v = u[0];
        let u_eff = [v + v * d[0], u[1] + v * d[1]];
        let no_d: [S; 0] = [];
        rk4_step(&Unicycle, self.sampling_time, x, &u_eff, &no_d, x_next);
        x_next[2] += v * d[2] * self.sampling_time;
    }
}
