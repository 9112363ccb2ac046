//! The NLP's sparsity: each stage's structural non-zeros found by probing the stage
//! functions' derivatives at random points (exact zeros of the closed forms stay out), and
//! the Jacobian and Hessian patterns of the whole NLP built from them once per OCP.

use super::*;

impl<F, L, T, H> RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// Finds the structural non-zeros of every stage's row Jacobian and Lagrangian Hessian
    /// blocks by evaluating them (AD, exact) at three random points with random data,
    /// multipliers and parameters: an entry that is exactly zero at all three is
    /// structurally zero (an accidental exact zero at three random points has probability
    /// zero). The patterns cut the KKT matrix and the number of Hessian passes.
    ///
    /// With `reuse_interior`, stages `2..N-1` take stage 1's patterns: the model's
    /// functions do not depend on the stage index, only their data do (the reference,
    /// `K_k`, `gamma^k`, `dbar_k`, `sigma_k`), and the probe draws those at random, so
    /// the interior stages have one structure (a unit test compares both ways). It
    /// saves about four fifths of the probe, most of an OCP's construction.
    pub(super) fn probe_sparsity(&mut self, reuse_interior: bool) {
        let mut rng = SplitMix(0x5eed_0123_4567_89ab);
        let c = &mut self.core;
        let saved = (
            c.state.clone(),
            c.x_ref.clone(),
            c.u_ref.clone(),
            c.gains.clone(),
            c.cost_hessians.clone(),
            c.theta.clone(),
        );
        for v in c
            .state
            .iter_mut()
            .chain(c.x_ref.iter_mut())
            .chain(c.u_ref.iter_mut())
            .chain(c.gains.iter_mut())
            .chain(c.cost_hessians.iter_mut())
            .chain(c.theta.iter_mut())
        {
            *v = rng.next();
        }
        let tl = c.layout.theta;
        for k in 1..=tl.horizon {
            c.theta[tl.sigma(k)] = 1.5 + 0.5 * rng.next();
        }
        let c = &self.core;
        let mut patterns: Vec<StagePattern> = Vec::with_capacity(c.layout.horizon + 1);
        let mut dir_rng = SplitMix(0x0d15_ea5e_0bad_f00d);
        let l = &c.layout;
        let mut work = Work::new(l.nx, l.nu, l.nd, l.nh, l.horizon + 1);
        let mut p = Buf::new();
        for k in 0..=c.layout.horizon {
            if reuse_interior && k >= 2 && k < c.layout.horizon {
                let interior = patterns[1].clone();
                patterns.push(interior);
                continue;
            }
            let nz = c.block_len(k);
            let m = c.rows_len(k);
            let nh = c.layout.nh;
            let mut jac_mask = vec![false; m * nz];
            let mut model_mask = vec![false; nz * nz];
            let mut obstacle_mask = vec![false; nz * nz];
            c.stage_params(k, &mut p);
            let (mut g, mut h, mut rows, mut jac) = (
                vec![0.0; nz],
                vec![0.0; nz * nz],
                vec![0.0; m],
                vec![0.0; m * nz],
            );
            for _trial in 0..3 {
                let z = c.probe_point(k, &mut rng);
                let w: Vec<f64> = (0..m).map(|_| rng.next()).collect();
                let rows_f = StageEval {
                    core: c,
                    k,
                    params: &p,
                    with_params: false,
                    kind: Kind::Rows,
                };
                jacobian(&rows_f, z.as_slice(), &mut rows, &mut jac);
                mark(&mut jac_mask, &jac);
                let model = StageEval {
                    kind: Kind::LagrangianModel {
                        obj_factor: 1.0,
                        weights: &w[nh..],
                    },
                    ..rows_f
                };
                hessian(&model, z.as_slice(), &mut g, &mut h);
                mark(&mut model_mask, &h);
                let obstacles = StageEval {
                    kind: Kind::LagrangianObstacles { weights: &w[..nh] },
                    ..rows_f
                };
                hessian(&obstacles, z.as_slice(), &mut g, &mut h);
                mark(&mut obstacle_mask, &h);
            }
            // In (z_k, p_k): the whole Lagrangian's Hessian and the rows' columns.
            let np = p.len();
            let dim = nz + np;
            let mut param_hessian_mask = vec![false; dim * dim];
            let mut param_columns = vec![false; dim];
            let (mut gp, mut hp, mut jp) =
                (vec![0.0; dim], vec![0.0; dim * dim], vec![0.0; m * dim]);
            for _trial in 0..3 {
                let mut zp = c.probe_point(k, &mut rng);
                let pr: Vec<f64> = (0..np).map(|_| 1.5 + 0.5 * rng.next()).collect();
                zp.extend_from_slice(&pr);
                let w: Vec<f64> = (0..m).map(|_| rng.next()).collect();
                let lag = StageEval {
                    core: c,
                    k,
                    params: &pr,
                    with_params: true,
                    kind: Kind::Lagrangian {
                        obj_factor: 1.0,
                        weights: &w,
                    },
                };
                hessian(&lag, zp.as_slice(), &mut gp, &mut hp);
                mark(&mut param_hessian_mask, &hp);
                let rows_f = StageEval {
                    kind: Kind::Rows,
                    ..lag
                };
                jacobian(&rows_f, zp.as_slice(), &mut rows, &mut jp);
                for r in 0..m {
                    for a in 0..dim {
                        param_columns[a] |= jp[r * dim + a] != 0.0;
                    }
                }
            }
            let row_cols = (0..m)
                .map(|r| (0..nz).filter(|&a| jac_mask[r * nz + a]).collect())
                .collect();
            let hess_pairs = (0..nz)
                .flat_map(|a| (0..=a).map(move |b| (a, b)))
                .filter(|&(a, b)| model_mask[a * nz + b] || obstacle_mask[a * nz + b])
                .collect();
            // The closed-form derivatives' directions and the objective's Hessian, at
            // three more points (own draws: the masks above keep theirs).
            let ny = nz
                - if c.layout.variables[k].has_sigma {
                    c.layout.ns
                } else {
                    0
                };
            let (mut dyn_mask, mut con_mask) = (vec![false; ny], vec![false; ny]);
            let mut cost_mask = vec![false; nz * nz];
            for _trial in 0..3 {
                let z = c.probe_point(k, &mut dir_rng);
                c.probe_directions(k, &z, &p, &mut dyn_mask, &mut con_mask, &mut work);
                let objective = StageEval {
                    core: c,
                    k,
                    params: &p,
                    with_params: false,
                    kind: Kind::Objective,
                };
                hessian(&objective, z.as_slice(), &mut g, &mut h);
                mark(&mut cost_mask, &h);
            }
            let dirs = |mask: &[bool]| (0..ny).filter(|&a| mask[a]).collect::<Vec<_>>();
            patterns.push(StagePattern {
                cost_mask,
                dynamics_dirs: dirs(&dyn_mask),
                constraint_dirs: dirs(&con_mask),
                row_cols,
                model_mask,
                obstacle_mask,
                hess_pairs,
                param_hessian_mask,
                param_columns,
            });
        }
        let c = &mut self.core;
        c.patterns = patterns;
        (c.state, c.x_ref, c.u_ref, c.gains, c.cost_hessians, c.theta) = saved;
    }

    pub(super) fn build_structures(&mut self) {
        let c = &self.core;
        let l = &c.layout;
        let (nx, nh, ns) = (l.nx, l.nh, l.ns);
        let n = l.horizon;
        let (mut jr, mut jc, mut hr, mut hc) = (vec![], vec![], vec![], vec![]);
        for k in 0..=n {
            let v = &l.variables[k];
            let r = &l.rows[k];
            let block = &c.blocks[k];
            let pat = &c.patterns[k];
            if k == 0 {
                for i in 0..nx {
                    jr.push(r.initial + i);
                    jc.push(v.x + i);
                }
            }
            for j in 0..nh {
                for &a in &pat.row_cols[j] {
                    jr.push(r.obstacles + j);
                    jc.push(block[a]);
                }
                jr.push(r.obstacles + j);
                jc.push(v.zeta + j);
            }
            if k < n {
                let next = &l.variables[k + 1];
                for i in 0..nx + ns {
                    let row = r.dynamics + i;
                    jr.push(row);
                    jc.push(if i < nx {
                        next.x + i
                    } else {
                        next.sigma + i - nx
                    });
                    for &a in &pat.row_cols[nh + i] {
                        jr.push(row);
                        jc.push(block[a]);
                    }
                }
            }
            for &(a, b) in &pat.hess_pairs {
                hr.push(block[a]);
                hc.push(block[b]);
            }
        }
        self.jac_rows = jr;
        self.jac_cols = jc;
        self.hess_rows = hr;
        self.hess_cols = hc;
    }
}
