//! The figure-eight reference: a lemniscate of Gerono traversed at constant angular rate.
//!
//! With `w0 = 2 pi / T_lap`, centre `c` and amplitudes `(a, b)`:
//!
//! ```text
//!   px(t) = cx + a sin(w0 t),           py(t) = cy + b sin(2 w0 t),
//!   px'   = a w0 cos(w0 t),             py'   = 2 b w0 cos(2 w0 t),
//!   px''  = -a w0^2 sin(w0 t),          py''  = -4 b w0^2 sin(2 w0 t),
//!   v     = sqrt(px'^2 + py'^2),        omega = (px' py'' - py' px'') / v^2,
//! ```
//!
//! and the heading `psi` is the tangent angle made continuous. A figure-eight has turning
//! number 0, so the continuous heading is periodic; on the branch with
//! `psi(0) = atan2(py'(0), px'(0))` it stays within
//! `[psi(0) - pi - 2 psi(0), psi(0)]` when `a, b > 0`, an interval shorter than `2 pi`,
//! and `psi = atan2(py', px')` shifted by `-2 pi` where that value exceeds `pi/2`
//! (between the interval's two ends) is that branch, in closed form.
//!
//! Reference index `k` means time `t = k Ts`; one lap is `lap_steps` samples. The path
//! is periodic, so an index is reduced modulo the lap before it becomes a time:
//! `t = (k mod lap_steps) Ts` is exact for every `usize` index (an unreduced `k Ts`
//! loses digits as `k` grows, about `1e-5` from `k = 3e12` on), and a window
//! `k0 + j` is formed as `(k0 mod lap_steps) + j` ([`FigureEight::index`]), which
//! cannot overflow.

use std::f64::consts::PI;

/// The figure-eight path and its timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FigureEight {
    /// Centre `(cx, cy)`.
    pub center: [f64; 2],
    /// Amplitudes `(a, b)`: half-width in `x`, half-height in `y`.
    pub amplitude: [f64; 2],
    /// Samples per lap.
    pub lap_steps: usize,
    /// Sampling time `Ts`.
    pub sampling_time: f64,
}

impl FigureEight {
    /// Angular rate `w0 = 2 pi / (lap_steps Ts)`.
    pub fn angular_rate(&self) -> f64 {
        2.0 * PI / (self.lap_steps as f64 * self.sampling_time)
    }

    /// Lap period `T_lap = lap_steps Ts`.
    pub fn lap_time(&self) -> f64 {
        self.lap_steps as f64 * self.sampling_time
    }

    fn derivatives(&self, t: f64) -> ([f64; 2], [f64; 2], [f64; 2]) {
        let w = self.angular_rate();
        let [a, b] = self.amplitude;
        let (s1, c1) = (w * t).sin_cos();
        let (s2, c2) = (2.0 * w * t).sin_cos();
        (
            [self.center[0] + a * s1, self.center[1] + b * s2],
            [a * w * c1, 2.0 * b * w * c2],
            [-a * w * w * s1, -4.0 * b * w * w * s2],
        )
    }

    /// Reference state `(px, py, psi)` at time `t`, heading continuous.
    pub fn state_at(&self, t: f64) -> [f64; 3] {
        let (p, dp, _) = self.derivatives(t);
        let raw = dp[1].atan2(dp[0]);
        let psi = if raw > 0.5 * PI { raw - 2.0 * PI } else { raw };
        [p[0], p[1], psi]
    }

    /// Reference input `(v, omega)` at time `t`.
    pub fn input_at(&self, t: f64) -> [f64; 2] {
        let (_, dp, ddp) = self.derivatives(t);
        let v2 = dp[0] * dp[0] + dp[1] * dp[1];
        [v2.sqrt(), (dp[0] * ddp[1] - dp[1] * ddp[0]) / v2]
    }

    /// The time of index `k` within its lap: `(k mod lap_steps) Ts` (a lap of 0 samples
    /// counts as 1).
    pub fn time_of(&self, k: usize) -> f64 {
        (k % self.lap_steps.max(1)) as f64 * self.sampling_time
    }

    /// The index `k0 + j` reduced modulo the lap, without overflow for any `k0`.
    pub fn index(&self, k0: usize, j: usize) -> usize {
        let lap = self.lap_steps.max(1);
        (k0 % lap + j % lap) % lap
    }

    /// Reference state at index `k` (`t = (k mod lap_steps) Ts`).
    pub fn state(&self, k: usize) -> [f64; 3] {
        self.state_at(self.time_of(k))
    }

    /// Reference input at index `k`.
    pub fn input(&self, k: usize) -> [f64; 2] {
        self.input_at(self.time_of(k))
    }
}
