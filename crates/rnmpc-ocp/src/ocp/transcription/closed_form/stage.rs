//! The stage's closed forms themselves (module docs of the parent): the rows' Jacobian in
//! `y` and their Hessian, from the model's Jacobians and their derivatives along the
//! probed directions; the objective's gradient and Hessian; and the probe of the
//! directions the model's Jacobians depend on.

use super::*;

impl<F, L, T, H> Core<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// Length of `y = (x_k, u_k)` at stage `k`.
    pub(super) fn y_len(&self, k: usize) -> usize {
        let l = &self.layout;
        l.nx + if l.variables[k].has_u { l.nu } else { 0 }
    }

    /// The stage rows' Jacobian (row-major, `nz` columns) in closed form: the `(x, u)`
    /// columns and the `Sigma` columns.
    pub(in crate::ocp::transcription) fn rows_jacobian_y(
        &self,
        k: usize,
        z: &[f64],
        p: &[f64],
        jac: &mut [f64],
        work: &mut Work,
    ) {
        struct Kernel<'a, F, L, T, H> {
            core: &'a Core<F, L, T, H>,
            k: usize,
            z: &'a [f64],
            p: &'a [f64],
            jac: &'a mut [f64],
            work: &'a mut Work,
        }
        impl<F, L, T, H> DimsKernel for Kernel<'_, F, L, T, H>
        where
            F: Dynamics,
            L: StageCost,
            T: TerminalCost,
            H: InequalityConstraints,
        {
            type Output = ();
            fn run<D: Dims>(self, d: D) {
                let Self {
                    core,
                    k,
                    z,
                    p,
                    jac,
                    work,
                } = self;
                let nz = z.len();
                core.obstacle_derivatives(d, k, z, p, Order::First, &[], jac, work);
                if k < core.layout.horizon {
                    let nh = core.layout.nh;
                    let rows = &mut jac[nh * nz..];
                    core.model_derivatives(d, k, z, p, Order::First, &[], rows, work);
                }
            }
        }
        self.model.dynamics.with_dims(Kernel {
            core: self,
            k,
            z,
            p,
            jac,
            work,
        });
    }

    /// Adds the Hessian of `w' rows` (obstacle, dynamics and covariance rows of stage
    /// `k`, multipliers `weights` in the rows' order) to `hess` (`nz x nz`, full,
    /// row-major).
    pub(in crate::ocp::transcription) fn rows_hessian(
        &self,
        k: usize,
        z: &[f64],
        p: &[f64],
        weights: &[f64],
        hess: &mut [f64],
        work: &mut Work,
    ) {
        struct Kernel<'a, F, L, T, H> {
            core: &'a Core<F, L, T, H>,
            k: usize,
            z: &'a [f64],
            p: &'a [f64],
            weights: &'a [f64],
            hess: &'a mut [f64],
            work: &'a mut Work,
        }
        impl<F, L, T, H> DimsKernel for Kernel<'_, F, L, T, H>
        where
            F: Dynamics,
            L: StageCost,
            T: TerminalCost,
            H: InequalityConstraints,
        {
            type Output = ();
            fn run<D: Dims>(self, d: D) {
                let Self {
                    core,
                    k,
                    z,
                    p,
                    weights,
                    hess,
                    work,
                } = self;
                let nh = core.layout.nh;
                if weights[..nh].iter().any(|w| *w != 0.0) {
                    let w = &weights[..nh];
                    core.obstacle_derivatives(d, k, z, p, Order::Second, w, hess, work);
                }
                if k < core.layout.horizon {
                    let w = &weights[nh..];
                    core.model_derivatives(d, k, z, p, Order::Second, w, hess, work);
                }
            }
        }
        self.model.dynamics.with_dims(Kernel {
            core: self,
            k,
            z,
            p,
            weights,
            hess,
            work,
        });
    }

    /// The obstacle rows: their `(x, u)` Jacobian columns written into `out` (rows
    /// `0..nh` of a row-major `nz`-column matrix, `Order::First`), or their
    /// `w'`-weighted Hessian added to `out` (`nz x nz`, `Order::Second`).
    #[allow(clippy::too_many_arguments)] // the stage, the order and its output
    pub(super) fn obstacle_derivatives<D: Dims>(
        &self,
        dims: D,
        k: usize,
        z: &[f64],
        p: &[f64],
        order: Order,
        weights: &[f64],
        out: &mut [f64],
        work: &mut Work,
    ) {
        let l = &self.layout;
        let (nx, nu, nh) = (dims.nx(), dims.nu(), l.nh);
        let n = l.horizon;
        let nz = z.len();
        let ny = nx + if l.variables[k].has_u { nu } else { 0 };
        let y = &z[..ny];
        let g = ConstraintOutputs { core: self, k };
        let len = g.len();
        let dirs = &self.patterns[k].constraint_dirs;
        let s = dirs.len();
        let slot = 2 * k;
        work.derivatives(&g, y, dirs, slot, order);
        let (hx_at, hu_at) = (nh, nh + nh * nx);
        let second = order == Order::Second;
        // h's own derivatives
        for j in 0..nh {
            if second {
                let w = weights[j];
                if w == 0.0 {
                    continue;
                }
                for ia in 0..s {
                    for ic in ia..s {
                        let v = w * work.cache[slot].d2[packed_index(s, ia, ic) * len + j];
                        add_sym(out, nz, dirs[ia], dirs[ic], v);
                    }
                }
            } else {
                out[j * nz..j * nz + nx]
                    .copy_from_slice(&work.cache[slot].out[hx_at + j * nx..][..nx]);
                if ny > nx {
                    out[j * nz + nx..j * nz + ny]
                        .copy_from_slice(&work.cache[slot].out[hu_at + j * nu..][..nu]);
                }
            }
        }
        if !(l.robust() && k >= 1) {
            return;
        }
        // b_j = dh_j/dx' - K' dh_j/du' of an output vector (K_N = 0)
        let gain = if k < n {
            &self.gains[k * nu * nx..(k + 1) * nu * nx]
        } else {
            &[][..]
        };
        let b_of = |src: &[f64], dst: &mut [f64]| {
            feedback_gradients(dims, nh, k < n, gain, &src[hx_at..], &src[hu_at..], dst);
        };
        b_of(&work.cache[slot].out, &mut work.bv);
        for ia in 0..s {
            let (d1, bva) = (
                &work.cache[slot].d1[ia * len..(ia + 1) * len],
                &mut work.bva,
            );
            b_of(d1, &mut bva[ia * nh * nx..(ia + 1) * nh * nx]);
        }
        if second {
            for pij in 0..packed_len(s) {
                let (d2, bvac) = (
                    &work.cache[slot].d2[pij * len..(pij + 1) * len],
                    &mut work.bvac,
                );
                b_of(d2, &mut bvac[pij * nh * nx..(pij + 1) * nh * nx]);
            }
        }
        unpack(nx, &z[ny..], &mut work.sig);
        let sig = &work.sig;
        let eps = self.config.sqrt_eps;
        let sigma_k = p[StageParameters::new(nx, l.nd).sigma];
        let margin = match self.config.margin {
            crate::ocp::Margin::Paper => (2.0 * sigma_k).sqrt(),
            crate::ocp::Margin::Radius => sigma_k,
        };
        for j in 0..nh {
            let w = if second { weights[j] } else { 1.0 };
            if w == 0.0 {
                continue;
            }
            let b = &work.bv[j * nx..(j + 1) * nx];
            let sb = &mut work.sbv[j * nx..(j + 1) * nx];
            matmul(nx, nx, 1, sig, b, sb);
            let q = dot(b, sb);
            let (r1, r2) = guarded_root_derivatives(q, eps);
            // q_a = 2 b_a' S b
            for ia in 0..s {
                let ba = &work.bva[(ia * nh + j) * nx..][..nx];
                work.qv[j * s + ia] = 2.0 * dot(ba, sb);
            }
            let qa = &work.qv[j * s..(j + 1) * s];
            if !second {
                for ia in 0..s {
                    out[j * nz + dirs[ia]] += margin * r1 * qa[ia];
                }
                // Sigma columns m r'(q) b_a b_c (x2 off the diagonal), with q summed as
                // in Core::tightening (the rounding the closed loop was tuned with)
                let mut q_t = 0.0;
                for a in 0..nx {
                    for c in 0..nx {
                        q_t += b[a] * sig[a * nx + c] * b[c];
                    }
                }
                let dr = if q_t >= 0.0 {
                    0.5 / (q_t + eps).sqrt()
                } else {
                    eps.sqrt() * (q_t / (2.0 * eps)).exp() / (2.0 * eps)
                };
                for a in 0..nx {
                    for c in a..nx {
                        out[j * nz + ny + packed_index(nx, a, c)] =
                            margin * dr * mult(a, c) * b[a] * b[c];
                    }
                }
                continue;
            }
            let wm = w * margin;
            // y-y: q_ac = 2 (b' S b_ac + b_a' S b_c)
            for ic in 0..s {
                let bc = &work.bva[(ic * nh + j) * nx..][..nx];
                matmul(nx, nx, 1, sig, bc, &mut work.sba);
                for ia in 0..=ic {
                    let ba = &work.bva[(ia * nh + j) * nx..][..nx];
                    let bac = &work.bvac[(packed_index(s, ia, ic) * nh + j) * nx..][..nx];
                    let qac = 2.0 * (dot(sb, bac) + dot(ba, &work.sba));
                    let v = wm * (r2 * qa[ia] * qa[ic] + r1 * qac);
                    add_sym(out, nz, dirs[ia], dirs[ic], v);
                }
            }
            // y-Sigma and Sigma-Sigma
            for pp in 0..nx {
                for rr in pp..nx {
                    let col = ny + packed_index(nx, pp, rr);
                    let qs = mult(pp, rr) * b[pp] * b[rr];
                    for ia in 0..s {
                        let ba = &work.bva[(ia * nh + j) * nx..][..nx];
                        let qas = mult(pp, rr) * (ba[pp] * b[rr] + b[pp] * ba[rr]);
                        let v = wm * (r2 * qa[ia] * qs + r1 * qas);
                        add_sym(out, nz, dirs[ia], col, v);
                    }
                    let c = wm * r2 * qs;
                    for p2 in 0..nx {
                        for r3 in p2..nx {
                            let col2 = ny + packed_index(nx, p2, r3);
                            out[col * nz + col2] += c * mult(p2, r3) * b[p2] * b[r3];
                        }
                    }
                }
            }
        }
    }

    /// The dynamics and covariance rows (`-f`, `-c`), `k < N`: their `(x, u)` Jacobian
    /// columns written into `out` (rows `0..nx + ns` of a row-major `nz`-column matrix,
    /// `Order::First`), or their `w'`-weighted Hessian added to `out` (`nz x nz`,
    /// `Order::Second`).
    #[allow(clippy::too_many_arguments)] // the stage, the order and its output
    pub(super) fn model_derivatives<D: Dims>(
        &self,
        dims: D,
        k: usize,
        z: &[f64],
        p: &[f64],
        order: Order,
        weights: &[f64],
        out: &mut [f64],
        work: &mut Work,
    ) {
        let l = &self.layout;
        let (nx, nu, nd) = (dims.nx(), dims.nu(), dims.nd());
        let nz = z.len();
        let ny = nx + nu;
        let y = &z[..ny];
        let po = StageParameters::new(nx, nd);
        let g = DynamicsOutputs {
            core: self,
            d: &p[po.dbar..po.dbar + nd],
        };
        let len = g.len();
        let dirs = &self.patterns[k].dynamics_dirs;
        let s = dirs.len();
        let second = order == Order::Second;
        let slot = 2 * k + 1;
        work.derivatives(&g, y, dirs, slot, order);
        let (jx_at, ju_at, jd_at) = (nx, nx + nx * nx, nx + nx * nx + nx * nu);
        if second && !l.robust() {
            // dynamics rows: -w_f' f_ac
            let wf = &weights[..nx];
            for ia in 0..s {
                for ic in ia..s {
                    let src = &work.cache[slot].d2[packed_index(s, ia, ic) * len..][..nx];
                    add_sym(out, nz, dirs[ia], dirs[ic], -dot(wf, src));
                }
            }
        } else if !second {
            // dynamics rows: -(df/dx, df/du)
            for i in 0..nx {
                for c in 0..nx {
                    out[i * nz + c] = -work.cache[slot].out[jx_at + i * nx + c];
                }
                for c in 0..nu {
                    out[i * nz + nx + c] = -work.cache[slot].out[ju_at + i * nu + c];
                }
            }
        }
        if !l.robust() {
            return;
        }
        // closed-loop A = df/dx - df/du K and B = df/dd of an output vector
        let gain = &self.gains[k * nu * nx..(k + 1) * nu * nx];
        let ab_of = |src: &[f64], a: &mut [f64], b: &mut [f64]| {
            closed_loop(dims, gain, &src[jx_at..], &src[ju_at..], a);
            b[..nx * nd].copy_from_slice(&src[jd_at..jd_at + nx * nd]);
        };
        ab_of(&work.cache[slot].out, &mut work.a, &mut work.b);
        for ia in 0..s {
            let src = &work.cache[slot].d1[ia * len..(ia + 1) * len];
            ab_of(
                src,
                &mut work.aa[ia * nx * nx..(ia + 1) * nx * nx],
                &mut work.ba[ia * nx * nd..(ia + 1) * nx * nd],
            );
        }
        // Sigma_k (zero at k = 0, where it is no variable) and Lambda, full
        let has_sigma = l.variables[k].has_sigma;
        if has_sigma {
            unpack(nx, &z[ny..], &mut work.sig);
        } else {
            work.sig.fill(0.0);
        }
        unpack(nd, &p[po.lambda..po.lambda + packed_len(nd)], &mut work.lam);
        // S A' and Lambda B'
        matmul_bt(nx, nx, nx, &work.sig, &work.a, &mut work.sat);
        matmul_bt(nd, nd, nx, &work.lam, &work.b, &mut work.lbt);
        if !second {
            if has_sigma {
                self.covariance_sigma_columns(dims, k, &work.cache[slot].out[..len], ny, nz, out);
            }
            // covariance rows: -(M + M')_pr, M = A_a S A' + B_a Lambda B'
            for row in 0..packed_len(nx) {
                out[(nx + row) * nz..(nx + row) * nz + ny].fill(0.0);
            }
            for (ia, &a) in dirs.iter().enumerate() {
                let m = &mut work.m1[..nx * nx];
                matmul(nx, nx, nx, &work.aa[ia * nx * nx..], &work.sat, m);
                matmul(
                    nx,
                    nd,
                    nx,
                    &work.ba[ia * nx * nd..],
                    &work.lbt,
                    &mut work.m2,
                );
                for (x, y) in m.iter_mut().zip(&work.m2) {
                    *x += y;
                }
                for pp in 0..nx {
                    for rr in pp..nx {
                        out[(nx + packed_index(nx, pp, rr)) * nz + a] =
                            -(m[pp * nx + rr] + m[rr * nx + pp]);
                    }
                }
            }
            return;
        }
        // N, T = S A' N, U = Lambda B' N, N A
        let wc = &weights[nx..];
        for i in 0..nx {
            for j in 0..nx {
                let w = wc[packed_index(nx, i, j)];
                work.nm[i * nx + j] = if i == j { w } else { 0.5 * w };
            }
        }
        matmul(nx, nx, nx, &work.sat, &work.nm, &mut work.t);
        matmul(nd, nx, nx, &work.lbt, &work.nm, &mut work.u);
        matmul(nx, nx, nx, &work.nm, &work.a, &mut work.na);
        for ia in 0..s {
            // P_a = N A_a S, Q_a = N B_a Lambda
            matmul(nx, nx, nx, &work.nm, &work.aa[ia * nx * nx..], &mut work.m1);
            matmul(
                nx,
                nx,
                nx,
                &work.m1,
                &work.sig,
                &mut work.pa[ia * nx * nx..],
            );
            matmul(nx, nx, nd, &work.nm, &work.ba[ia * nx * nd..], &mut work.m2);
            matmul(
                nx,
                nd,
                nd,
                &work.m2,
                &work.lam,
                &mut work.qa[ia * nx * nd..],
            );
            if !has_sigma {
                continue;
            }
            // mixed y-Sigma: -mult (A_a' N A + A' N A_a)_pr
            let aa = &work.aa[ia * nx * nx..(ia + 1) * nx * nx];
            for pp in 0..nx {
                for rr in pp..nx {
                    let mut gv = 0.0;
                    for i in 0..nx {
                        gv += aa[i * nx + pp] * work.na[i * nx + rr]
                            + work.na[i * nx + pp] * aa[i * nx + rr];
                    }
                    add_sym(
                        out,
                        nz,
                        dirs[ia],
                        ny + packed_index(nx, pp, rr),
                        -mult(pp, rr) * gv,
                    );
                }
            }
        }
        // y-y: -w_f' f_ac - 2 (tr(N A_ac S A') + tr(N A_a S A_c') + tr(N B_ac L B')
        // + tr(N B_a L B_c')). The terms in the second derivatives are linear in the raw
        // outputs [f | df/dx | df/du | df/dd]_ac: with A_ac = (df/dx)_ac - (df/du)_ac K,
        // tr(N A_ac S A') = <(df/dx)_ac, T'> - <(df/du)_ac, (K T)'>, T = S A' N, so one
        // weight vector W serves every pair.
        let wv = &mut work.wv[..len];
        for i in 0..nx {
            wv[i] = -weights[i];
            for j in 0..nx {
                wv[jx_at + i * nx + j] = -2.0 * work.t[j * nx + i];
            }
            for c in 0..nu {
                let mut kt = 0.0;
                for j in 0..nx {
                    kt += gain[c * nx + j] * work.t[j * nx + i];
                }
                wv[ju_at + i * nu + c] = 2.0 * kt;
            }
            for j in 0..nd {
                wv[jd_at + i * nd + j] = -2.0 * work.u[j * nx + i];
            }
        }
        for ia in 0..s {
            for ic in ia..s {
                let pij = packed_index(s, ia, ic);
                let second_part = dot(wv, &work.cache[slot].d2[pij * len..(pij + 1) * len]);
                let mut acc = 0.0;
                acc += dot(
                    &work.pa[ia * nx * nx..(ia + 1) * nx * nx],
                    &work.aa[ic * nx * nx..(ic + 1) * nx * nx],
                );
                acc += dot(
                    &work.qa[ia * nx * nd..(ia + 1) * nx * nd],
                    &work.ba[ic * nx * nd..(ic + 1) * nx * nd],
                );
                add_sym(out, nz, dirs[ia], dirs[ic], second_part - 2.0 * acc);
            }
        }
    }

    /// The `Sigma_k` columns (from `ny`) of the dynamics rows (zero) and of the covariance
    /// rows, `d(A Sigma A')_ij / dSigma_ab = -(A_ia A_jb + A_ib A_ja)` (`A_ia A_ja` on the
    /// diagonal), into `out` (rows `0..nx + ns`, `nz` columns); `src` holds
    /// `[f | df/dx | df/du | df/dd]`. `A` is summed as `df/dx - sum(df/du K)`, the
    /// rounding the closed loop was tuned with.
    fn covariance_sigma_columns<D: Dims>(
        &self,
        dims: D,
        k: usize,
        src: &[f64],
        ny: usize,
        nz: usize,
        out: &mut [f64],
    ) {
        let (nx, nu) = (dims.nx(), dims.nu());
        let ns = packed_len(nx);
        let (jx_at, ju_at) = (nx, nx + nx * nx);
        let gain = &self.gains[k * nu * nx..(k + 1) * nu * nx];
        // A = df/dx - df/du K, nx x nx: on the stack up to nx = 8
        let mut a: SmallVec<[f64; 64]> = SmallVec::from_elem(0.0, nx * nx);
        for i in 0..nx {
            for j in 0..nx {
                a[i * nx + j] = src[jx_at + i * nx + j]
                    - (0..nu)
                        .map(|l| src[ju_at + i * nu + l] * gain[l * nx + j])
                        .sum::<f64>();
            }
        }
        for i in 0..nx {
            out[i * nz + ny..i * nz + ny + ns].fill(0.0);
        }
        for r in 0..nx {
            for s2 in r..nx {
                let row = nx + packed_index(nx, r, s2);
                for ia in 0..nx {
                    for ib in ia..nx {
                        let dv = if ia == ib {
                            a[r * nx + ia] * a[s2 * nx + ia]
                        } else {
                            a[r * nx + ia] * a[s2 * nx + ib] + a[r * nx + ib] * a[s2 * nx + ia]
                        };
                        out[row * nz + ny + packed_index(nx, ia, ib)] = -dv;
                    }
                }
            }
        }
    }

    /// `gamma^k l(x_k, u_k)` (`gamma^N T(x_N)` at `k = N`) of `y`: the stage objective
    /// without `phi_k`, which is linear in `Sigma_k` and has no Hessian.
    fn stage_cost_of_y<S: Scalar>(&self, k: usize, y: &[S]) -> S {
        let l = &self.layout;
        let (nx, nu) = (l.nx, l.nu);
        let gk = self.discounts[k];
        let x_ref = &self.x_ref[k * nx..(k + 1) * nx];
        if k == l.horizon {
            return self.model.terminal_cost.terminal_cost(&y[..nx], x_ref) * gk;
        }
        let u_ref = &self.u_ref[k * nu..(k + 1) * nu];
        self.model
            .stage_cost
            .stage_cost(&y[..nx], &y[nx..nx + nu], x_ref, u_ref)
            * gk
    }

    /// Adds `obj_factor` times the Hessian of the stage objective to `hess` (`nz x nz`):
    /// one `HyperDual64` pass of `gamma^k l` per pair `(i, j)`, `i <= j`, of the `(x, u)`
    /// block in the probed pattern `mask` (`nz x nz`).
    pub(in crate::ocp::transcription) fn objective_hessian(
        &self,
        k: usize,
        z: &[f64],
        obj_factor: f64,
        mask: &[bool],
        hess: &mut [f64],
    ) {
        let nz = z.len();
        let ny = self.y_len(k);
        let mut yd: Small<HyperDual64> = z[..ny].iter().map(|&v| HyperDual64::from_re(v)).collect();
        for i in 0..ny {
            for j in i..ny {
                if !mask[i * nz + j] {
                    continue;
                }
                yd[i].eps1 = 1.0;
                yd[j].eps2 = 1.0;
                let v = obj_factor * self.stage_cost_of_y(k, &yd).eps1eps2;
                yd[i].eps1 = 0.0;
                yd[j].eps2 = 0.0;
                add_sym(hess, nz, i, j, v);
            }
        }
    }

    /// Gradient of the stage objective (without slacks) at `z` into `grad`: the `(x, u)`
    /// entries by one `Dual64` pass each of `gamma^k l(x_k, u_k)` alone (`phi_k` does not
    /// depend on `(x, u)`), the `Sigma` entries of `phi_k = Tr(H_k M Sigma_k)` in closed
    /// form, `gamma^k ((H M)_pr + (H M)_rp)` for `p < r` and `gamma^k (H M)_pp` (`phi` is
    /// linear in `Sigma`).
    pub(in crate::ocp::transcription) fn objective_gradient(
        &self,
        k: usize,
        z: &[f64],
        p: &[f64],
        grad: &mut [f64],
    ) {
        let l = &self.layout;
        let nx = l.nx;
        let ny = self.y_len(k);
        let mut yd: Small<Dual64> = z[..ny].iter().map(|&v| Dual64::from_re(v)).collect();
        for a in 0..ny {
            yd[a].eps = 1.0;
            grad[a] = self.stage_cost_of_y(k, &yd).eps;
            yd[a].eps = 0.0;
        }
        if !l.variables[k].has_sigma {
            return;
        }
        if k >= l.horizon {
            grad[ny..].fill(0.0);
            return;
        }
        let po = StageParameters::new(nx, l.nd);
        let h = &self.cost_hessians[k * nx * nx..(k + 1) * nx * nx];
        let hm = |i: usize, j: usize| {
            let mut acc = 0.0;
            for c in 0..nx {
                acc += p[po.m + c * nx + j] * h[i * nx + c];
            }
            acc
        };
        let gk = self.discounts[k];
        for pp in 0..nx {
            for rr in pp..nx {
                let v = if pp == rr {
                    hm(pp, pp)
                } else {
                    hm(pp, rr) + hm(rr, pp)
                };
                grad[ny + packed_index(nx, pp, rr)] = v * gk;
            }
        }
    }

    /// Marks the directions of `y` (positions in `z[..y_len]`) along which the model's
    /// Jacobians (`dynamics`, `k < N`) and the constraints' Jacobians (`constraints`)
    /// change at `z`: exact zeros at random points are structural, as in the sparsity
    /// probe. (The unicycle's `f` moves along `px, py` too, but linearly: its Jacobians
    /// do not, so those directions need no AD pass.)
    pub(in crate::ocp::transcription) fn probe_directions(
        &self,
        k: usize,
        z: &[f64],
        p: &[f64],
        dynamics: &mut [bool],
        constraints: &mut [bool],
        work: &mut Work,
    ) {
        let ny = self.y_len(k);
        let y = &z[..ny];
        let all: Buf<usize> = (0..ny).collect();
        let g = ConstraintOutputs { core: self, k };
        let len = g.len();
        work.first_order(&g, y, &all);
        // the Jacobians' entries only: a direction along which only the value moves
        // (h linear in it) has no second derivative, and the value's first derivatives
        // are the Jacobians themselves
        let nh = self.layout.nh;
        for a in 0..ny {
            constraints[a] |= work.d1[a * len + nh..(a + 1) * len]
                .iter()
                .any(|v| *v != 0.0);
        }
        if k < self.layout.horizon {
            let po = StageParameters::new(self.layout.nx, self.layout.nd);
            let g = DynamicsOutputs {
                core: self,
                d: &p[po.dbar..po.dbar + self.layout.nd],
            };
            let len = g.len();
            work.first_order(&g, y, &all);
            let nx = self.layout.nx;
            for a in 0..ny {
                dynamics[a] |= work.d1[a * len + nx..(a + 1) * len]
                    .iter()
                    .any(|v| *v != 0.0);
            }
        }
    }
}
