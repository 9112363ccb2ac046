//! Quadratic tracking costs.
//!
//! ```text
//!   l(x, u) = (x - x_ref)' Q (x - x_ref) + (u - u_ref)' R (u - u_ref),
//!   T(x)    = (x - x_ref)' Q_f (x - x_ref),
//! ```
//!
//! with diagonal `Q`, `R`, `Q_f` given by their diagonals. The state Hessian of `l` is the
//! constant `2 Q` ([`QuadraticTracking::state_hessian`]), which the robust NMPC uses in its
//! cost modification `phi = Tr(d2l/dx2 M Sigma)`.

use crate::{Scalar, StageCost, TerminalCost};

/// `l(x, u) = (x - x_ref)' diag(q) (x - x_ref) + (u - u_ref)' diag(r) (u - u_ref)`.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadraticTracking {
    /// Diagonal of `Q` (length `nx`).
    pub state_weights: Vec<f64>,
    /// Diagonal of `R` (length `nu`).
    pub input_weights: Vec<f64>,
}

impl QuadraticTracking {
    /// `d2l/dx2 = 2 Q`, row-major `nx x nx`.
    pub fn state_hessian(&self) -> Vec<f64> {
        let n = self.state_weights.len();
        let mut h = vec![0.0; n * n];
        for (i, q) in self.state_weights.iter().enumerate() {
            h[i * n + i] = 2.0 * q;
        }
        h
    }
}

fn weighted_square<S: Scalar>(z: &[S], z_ref: &[f64], weights: &[f64]) -> S {
    let mut acc = S::cst(0.0);
    for ((zi, ri), wi) in z.iter().zip(z_ref).zip(weights) {
        let e = *zi - *ri;
        acc += e * e * *wi;
    }
    acc
}

impl StageCost for QuadraticTracking {
    fn stage_cost<S: Scalar>(&self, x: &[S], u: &[S], x_ref: &[f64], u_ref: &[f64]) -> S {
        weighted_square(x, x_ref, &self.state_weights)
            + weighted_square(u, u_ref, &self.input_weights)
    }
}

/// `T(x) = (x - x_ref)' diag(q_f) (x - x_ref)`.
#[derive(Debug, Clone, PartialEq)]
pub struct QuadraticTerminal {
    /// Diagonal of `Q_f`.
    pub weights: Vec<f64>,
}

impl TerminalCost for QuadraticTerminal {
    fn terminal_cost<S: Scalar>(&self, x: &[S], x_ref: &[f64]) -> S {
        weighted_square(x, x_ref, &self.weights)
    }
}
