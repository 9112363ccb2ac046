//! The AD versions of the solver's derivative callbacks, the reference the closed forms
//! of [`Nlp`] are tested against (`tests/ocp_derivatives.rs`): forward AD of the whole
//! stage objective for the gradient, of the stage constraints for the Jacobian, and
//! forward-over-forward AD of the stage Lagrangian for the Hessian. Slower than the
//! closed forms and only built with the `test-support` feature.

use super::*;
use rnmpc_model::covariance::closed_loop_jacobians;

/// `-d(w' c)/dSigma_k` (packed) as a function of `z_k`, `c` the covariance rows
/// `A Sigma A' + B Lambda B'` and `w` their multipliers: with `N` the symmetric matrix of
/// `w` (`N_ii = w_ii`, `N_ij = w_ij / 2`) and `G = A' N A`, entry `(a, b)` is `G_aa` on the
/// diagonal and `2 G_ab` off it. Its Jacobian in `(x_k, u_k)` is the mixed
/// `(x, u)`-`Sigma` block of the Lagrangian's Hessian (the covariance rows are linear in
/// `Sigma`, so that block is a first derivative of `A`, not a second one of the rows).
struct CovSigmaGradient<'a, F, L, T, H> {
    core: &'a Core<F, L, T, H>,
    k: usize,
    params: &'a [f64],
    weights: &'a [f64],
}

impl<F, L, T, H> VectorFunction for CovSigmaGradient<'_, F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn input_dim(&self) -> usize {
        self.core.block_len(self.k)
    }
    fn output_dim(&self) -> usize {
        self.core.layout.ns
    }
    fn eval<S: Scalar>(&self, z: &[S], out: &mut [S]) {
        let c = self.core;
        let (nx, nu, nd, _, _) = c.dims();
        let po = StageParameters::new(nx, nd);
        let (x, u) = (&z[..nx], &z[nx..nx + nu]);
        let d: Buf<S> = self.params[po.dbar..po.dbar + nd]
            .iter()
            .map(|&v| S::cst(v))
            .collect();
        let zero = S::cst(0.0);
        let mut xn: Buf<S> = SmallVec::from_elem(zero, nx);
        let mut a: Buf<S> = SmallVec::from_elem(zero, nx * nx);
        let mut ju: Buf<S> = SmallVec::from_elem(zero, nx * nu);
        let mut jd: Buf<S> = SmallVec::from_elem(zero, nx * nd);
        let gain = &c.gains[self.k * nu * nx..(self.k + 1) * nu * nx];
        closed_loop_jacobians(
            &c.model.dynamics,
            x,
            u,
            &d,
            gain,
            &mut xn,
            &mut a,
            &mut ju,
            &mut jd,
        );
        // N A (nx x nx)
        let mut na: Buf<S> = SmallVec::from_elem(zero, nx * nx);
        for i in 0..nx {
            for b in 0..nx {
                let mut acc = zero;
                for j in 0..nx {
                    let w = self.weights[packed_index(nx, i, j)];
                    let nij = if i == j { w } else { 0.5 * w };
                    acc += a[j * nx + b] * nij;
                }
                na[i * nx + b] = acc;
            }
        }
        for ra in 0..nx {
            for rb in ra..nx {
                let mut g = zero;
                for i in 0..nx {
                    g += a[i * nx + ra] * na[i * nx + rb];
                }
                let coef = if ra == rb { -1.0 } else { -2.0 };
                out[packed_index(nx, ra, rb)] = g * coef;
            }
        }
    }
}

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
            let v = &l.variables[k];
            if v.has_sigma {
                // AD passes in (x, u) only; the Sigma columns in closed form.
                let sigma_start = if v.has_u { nx + l.nu } else { nx };
                jacobian_masked(&f, &z, rows, jac, |col| col < sigma_start);
                c.sigma_columns(k, &z, &p, sigma_start, jac);
            } else {
                jacobian(&f, &z, rows, jac);
            }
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
            let v = &l.variables[k];
            let sigma_start = if v.has_u { l.nx + l.nu } else { l.nx };
            // (x, u)-(x, u) pairs by second-order passes; the (x, u)-Sigma block as the
            // Jacobian of the rows' Sigma-gradient; no Sigma-Sigma block (linear).
            hessian_masked(&model, &z, g, h, |i, j| {
                j < sigma_start && pat.model_mask[j * nz + i]
            });
            if v.has_sigma && k < l.horizon {
                let ns = l.ns;
                let cov_weights = &lambda[l.rows[k].covariance..l.rows[k].covariance + ns];
                let f = CovSigmaGradient {
                    core: c,
                    k,
                    params: &p,
                    weights: cov_weights,
                };
                let (vals, jac) = (
                    &mut self.scratch.rows[..ns],
                    &mut self.scratch.jac[..ns * nz],
                );
                jacobian_masked(&f, &z, vals, jac, |col| {
                    col < sigma_start && (0..ns).any(|q| pat.model_mask[col * nz + sigma_start + q])
                });
                for q in 0..ns {
                    for col in 0..sigma_start {
                        let val = jac[q * nz + col];
                        h[col * nz + sigma_start + q] = val;
                        h[(sigma_start + q) * nz + col] = val;
                    }
                }
            }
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

impl<F, L, T, H> Core<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// Writes the `Sigma_k` columns (block positions `sigma_start..`) of the stage rows'
    /// Jacobian (row-major, `nz` columns) in closed form: the covariance rows are linear
    /// in `Sigma`, `d(A Sigma A')_ij / dSigma_ab = A_ia A_jb + A_ib A_ja` (`A_ia A_ja` on
    /// the diagonal); an obstacle row has `m r'(q) (b_a b_b)` (doubled off the diagonal),
    /// `q = b' Sigma b`. Used by the AD reference Jacobian.
    fn sigma_columns(&self, k: usize, z: &[f64], p: &[f64], sigma_start: usize, jac: &mut [f64]) {
        let (nx, nu, nd, nh, ns) = self.dims();
        let n = self.layout.horizon;
        let nz = z.len();
        let po = StageParameters::new(nx, nd);
        let x = &z[..nx];
        let sigma = &z[sigma_start..sigma_start + ns];
        let (mut ub, mut sb) = (Buf::new(), Buf::new());
        let (_, u, _) = self.split(k, z, &mut ub, &mut sb);
        // Obstacle rows.
        let mut hv: Buf<f64> = SmallVec::from_elem(0.0, nh);
        let mut bs: Buf<f64> = SmallVec::from_elem(0.0, nh * nx);
        let mut qs: Buf<f64> = SmallVec::from_elem(0.0, nh);
        let margin = self.tightening(k, x, u, sigma, p, &mut hv, &mut bs, &mut qs);
        let eps = self.config.sqrt_eps;
        for j in 0..nh {
            let (b, q) = (&bs[j * nx..(j + 1) * nx], qs[j]);
            let dr = if q >= 0.0 {
                0.5 / (q + eps).sqrt()
            } else {
                eps.sqrt() * (q / (2.0 * eps)).exp() / (2.0 * eps)
            };
            for a in 0..nx {
                for c in a..nx {
                    let mult = if a == c { 1.0 } else { 2.0 };
                    jac[j * nz + sigma_start + packed_index(nx, a, c)] =
                        margin * dr * mult * b[a] * b[c];
                }
            }
        }
        if k >= n {
            return;
        }
        // Dynamics rows do not depend on Sigma.
        for i in 0..nx {
            for q in 0..ns {
                jac[(nh + i) * nz + sigma_start + q] = 0.0;
            }
        }
        // Covariance rows: -(A Sigma A').
        let d = &p[po.dbar..po.dbar + nd];
        let (mut xn, mut a, mut ju, mut jd): (Buf<f64>, Buf<f64>, Buf<f64>, Buf<f64>) = (
            SmallVec::from_elem(0.0, nx),
            SmallVec::from_elem(0.0, nx * nx),
            SmallVec::from_elem(0.0, nx * nu),
            SmallVec::from_elem(0.0, nx * nd),
        );
        self.model
            .dynamics
            .jacobians(x, u, d, &mut xn, &mut a, &mut ju, &mut jd);
        // A = df/dx - df/du K, summed in this order (the closed loop near obstacle 3 is
        // sensitive to its rounding, docs/ocp.md).
        let gain = &self.gains[k * nu * nx..(k + 1) * nu * nx];
        for i in 0..nx {
            for j in 0..nx {
                a[i * nx + j] -= (0..nu)
                    .map(|l| ju[i * nu + l] * gain[l * nx + j])
                    .sum::<f64>();
            }
        }
        for r in 0..nx {
            for s2 in r..nx {
                let row = nh + nx + packed_index(nx, r, s2);
                for ia in 0..nx {
                    for ib in ia..nx {
                        let dv = if ia == ib {
                            a[r * nx + ia] * a[s2 * nx + ia]
                        } else {
                            a[r * nx + ia] * a[s2 * nx + ib] + a[r * nx + ib] * a[s2 * nx + ia]
                        };
                        jac[row * nz + sigma_start + packed_index(nx, ia, ib)] = -dv;
                    }
                }
            }
        }
    }
}
