//! A hand-written baseline: Kanayama's kinematic tracking law (no obstacle handling).
//!
//! With the tracking error in the robot's frame,
//!
//! ```text
//!   e_x   =  cos(psi) (x_r - x) + sin(psi) (y_r - y),
//!   e_y   = -sin(psi) (x_r - x) + cos(psi) (y_r - y),
//!   e_psi =  psi_r - psi,
//! ```
//!
//! the law is `v = v_r cos(e_psi) + k_x e_x`,
//! `omega = omega_r + v_r (k_y e_y + k_psi sin(e_psi))`, clipped to the input bounds
//! (Kanayama et al., 1990). It drives the simulator without any optimiser, as a reference
//! point for the MPC schemes and for examples.

/// Kanayama's tracking law with input clipping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KanayamaController {
    /// Gain on the longitudinal error.
    pub k_x: f64,
    /// Gain on the lateral error.
    pub k_y: f64,
    /// Gain on the heading error.
    pub k_psi: f64,
    /// Lower input bounds `(v, omega)`.
    pub lower: [f64; 2],
    /// Upper input bounds `(v, omega)`.
    pub upper: [f64; 2],
}

impl KanayamaController {
    /// Gains `(1, 10, 3)`, a common choice for speeds below 1 m/s, with the given bounds.
    pub fn new(lower: [f64; 2], upper: [f64; 2]) -> Self {
        Self {
            k_x: 1.0,
            k_y: 10.0,
            k_psi: 3.0,
            lower,
            upper,
        }
    }

    /// The input for state `x` and reference state and input `(x_ref, u_ref)`.
    pub fn control(&self, x: &[f64; 3], x_ref: &[f64; 3], u_ref: &[f64; 2]) -> [f64; 2] {
        let (s, c) = x[2].sin_cos();
        let (dx, dy) = (x_ref[0] - x[0], x_ref[1] - x[1]);
        let ex = c * dx + s * dy;
        let ey = -s * dx + c * dy;
        let epsi = x_ref[2] - x[2];
        let v = u_ref[0] * epsi.cos() + self.k_x * ex;
        let w = u_ref[1] + u_ref[0] * (self.k_y * ey + self.k_psi * epsi.sin());
        [
            v.clamp(self.lower[0], self.upper[0]),
            w.clamp(self.lower[1], self.upper[1]),
        ]
    }
}
