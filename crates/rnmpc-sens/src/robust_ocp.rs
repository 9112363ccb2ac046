//! [`ParametricNlp`] for the robust NMPC of `rnmpc-ocp`.
//!
//! `theta` enters stage `k` through `p_k = (dbar_k, Lambda, sigma_k, M)`; the OCP gives,
//! stage by stage, the derivatives of its Lagrangian piece and of its nonlinear rows in
//! `(z_k, p_k)` ([`RobustOcp::stage_parameter_derivatives`]), and they are summed into
//! `theta` coordinates here. Rows and objective terms that are linear in the decision
//! variables (slacks, `x_{k+1}`, `Sigma_{k+1}`, `x_0 - s`) do not depend on `theta`.

use rnmpc_model::{Dynamics, InequalityConstraints, StageCost, TerminalCost};
use rnmpc_ocp::ocp::RobustOcp;

use crate::sensitivity::{ParameterDerivatives, ParametricNlp};

impl<F, L, T, H> ParametricNlp for RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn num_parameters(&self) -> usize {
        self.layout().theta.len()
    }

    fn parameter_gradient(&self, x: &[f64], lambda: &[f64], gradient: &mut [f64]) {
        gradient.fill(0.0);
        for k in 0..=self.layout().horizon {
            let s = self.stage_parameter_gradient(k, x, lambda);
            for (a, t) in s.theta_index.iter().enumerate() {
                if let Some(t) = t {
                    gradient[*t] += s.gradient[a];
                }
            }
        }
    }

    fn parameter_derivatives(&self, x: &[f64], lambda: &[f64], out: &mut ParameterDerivatives) {
        let p = self.num_parameters();
        out.gradient.clear();
        out.gradient.resize(p, 0.0);
        out.hessian.clear();
        out.hessian.resize(p * p, 0.0);
        out.mixed.clear();
        out.constraints.clear();
        for k in 0..=self.layout().horizon {
            let s = self.stage_parameter_derivatives(k, x, lambda);
            let nz = s.block.len();
            let dim = nz + s.theta_index.len();
            for (a, ta) in s.theta_index.iter().enumerate() {
                let Some(ta) = *ta else { continue };
                out.gradient[ta] += s.gradient[nz + a];
                for (b, tb) in s.theta_index.iter().enumerate() {
                    if let Some(tb) = *tb {
                        out.hessian[ta * p + tb] += s.hessian[(nz + a) * dim + nz + b];
                    }
                }
                for (i, &var) in s.block.iter().enumerate() {
                    let v = s.hessian[i * dim + nz + a];
                    if v != 0.0 {
                        out.mixed.push((var, ta, v));
                    }
                }
                let rows = s.rows_jacobian.len() / dim;
                for r in 0..rows {
                    let v = s.rows_jacobian[r * dim + nz + a];
                    if v != 0.0 {
                        out.constraints.push((s.rows_offset + r, ta, v));
                    }
                }
            }
        }
    }
}
