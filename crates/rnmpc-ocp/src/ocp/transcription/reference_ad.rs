//! The AD versions of the solver's derivative callbacks, the reference the closed forms
//! of [`Nlp`] are tested against (`tests/ocp_derivatives.rs`): forward AD of the whole
//! stage objective for the gradient, of the stage constraints for the Jacobian, and
//! forward-over-forward AD of the stage Lagrangian for the Hessian, each in every
//! variable of the stage (`Sigma_k` included), so that nothing of the closed forms is
//! reused. Slower than the closed forms and only built with the `test-support` feature.

use super::*;

/// The AD versions of the solver's derivative callbacks (slower; the closed forms of
/// [`Nlp`] are checked against them).
impl<F, L, T, H> RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// [`Nlp::gradient`] by forward AD of the whole stage objective: the reference the
    /// closed form is tested against.
    ///
    /// # Errors
    /// [`EvalError`] for a non-finite point or result.
    pub fn ad_gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()> {
        self.check_x(x)?;
        let c = &self.core;
        let l = &c.layout;
        let mut p = Buf::new();
        grad.fill(0.0);
        for k in 0..=l.horizon {
            c.stage_params(k, &mut p);
            let block = &c.blocks[k];
            let z: Buf<f64> = block.iter().map(|&i| x[i]).collect();
            let f = StageEval {
                core: c,
                k,
                params: &p,
                with_params: false,
                kind: Kind::Objective,
            };
            let g = &mut self.scratch.grad[..block.len()];
            gradient(&f, &z, g);
            for (a, &col) in block.iter().enumerate() {
                grad[col] += g[a];
            }
            let w = if k < l.horizon {
                &c.config.slack_weights
            } else {
                &c.config.terminal_slack_weights
            };
            let zeta = l.variables[k].zeta;
            for j in 0..l.nh {
                grad[zeta + j] = c.discounts[k] * w[j];
            }
        }
        finite_or_err(grad)
    }

    /// [`Nlp::jacobian_values`] with the `(x, u)` columns by forward AD of the stage
    /// rows: the reference the closed form is tested against.
    ///
    /// # Errors
    /// [`EvalError`] for a non-finite point or result.
    pub fn ad_jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> EvalResult<()> {
        self.check_x(x)?;
        let c = &self.core;
        let l = &c.layout;
        let (nx, nh, ns) = (l.nx, l.nh, l.ns);
        let n = l.horizon;
        let mut p = Buf::new();
        let mut pos = 0;
        for k in 0..=n {
            c.stage_params(k, &mut p);
            let block = &c.blocks[k];
            let nz = block.len();
            let z: Buf<f64> = block.iter().map(|&i| x[i]).collect();
            let m = c.rows_len(k);
            let f = StageEval {
                core: c,
                k,
                params: &p,
                with_params: false,
                kind: Kind::Rows,
            };
            let (rows, jac) = (&mut self.scratch.rows[..m], &mut self.scratch.jac[..m * nz]);
            jacobian(&f, &z, rows, jac);
            let pat = &c.patterns[k];
            if k == 0 {
                values[pos..pos + nx].fill(1.0);
                pos += nx;
            }
            for j in 0..nh {
                for &a in &pat.row_cols[j] {
                    values[pos] = jac[j * nz + a];
                    pos += 1;
                }
                values[pos] = -1.0;
                pos += 1;
            }
            if k < n {
                for i in nh..nh + nx + ns {
                    values[pos] = 1.0;
                    pos += 1;
                    for &a in &pat.row_cols[i] {
                        values[pos] = jac[i * nz + a];
                        pos += 1;
                    }
                }
            }
        }
        debug_assert_eq!(pos, values.len());
        finite_or_err(values)
    }

    /// [`Nlp::hessian_values`] by second-order forward AD (hyper-dual passes) of the
    /// stage Lagrangian: the reference the closed form is tested against.
    ///
    /// # Errors
    /// [`EvalError`] for a non-finite point or result.
    pub fn ad_hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> EvalResult<()> {
        self.check_x(x)?;
        let c = &self.core;
        let l = &c.layout;
        let mut p = Buf::new();
        let mut pos = 0;
        for k in 0..=l.horizon {
            c.stage_params(k, &mut p);
            let block = &c.blocks[k];
            let nz = block.len();
            let z: Buf<f64> = block.iter().map(|&i| x[i]).collect();
            let m = c.rows_len(k);
            let off = l.rows[k].obstacles;
            let nh = l.nh;
            let model = StageEval {
                core: c,
                k,
                params: &p,
                with_params: false,
                kind: Kind::LagrangianModel {
                    obj_factor,
                    weights: &lambda[off + nh..off + m],
                },
            };
            let obstacles = StageEval {
                kind: Kind::LagrangianObstacles {
                    weights: &lambda[off..off + nh],
                },
                ..model
            };
            let pat = &c.patterns[k];
            let (g, h) = (
                &mut self.scratch.grad[..nz],
                &mut self.scratch.hess[..nz * nz],
            );
            // every pair by second-order passes (the Sigma-Sigma block of the covariance
            // rows, linear in Sigma, comes out zero)
            hessian_masked(&model, &z, g, h, |i, j| pat.model_mask[j * nz + i]);
            // The obstacle rows vanish from the Hessian when their weights are zero.
            if lambda[off..off + nh].iter().any(|w| *w != 0.0) {
                let h2 = &mut self.scratch.hess2[..nz * nz];
                hessian_masked(&obstacles, &z, g, h2, |i, j| pat.obstacle_mask[j * nz + i]);
                for (a, b) in h.iter_mut().zip(h2.iter()) {
                    *a += *b;
                }
            }
            for &(a, b) in &pat.hess_pairs {
                values[pos] = h[a * nz + b];
                pos += 1;
            }
        }
        debug_assert_eq!(pos, values.len());
        finite_or_err(values)
    }
}
