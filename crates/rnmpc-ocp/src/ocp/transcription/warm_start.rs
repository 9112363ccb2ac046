//! Starting points of the OCP's NLP: a guess from a state and input trajectory (the
//! covariance propagated along it, the slacks at their smallest feasible values), the
//! trajectory read back from a solution, and the shifted warm start of a closed loop (a
//! previous solution moved forward by one or more stages, the last stage repeated).

use super::*;

impl<F, L, T, H> RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// A primal point built from a state and input trajectory (`N + 1` states, `N` inputs,
    /// row by row): `x_0 = s`, the given `x_k` and `u_k` (inputs clipped to the bounds,
    /// `u_0 = a` for `Q`), `Sigma_k` propagated along them, and slacks
    /// `zeta = max(0, h + margin)` that make every obstacle row feasible. The OCP's
    /// [`Nlp::initial_point`] is this guess on the reference window; a nominal NMPC
    /// solution gives a better one for the robust scheme.
    pub fn guess_from_trajectory(&self, states: &[f64], inputs: &[f64], x: &mut [f64]) {
        let c = &self.core;
        let l = &c.layout;
        let (nx, nu, nd) = (l.nx, l.nu, l.nd);
        x.fill(0.0);
        for (k, v) in l.variables.iter().enumerate() {
            x[v.x..v.x + nx].copy_from_slice(&states[k * nx..(k + 1) * nx]);
            if v.has_u {
                for i in 0..nu {
                    let u = match (&c.action, k) {
                        (Some(a), 0) => a[i],
                        _ => inputs[k * nu + i]
                            .clamp(c.config.input_lower[i], c.config.input_upper[i]),
                    };
                    x[v.u + i] = u;
                }
            }
        }
        x[..nx].copy_from_slice(&c.state);
        if l.robust() {
            // Sigma along the guess: Sigma_{k+1} = A Sigma A' + B Lambda B'.
            let po = StageParameters::new(nx, nd);
            let mut p = Buf::new();
            let mut sigma: Buf<f64> = SmallVec::from_elem(0.0, l.ns);
            let mut next: Buf<f64> = SmallVec::from_elem(0.0, l.ns);
            for k in 0..l.horizon {
                c.stage_params(k, &mut p);
                let v = &l.variables[k];
                let gain = &c.gains[k * nu * nx..(k + 1) * nu * nx];
                propagate_covariance(
                    &c.model.dynamics,
                    &x[v.x..v.x + nx],
                    &x[v.u..v.u + nu],
                    &p[po.dbar..po.dbar + nd],
                    gain,
                    &sigma,
                    &p[po.lambda..po.lambda + packed_len(nd)],
                    &mut next,
                );
                let s1 = l.variables[k + 1].sigma;
                x[s1..s1 + l.ns].copy_from_slice(&next);
                sigma.copy_from_slice(&next);
            }
        }
        let mut p = Buf::new();
        let mut rows: Buf<f64> = SmallVec::new();
        for k in 0..=l.horizon {
            c.stage_params(k, &mut p);
            let z: Buf<f64> = c.blocks[k].iter().map(|&i| x[i]).collect();
            rows.clear();
            rows.resize(l.nh, 0.0);
            c.obstacle_rows(k, &z, &p, &mut rows);
            let zeta = l.variables[k].zeta;
            for j in 0..l.nh {
                x[zeta + j] = rows[j].max(0.0);
            }
        }
    }

    /// The states `x_0..x_N` and inputs `u_0..u_{N-1}` of a primal vector, row by row.
    pub fn trajectory(&self, x: &[f64], states: &mut Vec<f64>, inputs: &mut Vec<f64>) {
        let l = &self.core.layout;
        states.clear();
        inputs.clear();
        for k in 0..=l.horizon {
            states.extend_from_slice(l.state(x, k));
            if k < l.horizon {
                inputs.extend_from_slice(l.input(x, k));
            }
        }
    }

    /// The first input `u_0` of a primal vector.
    pub fn first_input<'a>(&self, x: &'a [f64]) -> &'a [f64] {
        self.core.layout.input(x, 0)
    }

    /// A warm start from the previous call's solution shifted by one stage (stage `k`
    /// takes stage `k + 1`'s values, the last stage is repeated; a multiplier copied from
    /// stage `src` to stage `k` is scaled by `gamma^(k - src)`, the ratio of the two
    /// stages' discount weights: `1 / gamma` for a shifted stage, 1 for the repeated one).
    pub fn shifted_warm_start(&self, previous: &Solution, out: &mut WarmStart) {
        self.shifted_warm_start_by(previous, 1, out);
    }

    /// [`RobustOcp::shifted_warm_start`] by `steps >= 1` stages (stage `k` takes stage
    /// `min(k + steps, N)`, multipliers scaled by `gamma^(k - src)`): the warm start after
    /// failed solves, from the last solution that succeeded.
    pub fn shifted_warm_start_by(&self, previous: &Solution, steps: usize, out: &mut WarmStart) {
        let l = &self.core.layout;
        let n = l.horizon;
        let steps = steps.max(1);
        let gamma = self.core.config.discount;
        // Stage k's multipliers carry the weight gamma^k: one copied from stage `src` is
        // rescaled by gamma^(k - src) (1 for the tail stages that repeat the last one).
        let rescale = |k: usize, src: usize| gamma.powi(k as i32 - src as i32);
        let inv_gamma = rescale(0, steps.min(n));
        out.x.resize(l.n, 0.0);
        out.z_l.resize(l.n, 0.0);
        out.z_u.resize(l.n, 0.0);
        out.lambda.resize(l.m, 0.0);
        for k in 0..=n {
            let src = (k + steps).min(n);
            let (dv, sv) = (&l.variables[k], &l.variables[src]);
            let mut copy = |d: usize, s: usize, len: usize, scale: f64| {
                for i in 0..len {
                    out.x[d + i] = previous.x[s + i];
                    out.z_l[d + i] = previous.z_l[s + i] * scale;
                    out.z_u[d + i] = previous.z_u[s + i] * scale;
                }
            };
            let scale = rescale(k, src);
            copy(dv.x, sv.x, l.nx, scale);
            if dv.has_u {
                let (su, src_u) = if sv.has_u {
                    (sv.u, src)
                } else {
                    (l.variables[n - 1].u, n - 1)
                };
                copy(dv.u, su, l.nu, rescale(k, src_u));
            }
            if dv.has_sigma && sv.has_sigma {
                copy(dv.sigma, sv.sigma, l.ns, scale);
            }
            copy(dv.zeta, sv.zeta, l.nh, scale);
            let (dr, sr) = (&l.rows[k], &l.rows[src]);
            for j in 0..l.nh {
                out.lambda[dr.obstacles + j] = previous.lambda[sr.obstacles + j] * scale;
            }
            if k < n {
                let (s, src_row) = if src < n {
                    (sr, src)
                } else {
                    (&l.rows[n - 1], n - 1)
                };
                let scale = rescale(k, src_row);
                for i in 0..l.nx + l.ns {
                    out.lambda[dr.dynamics + i] = previous.lambda[s.dynamics + i] * scale;
                }
            }
        }
        // x_0 = s: its multiplier is the old costate of x_steps, i.e. the old dynamics
        // rows of stage steps - 1.
        let (r0, rs) = (&l.rows[0], &l.rows[(steps - 1).min(n - 1)]);
        for i in 0..l.nx {
            out.lambda[r0.initial + i] = previous.lambda[rs.dynamics + i] * inv_gamma;
        }
        // The fixed first input of Q(s, a) keeps the action.
        if let Some(a) = &self.core.action {
            let u0 = l.variables[0].u;
            out.x[u0..u0 + l.nu].copy_from_slice(a);
        }
    }
}
