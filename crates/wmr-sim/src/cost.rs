//! The RL baseline cost (the paper's eq. BL):
//!
//! ```text
//!   L(s, a) = l(s, a) + w' max(0, h(s)),
//! ```
//!
//! the tracking cost at the step's reference plus a weighted penalty on the obstacle
//! constraints `h_j(s) <= 0` (positive inside an obstacle).

use rnmpc_model::obstacles::EllipticObstacles;
use rnmpc_model::tracking::QuadraticTracking;
use rnmpc_model::{InequalityConstraints, StageCost};

/// `L(s, a) = l(s, a) + w' max(0, h(s))`.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineCost {
    /// The tracking cost `l`.
    pub tracking: QuadraticTracking,
    /// The obstacles `h`.
    pub obstacles: EllipticObstacles,
    /// Violation weights `w`, one per obstacle.
    pub violation_weights: Vec<f64>,
}

impl BaselineCost {
    /// `h_j(s)` for every obstacle.
    pub fn constraint_values(&self, s: &[f64; 3]) -> Vec<f64> {
        let mut h = vec![0.0; self.obstacles.count()];
        self.obstacles.eval(s, &[0.0, 0.0], &mut h);
        h
    }

    /// `L(s, a)` at the step's reference `(x_ref, u_ref)`.
    pub fn eval(&self, s: &[f64; 3], a: &[f64; 2], x_ref: &[f64; 3], u_ref: &[f64; 2]) -> f64 {
        let penalty: f64 = self
            .constraint_values(s)
            .iter()
            .zip(&self.violation_weights)
            .map(|(h, w)| w * h.max(0.0))
            .sum();
        self.tracking.stage_cost(s, a, x_ref, u_ref) + penalty
    }
}
