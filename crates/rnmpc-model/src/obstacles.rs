//! Elliptic obstacles as smooth inequality constraints on the position.
//!
//! Obstacle `j` with centre `c_j` and semi-axes `r_j` (axis-aligned):
//!
//! ```text
//!   h_j(x) = 1 - ((px - cx_j) / rx_j)^2 - ((py - cy_j) / ry_j)^2 <= 0,
//! ```
//!
//! so `h_j > 0` inside the ellipse and `h_j <= 0` outside. `h` does not depend on `u`; its
//! gradient in `x` is `(-2 (px - cx) / rx^2, -2 (py - cy) / ry^2, 0)`.

use crate::jet::{Arithmetic, Jet};
use crate::{InequalityConstraints, Scalar};

/// An axis-aligned elliptic obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipticObstacle {
    /// Centre `(cx, cy)`.
    pub center: [f64; 2],
    /// Semi-axes `(rx, ry)`, both positive.
    pub radii: [f64; 2],
}

impl EllipticObstacle {
    /// `h(px, py) = 1 - ((px - cx)/rx)^2 - ((py - cy)/ry)^2`.
    pub fn h<S: Scalar>(&self, px: S, py: S) -> S {
        let ex = (px - self.center[0]) / self.radii[0];
        let ey = (py - self.center[1]) / self.radii[1];
        S::cst(1.0) - ex * ex - ey * ey
    }

    /// Gradient of `h` with respect to the state `(px, py, psi)`.
    pub fn gradient(&self, px: f64, py: f64) -> [f64; 3] {
        [
            -2.0 * (px - self.center[0]) / (self.radii[0] * self.radii[0]),
            -2.0 * (py - self.center[1]) / (self.radii[1] * self.radii[1]),
            0.0,
        ]
    }
}

/// A set of elliptic obstacles, one constraint row each, on the first two states.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EllipticObstacles {
    /// The obstacles.
    pub obstacles: Vec<EllipticObstacle>,
}

impl InequalityConstraints for EllipticObstacles {
    fn count(&self) -> usize {
        self.obstacles.len()
    }

    fn eval<S: Scalar>(&self, x: &[S], _u: &[S], h: &mut [S]) {
        for (hj, ob) in h.iter_mut().zip(&self.obstacles) {
            *hj = ob.h(x[0], x[1]);
        }
    }

    fn jacobians<S: Scalar>(&self, x: &[S], u: &[S], h: &mut [S], hx: &mut [S], hu: &mut [S]) {
        self.jacobians_of(x, u, h, hx, hu);
    }

    fn jacobians_jet<const N: usize>(
        &self,
        x: &[Jet<N>],
        u: &[Jet<N>],
        h: &mut [Jet<N>],
        hx: &mut [Jet<N>],
        hu: &mut [Jet<N>],
    ) -> bool {
        self.jacobians_of(x, u, h, hx, hu);
        true
    }
}

impl EllipticObstacles {
    /// `h` and its gradient over any [`Arithmetic`]: the same code serves
    /// [`InequalityConstraints::jacobians`] and [`InequalityConstraints::jacobians_jet`].
    fn jacobians_of<S: Arithmetic>(
        &self,
        x: &[S],
        _u: &[S],
        h: &mut [S],
        hx: &mut [S],
        hu: &mut [S],
    ) {
        let nx = x.len();
        hx.fill(S::constant(0.0));
        hu.fill(S::constant(0.0));
        for (j, ob) in self.obstacles.iter().enumerate() {
            let ex = (x[0] - ob.center[0]) / ob.radii[0];
            let ey = (x[1] - ob.center[1]) / ob.radii[1];
            h[j] = S::constant(1.0) - ex * ex - ey * ey;
            hx[j * nx] = ex * (-2.0 / ob.radii[0]);
            hx[j * nx + 1] = ey * (-2.0 / ob.radii[1]);
        }
    }
}
