//! The OCP as an [`Nlp`]: sizes, bounds, the starting point, the sparsity patterns stated
//! once, and the evaluations (objective, gradient, constraints, Jacobian, Hessian of the
//! Lagrangian) in closed form, stage by stage.

use super::*;

impl<F, L, T, H> Nlp for RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn num_variables(&self) -> usize {
        self.core.layout.n
    }

    fn num_constraints(&self) -> usize {
        self.core.layout.m
    }

    fn stages(&self) -> Option<Stages> {
        Some(self.core.layout.stages())
    }

    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        let c = &self.core;
        let l = &c.layout;
        x_l.fill(f64::NEG_INFINITY);
        x_u.fill(f64::INFINITY);
        for (k, v) in l.variables.iter().enumerate() {
            if v.has_u {
                for i in 0..l.nu {
                    let (lo, hi) = match (&c.action, k) {
                        (Some(a), 0) => (a[i], a[i]),
                        _ => (c.config.input_lower[i], c.config.input_upper[i]),
                    };
                    x_l[v.u + i] = lo;
                    x_u[v.u + i] = hi;
                }
            }
            for j in 0..l.nh {
                x_l[v.zeta + j] = 0.0;
            }
        }
        g_l.fill(0.0);
        g_u.fill(0.0);
        for r in &l.rows {
            for j in 0..l.nh {
                g_l[r.obstacles + j] = f64::NEG_INFINITY;
            }
        }
    }

    fn initial_point(&self, x: &mut [f64]) {
        let c = &self.core;
        self.guess_from_trajectory(&c.x_ref, &c.u_ref, x);
    }

    fn jacobian_nnz(&self) -> usize {
        self.jac_rows.len()
    }

    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&self.jac_rows);
        cols.copy_from_slice(&self.jac_cols);
    }

    fn hessian_nnz(&self) -> usize {
        self.hess_rows.len()
    }

    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&self.hess_rows);
        cols.copy_from_slice(&self.hess_cols);
    }

    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        self.check_x(x)?;
        let c = &self.core;
        let l = &c.layout;
        let mut p = Buf::new();
        let mut total = 0.0;
        for k in 0..=l.horizon {
            c.stage_params(k, &mut p);
            let z: Buf<f64> = c.blocks[k].iter().map(|&i| x[i]).collect();
            total += c.stage_objective(k, &z, &p);
            let w = if k < l.horizon {
                &c.config.slack_weights
            } else {
                &c.config.terminal_slack_weights
            };
            let zeta = l.variables[k].zeta;
            for j in 0..l.nh {
                total += c.discounts[k] * w[j] * x[zeta + j];
            }
        }
        if total.is_finite() {
            Ok(total)
        } else {
            Err(EvalError)
        }
    }

    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()> {
        self.check_x(x)?;
        let c = &self.core;
        let l = &c.layout;
        let mut p = Buf::new();
        grad.fill(0.0);
        for k in 0..=l.horizon {
            c.stage_params(k, &mut p);
            let block = &c.blocks[k];
            let z: Buf<f64> = block.iter().map(|&i| x[i]).collect();
            let g = &mut self.scratch.grad[..block.len()];
            c.objective_gradient(k, &z, &p, g);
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

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        self.check_x(x)?;
        let c = &self.core;
        let l = &c.layout;
        let n = l.horizon;
        let mut p = Buf::new();
        for k in 0..=n {
            c.stage_params(k, &mut p);
            let z: Buf<f64> = c.blocks[k].iter().map(|&i| x[i]).collect();
            let v = &l.variables[k];
            let r = &l.rows[k];
            let m = c.rows_len(k);
            let rows = &mut self.scratch.rows[..m];
            c.stage_rows(k, &z, &p, rows);
            if k == 0 {
                for i in 0..l.nx {
                    g[r.initial + i] = x[v.x + i] - c.state[i];
                }
            }
            for j in 0..l.nh {
                g[r.obstacles + j] = rows[j] - x[v.zeta + j];
            }
            if k < n {
                let next = &l.variables[k + 1];
                for i in 0..l.nx {
                    g[r.dynamics + i] = x[next.x + i] + rows[l.nh + i];
                }
                for i in 0..l.ns {
                    g[r.covariance + i] = x[next.sigma + i] + rows[l.nh + l.nx + i];
                }
            }
        }
        finite_or_err(g)
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> EvalResult<()> {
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
            let jac = &mut self.scratch.jac[..m * nz];
            c.rows_jacobian_y(k, &z, &p, jac, &mut self.scratch.work);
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

    fn hessian_values(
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
            let pat = &c.patterns[k];
            let h = &mut self.scratch.hess[..nz * nz];
            // The objective by second-order AD over its Hessian's pattern, the rows in
            // closed form.
            h.fill(0.0);
            if obj_factor != 0.0 {
                c.objective_hessian(k, &z, obj_factor, &pat.cost_mask, h);
            }
            c.rows_hessian(k, &z, &p, &lambda[off..off + m], h, &mut self.scratch.work);
            for &(a, b) in &pat.hess_pairs {
                values[pos] = h[a * nz + b];
                pos += 1;
            }
        }
        debug_assert_eq!(pos, values.len());
        finite_or_err(values)
    }
}
