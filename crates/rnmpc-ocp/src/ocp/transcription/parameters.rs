//! The derivatives of the Lagrangian and of the rows in `theta`, in closed form, for
//! sensitivity analysis: `L_theta`, `L_theta,theta`, `L_z,theta` and `g_theta`
//! ([`RobustOcp::parameter_derivatives_into`]). The AD of the whole stage function
//! ([`RobustOcp::stage_parameter_derivatives`]) stays the reference; the tests compare
//! the two to rounding.
//!
//! Stage `k` has the block `z = (y, S)`, `y = (x_k, u_k)`, `S = Sigma_k` (packed), and the
//! parameters `p = (d, Lambda, sigma, M)` (`d = dbar_k`). Each enters one part of the
//! stage Lagrangian (multipliers `mu` of the obstacle rows, `nu` of `-f`, `w` of `-c`,
//! `N` the symmetric matrix of `w` with `N_pr = w_pr / 2` off the diagonal so that
//! `w' c = tr(N c)`; `mult(p, r)` is 1 on the diagonal and 2 off it):
//!
//! **`M`**, only through `phi_k = gamma^k tr(H_k M S)` (`1 <= k < N`), bilinear:
//!
//! ```text
//! dL/dM_lj = gamma^k sum_i H_il S_ji,     d2L/dM_lj dS_ji = gamma^k H_il,  no other pair.
//! ```
//!
//! **`sigma`**, only through the tightened rows `h_j + m(sigma) r(q_j)`, `q_j = b_j' S b_j`
//! (`k >= 1`):
//!
//! ```text
//! dg_j/dsigma = m' r(q_j),  dL/dsigma = m' sum_j mu_j r(q_j),  d2L/dsigma2 = m'' sum_j mu_j r(q_j),
//! d2L/dsigma dz = m' sum_j mu_j r'(q_j) dq_j/dz,   dq_j/dS_pr = mult b_p b_r,
//! ```
//!
//! with `dq_j/dy` by one `Dual64` pass of the tightening per direction of `y` that the
//! constraints' Jacobians depend on.
//!
//! **`d` and `Lambda`**, through `-f(y, d)` and `-c = -(A S A' + B Lambda B')`,
//! `A = df/dx - df/du K`, `B = df/dd`. With subscripts for derivatives along `y` and `d`
//! (by one [`CrossJet`] pass of the model's Jacobians if it has them, else by
//! `HyperDual64` passes, one per pair `(a, e)`, `e` a direction of `d`, `a` one of `y`
//! the Jacobians depend on or of `d`; the same numbers):
//!
//! ```text
//! dg/dd_e         = -(B_.e ; A_e S A' + A S A_e' + B_e Lambda B' + B Lambda B_e'),
//! dg/dLambda_bc   = -(0 ; B E_bc B'),          E_bc = e_b e_c' + e_c e_b' (e_b e_b' if b = c),
//! dL/dd_e         = -nu' B_.e - 2 tr(N A_e S A') - 2 tr(N B_e Lambda B'),
//! dL/dLambda_bc   = -mult(b, c) (B' N B)_bc,
//! d2L/dd_e da     = -nu' f_ae - 2 [tr(N A_ae S A') + tr(N A_a S A_e')
//!                                 + tr(N B_ae Lambda B') + tr(N B_a Lambda B_e')],
//! d2L/dd_e dS_pr  = -mult(p, r) (A_e' N A + A' N A_e)_pr,
//! d2L/dLambda_bc da = -mult(b, c) (B_a' N B + B' N B_a)_bc      (a along y or d),
//! ```
//!
//! and no `Lambda`-`Lambda` or `Lambda`-`S` pair (the rows are linear in both).

use num_dual::{Dual64, DualNum, HyperDual64};
use rnmpc_model::covariance::{packed_index, packed_len, unpack_symmetric as unpack};
use rnmpc_model::jet::CrossJet;
use rnmpc_model::{Dynamics, InequalityConstraints, Scalar, StageCost, TerminalCost};
use smallvec::SmallVec;

use super::closed_form::{Dims, DimsKernel, closed_loop, dot, matmul, mult, split_model_outputs};
use super::{Buf, Core, RobustOcp, guarded_sqrt};
use crate::ocp::config::Margin;
use crate::ocp::layout::StageParameters;

/// Stack buffers sized for the robot, so that a call does not allocate (larger models
/// spill to the heap): small vectors and matrices, the model's outputs (27 numbers) and
/// their derivatives along up to 8 AD directions (216) and 21 pairs (567), and the stage
/// accumulators (`19 x 19`).
type Small<T> = SmallVec<[T; 16]>;
type Stack<T> = SmallVec<[T; 32]>;
type Mid<T> = SmallVec<[T; 256]>;
type Big<T> = SmallVec<[T; 640]>;

/// Where [`RobustOcp::parameter_derivatives_into`] writes, in `theta` coordinates.
#[derive(Debug)]
pub struct ThetaDerivativesMut<'a> {
    /// `dL/dtheta` (length `p`), overwritten.
    pub gradient: &'a mut [f64],
    /// `d2L/dtheta2`, row-major `p x p`, overwritten (second order only; may be empty
    /// otherwise).
    pub hessian: &'a mut [f64],
    /// `d2L/(dx dtheta)` as `(variable, parameter, value)`, cleared then appended (second
    /// order only).
    pub mixed: &'a mut Vec<(usize, usize, f64)>,
    /// `dg/dtheta` as `(row, parameter, value)`, cleared then appended (second order
    /// only).
    pub constraints: &'a mut Vec<(usize, usize, f64)>,
}

/// `(X' Z + Z' X)_bc` for `nx x q` `X`, `Z` (with `Z = N Y`: `(X' N Y + Y' N X)_bc`).
#[inline(always)]
fn sym_xz(nx: usize, q: usize, x: &[f64], z: &[f64], b: usize, c: usize) -> f64 {
    let mut acc = 0.0;
    for i in 0..nx {
        acc += x[i * q + b] * z[i * q + c] + z[i * q + b] * x[i * q + c];
    }
    acc
}

impl<F, L, T, H> Core<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// `[f | df/dx | df/du | df/dd]` at `w = (x, u, d)`.
    fn model_outputs<S: Scalar>(&self, w: &[S], out: &mut [S]) {
        let (nx, nu, nd) = (self.layout.nx, self.layout.nu, self.layout.nd);
        let (xn, jx, ju, jd) = split_model_outputs(out, nx, nu);
        let (x, rest) = w.split_at(nx);
        let (u, d) = rest.split_at(nu);
        self.model
            .dynamics
            .jacobians(x, u, &d[..nd], xn, jx, ju, jd);
    }

    /// The margin `m(sigma)` and its first two derivatives.
    fn margin_derivatives(&self, sigma: f64) -> (f64, f64, f64) {
        let s = HyperDual64::new(sigma, 1.0, 1.0, 0.0);
        let m = match self.config.margin {
            Margin::Paper => (s * 2.0).sqrt(),
            Margin::Radius => s,
        };
        (m.re, m.eps1, m.eps1eps2)
    }

    /// Adds stage `k`'s derivatives in its parameters `p` to the `p`-local accumulators:
    /// `grad` (`np`), and with `second`: `hess` (`np x np`), `mixed` (`nz x np`) and
    /// `rows` (`(nh + nx + ns) x np`: obstacle, dynamics, covariance rows).
    #[allow(clippy::too_many_arguments)] // the stage and its four accumulators
    fn stage_parameter_blocks<D: Dims>(
        &self,
        dims: D,
        k: usize,
        x: &[f64],
        lambda: &[f64],
        second: bool,
        grad: &mut [f64],
        hess: &mut [f64],
        mixed: &mut [f64],
        rows: &mut [f64],
    ) {
        let l = &self.layout;
        let (nx, nu, nd, ns) = (dims.nx(), dims.nu(), dims.nd(), l.ns);
        let n = l.horizon;
        let po = StageParameters::new(nx, nd);
        let np = po.len;
        let v = &l.variables[k];
        let block = &self.blocks[k];
        let z: Small<f64> = block.iter().map(|&i| x[i]).collect();
        let ny = nx + if v.has_u { nu } else { 0 };
        let mut p = Buf::new();
        self.stage_params(k, &mut p);
        let mut sig = [0.0f64; 64];
        let sig = &mut sig[..nx * nx];
        if v.has_sigma {
            unpack(nx, &z[ny..ny + ns], sig);
        }
        // M, through phi_k = gamma^k tr(H M S).
        if v.has_sigma && k < n {
            let gk = self.discounts[k];
            let hk = &self.cost_hessians[k * nx * nx..(k + 1) * nx * nx];
            for li in 0..nx {
                for j in 0..nx {
                    let a = po.m + li * nx + j;
                    let mut acc = 0.0;
                    for i in 0..nx {
                        acc += hk[i * nx + li] * sig[j * nx + i];
                        if second {
                            let q = ny + packed_index(nx, j, i);
                            mixed[q * np + a] += gk * hk[i * nx + li];
                        }
                    }
                    grad[a] += gk * acc;
                }
            }
        }
        // sigma, through the tightened rows.
        if l.robust() && k >= 1 {
            self.sigma_blocks(dims, k, &z, &p, ny, lambda, second, grad, hess, mixed, rows);
        }
        if k < n {
            let blocks = (grad, hess, mixed, rows);
            self.model_parameter_blocks(dims, k, &z, &p, sig, lambda, second, blocks);
        }
    }

    /// The `sigma` entries (module docs).
    #[allow(clippy::too_many_arguments)] // the stage and its four accumulators
    fn sigma_blocks<D: Dims>(
        &self,
        dims: D,
        k: usize,
        z: &[f64],
        p: &[f64],
        ny: usize,
        lambda: &[f64],
        second: bool,
        grad: &mut [f64],
        hess: &mut [f64],
        mixed: &mut [f64],
        rows: &mut [f64],
    ) {
        let l = &self.layout;
        let (nx, nd, nh) = (dims.nx(), dims.nd(), l.nh);
        let po = StageParameters::new(nx, nd);
        let np = po.len;
        let a_s = po.sigma;
        let v = &l.variables[k];
        let mu = &lambda[l.rows[k].obstacles..l.rows[k].obstacles + nh];
        let eps = self.config.sqrt_eps;
        let (_, m1, m2) = self.margin_derivatives(p[a_s]);
        // b_j and q_j at z (the u_ref_{N-1} held at k = N is the split's business).
        let (mut ub, mut sb) = (Buf::new(), Buf::new());
        let (xs, us, ss) = self.split(k, z, &mut ub, &mut sb);
        let mut hv: Small<f64> = SmallVec::from_elem(0.0, nh);
        let mut bv: Stack<f64> = SmallVec::from_elem(0.0, nh * nx);
        let mut qv: Small<f64> = SmallVec::from_elem(0.0, nh);
        self.tightening(k, xs, us, ss, p, &mut hv, &mut bv, &mut qv);
        let mut rq: Small<(f64, f64)> = SmallVec::new();
        for j in 0..nh {
            let root = guarded_sqrt(Dual64::new(qv[j], 1.0), eps);
            rq.push((root.re, root.eps));
        }
        for j in 0..nh {
            let (rj, _) = rq[j];
            grad[a_s] += mu[j] * m1 * rj;
            if second {
                hess[a_s * np + a_s] += mu[j] * m2 * rj;
                rows[j * np + a_s] = m1 * rj;
            }
        }
        if !second {
            return;
        }
        // Sigma entries: dq_j/dS_pr = mult b_p b_r.
        if v.has_sigma {
            for pp in 0..nx {
                for rr in pp..nx {
                    let col = ny + packed_index(nx, pp, rr);
                    let mut acc = 0.0;
                    for j in 0..nh {
                        let b = &bv[j * nx..(j + 1) * nx];
                        acc += mu[j] * rq[j].1 * mult(pp, rr) * b[pp] * b[rr];
                    }
                    mixed[col * np + a_s] += m1 * acc;
                }
            }
        }
        // y entries: dq_j/dy_a by one Dual64 pass of the tightening per direction along
        // which the constraints' Jacobians (hence b_j and q_j) move.
        let zd: Small<Dual64> = z.iter().map(|&t| Dual64::from_re(t)).collect();
        let pd: Stack<Dual64> = p.iter().map(|&t| Dual64::from_re(t)).collect();
        let mut zd = zd;
        let mut hd: Small<Dual64> = SmallVec::from_elem(Dual64::from_re(0.0), nh);
        let mut bd: Stack<Dual64> = SmallVec::from_elem(Dual64::from_re(0.0), nh * nx);
        let mut qd: Small<Dual64> = SmallVec::from_elem(Dual64::from_re(0.0), nh);
        for &a in &self.patterns[k].constraint_dirs {
            zd[a].eps = 1.0;
            {
                let (mut ubd, mut sbd) = (Buf::new(), Buf::new());
                let (xd, ud, sd) = self.split(k, &zd, &mut ubd, &mut sbd);
                self.tightening(k, xd, ud, sd, &pd, &mut hd, &mut bd, &mut qd);
            }
            zd[a].eps = 0.0;
            let mut acc = 0.0;
            for j in 0..nh {
                acc += mu[j] * rq[j].1 * qd[j].eps;
            }
            mixed[a * np + a_s] += m1 * acc;
        }
    }

    /// The model's outputs' first derivatives along the `A` y directions of stage `k`
    /// and the `B` of `d`, and the second ones of the pairs (y, d) and (d, d), by one
    /// [`CrossJet`] pass at `w0 = (y, d)`, written where the `HyperDual64` passes of
    /// [`Core::model_parameter_blocks`] write them (the same numbers, bit for bit);
    /// `false` (nothing written) if the model has no cross-jet Jacobians.
    fn cross_jet_pass<const A: usize, const B: usize>(
        &self,
        k: usize,
        w0: &[f64],
        d1: &mut [f64],
        d2: &mut [f64],
    ) -> bool {
        let l = &self.layout;
        let (nx, nu) = (l.nx, l.nu);
        let ny = nx + nu;
        let len = nx * (1 + nx + nu + B);
        let ydirs = &self.patterns[k].dynamics_dirs;
        if ydirs.len() != A || l.nd != B {
            return false;
        }
        let mut w: SmallVec<[CrossJet<A, B>; 16]> = w0.iter().map(|&t| CrossJet::cst(t)).collect();
        for (ia, &a) in ydirs.iter().enumerate() {
            w[a].gs[ia] = 1.0;
        }
        for e in 0..B {
            w[ny + e].gr[e] = 1.0;
        }
        let mut out: SmallVec<[CrossJet<A, B>; 32]> = SmallVec::from_elem(CrossJet::cst(0.0), len);
        let (xn, jx, ju, jd) = split_model_outputs(&mut out, nx, nu);
        let (x, rest) = w.split_at(nx);
        let (u, d) = rest.split_at(nu);
        if !self.model.dynamics.jacobians_cross(x, u, d, xn, jx, ju, jd) {
            return false;
        }
        for (o, v) in out.iter().enumerate() {
            for ia in 0..A {
                d1[ia * len + o] = v.gs[ia];
                for e in 0..B {
                    d2[(ia * B + e) * len + o] = v.hsr[ia][e];
                }
            }
            for e in 0..B {
                d1[(A + e) * len + o] = v.gr[e];
                for f in e..B {
                    d2[(A * B + packed_index(B, e, f)) * len + o] = v.hrr[e][f];
                }
            }
        }
        true
    }

    /// The `d` and `Lambda` entries, `k < N` (module docs), added to the stage's
    /// accumulators `(grad, hess, mixed, rows)`.
    #[allow(clippy::too_many_arguments)] // the stage, its parameters and accumulators
    fn model_parameter_blocks<D: Dims>(
        &self,
        dims: D,
        k: usize,
        z: &[f64],
        p: &[f64],
        sig: &[f64],
        lambda: &[f64],
        second: bool,
        (grad, hess, mixed, rows): (&mut [f64], &mut [f64], &mut [f64], &mut [f64]),
    ) {
        let l = &self.layout;
        let (nx, nu, nd) = (dims.nx(), dims.nu(), dims.nd());
        let (nh, ns) = (l.nh, l.ns);
        let po = StageParameters::new(nx, nd);
        let np = po.len;
        let ny = nx + nu;
        let robust = l.robust();
        let rows_k = &l.rows[k];
        let nu_w = &lambda[rows_k.dynamics..rows_k.dynamics + nx];
        let len = nx * (1 + nx + nu + nd);
        let (jx_at, ju_at, jd_at) = (nx, nx + nx * nx, nx + nx * nx + nx * nu);
        // Directions: the y positions the model's Jacobians depend on, then d.
        let ydirs: &[usize] = &self.patterns[k].dynamics_dirs;
        let sy = ydirs.len();
        let mut w0: Small<f64> = z[..ny].iter().copied().collect();
        w0.extend_from_slice(&p[po.dbar..po.dbar + nd]);
        let mut out0: Stack<f64> = SmallVec::from_elem(0.0, len);
        self.model_outputs(&w0, &mut out0);
        // First derivatives along the directions (y dirs, then d), and with `second` the
        // second ones of the pairs (y dir a, d e) at `ia * nd + e` and (d e, d f), e <= f,
        // at `sy * nd + packed_index(nd, e, f)`.
        let ndir = sy + nd;
        let npair = sy * nd + packed_len(nd);
        let mut d1_buf: Mid<f64> = SmallVec::from_elem(0.0, ndir * len);
        let mut d2_buf: Big<f64> = SmallVec::new();
        if second {
            d2_buf.resize(npair * len, 0.0);
        }
        // slices, not the small vectors (whose every index checks where they live)
        let (d1, d2) = (&mut d1_buf[..], &mut d2_buf[..]);
        let mut od: Stack<HyperDual64> = SmallVec::from_elem(HyperDual64::from_re(0.0), len);
        let mut wd: Small<HyperDual64> = w0.iter().map(|&t| HyperDual64::from_re(t)).collect();
        // one pass along (a, e): its first derivatives (along a) into `first`, if any,
        // and its second ones into `pair`, if any
        let mut pass = |a: usize, e: usize, first: Option<&mut [f64]>, pair: Option<&mut [f64]>| {
            wd[a].eps1 = 1.0;
            wd[e].eps2 = 1.0;
            self.model_outputs(&wd, &mut od);
            wd[a].eps1 = 0.0;
            wd[e].eps2 = 0.0;
            if let Some(dst) = first {
                for (o, v) in dst[..len].iter_mut().zip(od.iter()) {
                    *o = v.eps1;
                }
            }
            if let Some(dst) = pair {
                for (o, v) in dst[..len].iter_mut().zip(od.iter()) {
                    *o = v.eps1eps2;
                }
            }
        };
        // the robot's shape in one cross-jet pass, if the model has its Jacobians on jets
        let crossed = second && sy == 3 && nd == 3 && self.cross_jet_pass::<3, 3>(k, &w0, d1, d2);
        if crossed {
        } else if second {
            let (d1y, d1d) = d1.split_at_mut(sy * len);
            let (d2y, d2d) = d2.split_at_mut(sy * nd * len);
            for (ia, &a) in ydirs.iter().enumerate() {
                for e in 0..nd {
                    let first = (e == 0).then(|| &mut d1y[ia * len..(ia + 1) * len]);
                    let t = ia * nd + e;
                    pass(a, ny + e, first, Some(&mut d2y[t * len..(t + 1) * len]));
                }
            }
            for e in 0..nd {
                for f in e..nd {
                    let first = (e == f).then(|| &mut d1d[e * len..(e + 1) * len]);
                    let t = packed_index(nd, e, f);
                    pass(
                        ny + e,
                        ny + f,
                        first,
                        Some(&mut d2d[t * len..(t + 1) * len]),
                    );
                }
            }
        } else {
            for e in 0..nd {
                let i = sy + e;
                pass(ny + e, ny + e, Some(&mut d1[i * len..(i + 1) * len]), None);
            }
        }
        // A = df/dx - df/du K and B = df/dd of an output vector.
        let gain = &self.gains[k * nu * nx..(k + 1) * nu * nx];
        let ab_of = |src: &[f64], a: &mut [f64], b: &mut [f64]| {
            closed_loop(dims, gain, &src[jx_at..], &src[ju_at..], a);
            b[..nx * nd].copy_from_slice(&src[jd_at..jd_at + nx * nd]);
        };
        let (nxx, nxd) = (nx * nx, nx * nd);
        let mut mats = [0.0f64; 2 * 64];
        let (a0, b0) = mats.split_at_mut(64);
        let (a0, b0) = (&mut a0[..nxx], &mut b0[..nxd]);
        ab_of(&out0, a0, b0);
        let (a0, b0) = (&*a0, &*b0);
        let mut ad_buf: Mid<f64> = SmallVec::from_elem(0.0, ndir * nxx);
        let mut bd_buf: Mid<f64> = SmallVec::from_elem(0.0, ndir * nxd);
        let (ad, bd) = (&mut ad_buf[..], &mut bd_buf[..]);
        for i in 0..ndir {
            if !second && i < sy {
                continue;
            }
            ab_of(
                &d1[i * len..(i + 1) * len],
                &mut ad[i * nxx..(i + 1) * nxx],
                &mut bd[i * nxd..(i + 1) * nxd],
            );
        }
        let (ad, bd) = (&*ad, &*bd);
        // Dynamics rows -f: g_d = -B, L_d = -nu' B, second derivatives -nu' f_ae.
        for e in 0..nd {
            let col = po.dbar + e;
            for i in 0..nx {
                grad[col] -= nu_w[i] * b0[i * nd + e];
                if second {
                    rows[(nh + i) * np + col] = -b0[i * nd + e];
                }
            }
        }
        if second {
            for (ia, &a) in ydirs.iter().enumerate() {
                for e in 0..nd {
                    let t = ia * nd + e;
                    let fae = &d2[t * len..t * len + nx];
                    mixed[a * np + po.dbar + e] -= dot(nu_w, fae);
                }
            }
            for e in 0..nd {
                for f in e..nd {
                    let t = sy * nd + packed_index(nd, e, f);
                    let v = -dot(nu_w, &d2[t * len..t * len + nx]);
                    hess[(po.dbar + e) * np + po.dbar + f] += v;
                    if e != f {
                        hess[(po.dbar + f) * np + po.dbar + e] += v;
                    }
                }
            }
        }
        if !robust {
            return;
        }
        // Covariance rows -c, c = A S A' + B Lambda B'.
        let wc = &lambda[rows_k.covariance..rows_k.covariance + ns];
        let mut nm = [0.0f64; 64];
        let nm = &mut nm[..nxx];
        for i in 0..nx {
            for j in 0..nx {
                let t = wc[packed_index(nx, i, j)];
                nm[i * nx + j] = if i == j { t } else { 0.5 * t };
            }
        }
        let nm = &*nm;
        let nl = packed_len(nd);
        let mut lam = [0.0f64; 64];
        let lam = &mut lam[..nd * nd];
        unpack(nd, &p[po.lambda..po.lambda + nl], lam);
        let lam = &*lam;
        // Products reused by every trace: tr(N X S Y') = <X, N Y S> (N, S symmetric).
        let mut prods = [0.0f64; 5 * 64];
        let (p0, rest) = prods.split_at_mut(64);
        let (q0, rest) = rest.split_at_mut(64);
        let (na0, rest) = rest.split_at_mut(64);
        let (nb0, tmp) = rest.split_at_mut(64);
        let (p0, q0, na0, nb0) = (
            &mut p0[..nxx],
            &mut q0[..nxd],
            &mut na0[..nxx],
            &mut nb0[..nxd],
        );
        matmul(nx, nx, nx, nm, a0, na0);
        matmul(nx, nx, nx, na0, sig, p0);
        matmul(nx, nx, nd, nm, b0, nb0);
        matmul(nx, nd, nd, nb0, lam, q0);
        let (p0, q0, na0, nb0) = (&*p0, &*q0, &*na0, &*nb0);
        // Per direction e of d: N A_e S and N B_e Lambda.
        let mut pe_buf: Mid<f64> = SmallVec::from_elem(0.0, nd * nxx);
        let mut qe_buf: Mid<f64> = SmallVec::from_elem(0.0, nd * nxd);
        let (pe, qe) = (&mut pe_buf[..], &mut qe_buf[..]);
        for e in 0..nd {
            let i = sy + e;
            let (ae, be) = (&ad[i * nxx..(i + 1) * nxx], &bd[i * nxd..(i + 1) * nxd]);
            matmul(nx, nx, nx, nm, ae, &mut tmp[..nxx]);
            matmul(
                nx,
                nx,
                nx,
                &tmp[..nxx],
                sig,
                &mut pe[e * nxx..(e + 1) * nxx],
            );
            matmul(nx, nx, nd, nm, be, &mut tmp[..nxd]);
            matmul(
                nx,
                nd,
                nd,
                &tmp[..nxd],
                lam,
                &mut qe[e * nxd..(e + 1) * nxd],
            );
        }
        let (pe, qe) = (&*pe, &*qe);
        // d entries: gradient and rows.
        let mut me = [0.0f64; 64];
        let me = &mut me[..nxx];
        for e in 0..nd {
            let i = sy + e;
            let (ae, be) = (&ad[i * nxx..(i + 1) * nxx], &bd[i * nxd..(i + 1) * nxd]);
            let col = po.dbar + e;
            grad[col] -= 2.0 * (dot(ae, p0) + dot(be, q0));
            if second {
                // M_e = A_e S A' + B_e Lambda B'; rows -(M_e + M_e')_pr.
                matmul(nx, nx, nx, ae, sig, &mut tmp[..nxx]);
                for r1 in 0..nx {
                    for r2 in 0..nx {
                        let mut acc = 0.0;
                        for c in 0..nx {
                            acc += tmp[r1 * nx + c] * a0[r2 * nx + c];
                        }
                        me[r1 * nx + r2] = acc;
                    }
                }
                matmul(nx, nd, nd, be, lam, &mut tmp[..nxd]);
                for r1 in 0..nx {
                    for r2 in 0..nx {
                        let mut acc = 0.0;
                        for c in 0..nd {
                            acc += tmp[r1 * nd + c] * b0[r2 * nd + c];
                        }
                        me[r1 * nx + r2] += acc;
                    }
                }
                for pp in 0..nx {
                    for rr in pp..nx {
                        let row = nh + nx + packed_index(nx, pp, rr);
                        rows[row * np + col] = -(me[pp * nx + rr] + me[rr * nx + pp]);
                    }
                }
            }
        }
        // Lambda entries: gradient and rows.
        for bb in 0..nd {
            for cc in bb..nd {
                let col = po.lambda + packed_index(nd, bb, cc);
                let mut acc = 0.0;
                for i in 0..nx {
                    acc += b0[i * nd + bb] * nb0[i * nd + cc];
                }
                grad[col] -= mult(bb, cc) * acc;
                if second {
                    for pp in 0..nx {
                        for rr in pp..nx {
                            let row = nh + nx + packed_index(nx, pp, rr);
                            let (bp, br) =
                                (&b0[pp * nd..(pp + 1) * nd], &b0[rr * nd..(rr + 1) * nd]);
                            let v = if bb == cc {
                                bp[bb] * br[bb]
                            } else {
                                bp[bb] * br[cc] + bp[cc] * br[bb]
                            };
                            rows[row * np + col] = -v;
                        }
                    }
                }
            }
        }
        if !second {
            return;
        }
        // Second derivatives with a d entry: y-d and d-d pairs.
        let mut second_ab = [0.0f64; 2 * 64];
        let (a2, b2) = second_ab.split_at_mut(64);
        let (a2, b2) = (&mut a2[..nxx], &mut b2[..nxd]);
        for (ia, &a) in ydirs.iter().enumerate() {
            let (aa, ba) = (&ad[ia * nxx..(ia + 1) * nxx], &bd[ia * nxd..(ia + 1) * nxd]);
            for e in 0..nd {
                let t = ia * nd + e;
                ab_of(&d2[t * len..(t + 1) * len], a2, b2);
                let v = dot(a2, p0)
                    + dot(aa, &pe[e * nxx..(e + 1) * nxx])
                    + dot(b2, q0)
                    + dot(ba, &qe[e * nxd..(e + 1) * nxd]);
                mixed[a * np + po.dbar + e] -= 2.0 * v;
            }
        }
        for e in 0..nd {
            for f in e..nd {
                let ie = sy + e;
                let (ae, be) = (&ad[ie * nxx..(ie + 1) * nxx], &bd[ie * nxd..(ie + 1) * nxd]);
                let t = sy * nd + packed_index(nd, e, f);
                ab_of(&d2[t * len..(t + 1) * len], a2, b2);
                let v = -2.0
                    * (dot(a2, p0)
                        + dot(ae, &pe[f * nxx..(f + 1) * nxx])
                        + dot(b2, q0)
                        + dot(be, &qe[f * nxd..(f + 1) * nxd]));
                hess[(po.dbar + e) * np + po.dbar + f] += v;
                if e != f {
                    hess[(po.dbar + f) * np + po.dbar + e] += v;
                }
            }
        }
        // d-Sigma: -mult (A_e' N A + A' N A_e)_pr (Sigma_k is a variable for k >= 1).
        if l.variables[k].has_sigma {
            for e in 0..nd {
                let i = sy + e;
                let ae = &ad[i * nxx..(i + 1) * nxx];
                for pp in 0..nx {
                    for rr in pp..nx {
                        let q = ny + packed_index(nx, pp, rr);
                        mixed[q * np + po.dbar + e] -=
                            mult(pp, rr) * sym_xz(nx, nx, ae, na0, pp, rr);
                    }
                }
            }
        }
        // Lambda with y and d: -mult (B_a' N B + B' N B_a)_bc.
        for bb in 0..nd {
            for cc in bb..nd {
                let col = po.lambda + packed_index(nd, bb, cc);
                let mb = mult(bb, cc);
                for (ia, &a) in ydirs.iter().enumerate() {
                    let ba = &bd[ia * nxd..(ia + 1) * nxd];
                    mixed[a * np + col] -= mb * sym_xz(nx, nd, ba, nb0, bb, cc);
                }
                for e in 0..nd {
                    let be = &bd[(sy + e) * nxd..(sy + e + 1) * nxd];
                    let v = -mb * sym_xz(nx, nd, be, nb0, bb, cc);
                    hess[col * np + po.dbar + e] += v;
                    hess[(po.dbar + e) * np + col] += v;
                }
            }
        }
    }
    /// The stages' derivatives in their parameters, mapped to `theta` and added into
    /// `out` ([`RobustOcp::parameter_derivatives_into`], which checked the lengths).
    fn add_parameter_derivatives<D: Dims>(
        &self,
        dims: D,
        x: &[f64],
        lambda: &[f64],
        second_order: bool,
        out: ThetaDerivativesMut<'_>,
    ) {
        let l = &self.layout;
        let p = l.theta.len();
        let (nx, nd, nh, ns) = (dims.nx(), dims.nd(), l.nh, l.ns);
        let po = StageParameters::new(nx, nd);
        let np = po.len;
        // `M` (from `po.m` on) has no second derivative with any parameter
        let paired = po.m;
        let n = l.horizon;
        let mut grad: Stack<f64> = SmallVec::new();
        let (mut hess, mut mixed, mut rows): (Big<f64>, Big<f64>, Big<f64>) =
            (SmallVec::new(), SmallVec::new(), SmallVec::new());
        let mut tmap: Stack<Option<usize>> = SmallVec::from_elem(None, np);
        for k in 0..=n {
            // theta index of each stage parameter (the stage functions' view).
            self.stage_theta_index(k, &mut tmap);
            let nz = self.block_len(k);
            let nrows = nh + nx + ns;
            // zeroed at their lengths (a memset once the length repeats)
            let zero = |buf: &mut Big<f64>, len: usize| {
                if buf.len() == len {
                    buf.fill(0.0);
                } else {
                    buf.clear();
                    buf.resize(len, 0.0);
                }
            };
            grad.clear();
            grad.resize(np, 0.0);
            let lens = if second_order {
                (np * np, nz * np, nrows * np)
            } else {
                (0, 0, 0)
            };
            zero(&mut hess, lens.0);
            zero(&mut mixed, lens.1);
            zero(&mut rows, lens.2);
            self.stage_parameter_blocks(
                dims,
                k,
                x,
                lambda,
                second_order,
                &mut grad,
                &mut hess,
                &mut mixed,
                &mut rows,
            );
            let r = &l.rows[k];
            // slices, not the small vectors (whose every index checks where they live)
            let (tmap, grad, hess, mixed, rows) =
                (&tmap[..np], &grad[..np], &hess[..], &mixed[..], &rows[..]);
            for a in 0..np {
                let Some(ta) = tmap[a] else { continue };
                out.gradient[ta] += grad[a];
                if !second_order {
                    continue;
                }
                if a < paired {
                    let row = &mut out.hessian[ta * p..(ta + 1) * p];
                    for (b, tb) in tmap[..paired].iter().enumerate() {
                        if let Some(tb) = *tb {
                            row[tb] += hess[a * np + b];
                        }
                    }
                }
                for (i, &var) in self.blocks[k].iter().enumerate() {
                    let v = mixed[i * np + a];
                    if v != 0.0 {
                        out.mixed.push((var, ta, v));
                    }
                }
                for j in 0..nh {
                    let v = rows[j * np + a];
                    if v != 0.0 {
                        out.constraints.push((r.obstacles + j, ta, v));
                    }
                }
                if k < n {
                    for i in 0..nx {
                        let v = rows[(nh + i) * np + a];
                        if v != 0.0 {
                            out.constraints.push((r.dynamics + i, ta, v));
                        }
                    }
                    if l.robust() {
                        for q in 0..ns {
                            let v = rows[(nh + nx + q) * np + a];
                            if v != 0.0 {
                                out.constraints.push((r.covariance + q, ta, v));
                            }
                        }
                    }
                }
            }
        }
    }
}

impl<F, L, T, H> RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// The derivatives of the Lagrangian `L = f + lambda' g` (objective factor 1) and of
    /// the rows in `theta` at `(x, lambda)`, in closed form (module docs), summed over the
    /// stages into `out`: the gradient always, with `second_order` also `L_theta,theta`,
    /// the triplets of `L_x,theta` and of `g_theta` (exact zeros left out). With buffers
    /// of the right sizes (and a model with fixed dimensions, `Dynamics::with_dims`)
    /// nothing is allocated.
    ///
    /// `out.gradient` must have length `p` (the number of `theta` entries) and, with
    /// `second_order`, `out.hessian` `p * p`; other lengths leave `out` untouched.
    pub fn parameter_derivatives_into(
        &self,
        x: &[f64],
        lambda: &[f64],
        second_order: bool,
        out: ThetaDerivativesMut<'_>,
    ) {
        let c = &self.core;
        let l = &c.layout;
        let p = l.theta.len();
        if out.gradient.len() != p
            || (second_order && out.hessian.len() != p * p)
            || x.len() != l.n
            || lambda.len() != l.m
        {
            return;
        }
        out.gradient.fill(0.0);
        if second_order {
            out.hessian.fill(0.0);
        }
        out.mixed.clear();
        out.constraints.clear();
        struct Kernel<'a, F, L, T, H> {
            core: &'a Core<F, L, T, H>,
            x: &'a [f64],
            lambda: &'a [f64],
            second_order: bool,
            out: ThetaDerivativesMut<'a>,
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
                    x,
                    lambda,
                    second_order,
                    out,
                } = self;
                core.add_parameter_derivatives(d, x, lambda, second_order, out);
            }
        }
        c.model.dynamics.with_dims(Kernel {
            core: c,
            x,
            lambda,
            second_order,
            out,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::closed_form::tests::{NoJets, robot_obstacles, robot_ocp, robot_ocp_with};
    use super::*;
    use rnmpc_model::unicycle::DisturbedUnicycle;
    use rnmpc_model::{FixedDims, RuntimeDims};

    /// `(gradient, Hessian, L_x,theta, g_theta)`.
    type Derivatives = (
        Vec<f64>,
        Vec<f64>,
        Vec<(usize, usize, f64)>,
        Vec<(usize, usize, f64)>,
    );

    /// A point with every kind of entry: random `x` with a positive `Sigma`, random
    /// multipliers.
    fn point(l: &crate::ocp::layout::Layout) -> (Vec<f64>, Vec<f64>) {
        let mut state = 7u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut x: Vec<f64> = (0..l.n).map(|_| 0.5 * next()).collect();
        for k in 1..=l.horizon {
            let v = &l.variables[k];
            if v.has_sigma {
                for (i, s) in [0.02, 0.001, 0.0, 0.03, 0.002, 0.01].iter().enumerate() {
                    x[v.sigma + i] = *s;
                }
            }
        }
        let lambda: Vec<f64> = (0..l.m).map(|_| next()).collect();
        (x, lambda)
    }

    /// The stages' derivatives at [`point`], by constant or run-time dimensions.
    fn derivatives<F, L, T, H>(c: &Core<F, L, T, H>, fixed: bool) -> Derivatives
    where
        F: Dynamics,
        L: StageCost,
        T: TerminalCost,
        H: InequalityConstraints,
    {
        let l = &c.layout;
        let p = l.theta.len();
        let (x, lambda) = point(l);
        let (mut g, mut h) = (vec![0.0; p], vec![0.0; p * p]);
        let (mut mx, mut gt) = (Vec::new(), Vec::new());
        let out = ThetaDerivativesMut {
            gradient: &mut g,
            hessian: &mut h,
            mixed: &mut mx,
            constraints: &mut gt,
        };
        if fixed {
            c.add_parameter_derivatives(FixedDims::<3, 2, 3>, &x, &lambda, true, out);
        } else {
            c.add_parameter_derivatives(RuntimeDims(3, 2, 3), &x, &lambda, true, out);
        }
        (g, h, mx, gt)
    }

    fn bits(d: &Derivatives) -> Vec<u64> {
        let triplets = d.2.iter().chain(&d.3);
        d.0.iter()
            .chain(&d.1)
            .map(|v| v.to_bits())
            .chain(triplets.flat_map(|t| [t.0 as u64, t.1 as u64, t.2.to_bits()]))
            .collect()
    }

    /// The robot's derivatives in `theta` by the constant-dimension path equal those of
    /// the run-time path (any other model's), at a point with every kind of entry.
    #[test]
    fn constant_and_run_time_dimensions_agree() {
        let ocp = robot_ocp();
        let p = ocp.core.layout.theta.len();
        let (a, b) = (derivatives(&ocp.core, true), derivatives(&ocp.core, false));
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-14 * (1.0 + y.abs());
        assert!(a.0.iter().zip(&b.0).all(|(x, y)| close(*x, *y)));
        assert!(a.1.iter().zip(&b.1).all(|(x, y)| close(*x, *y)));
        assert_eq!(a.2.len(), b.2.len());
        assert_eq!(a.3.len(), b.3.len());
        for (x, y) in a.2.iter().zip(&b.2).chain(a.3.iter().zip(&b.3)) {
            assert_eq!((x.0, x.1), (y.0, y.1));
            assert!(close(x.2, y.2));
        }
        // every kind of entry is there: gradient, Hessian, L_x,theta and g_theta
        let nonzero = |v: &[f64]| v.iter().filter(|v| **v != 0.0).count();
        assert!(nonzero(&a.0) > p / 2 && nonzero(&a.1) > 50);
        assert!(a.2.len() > 100 && a.3.len() > 100);
    }

    /// The model's cross-jet pass gives the numbers of the `HyperDual64` passes that a
    /// model without jets takes, bit for bit, on both paths.
    #[test]
    fn the_cross_jet_pass_equals_the_hyperdual_passes() {
        let jets = robot_ocp();
        let plain = robot_ocp_with(
            NoJets(DisturbedUnicycle::new(0.2)),
            NoJets(robot_obstacles()),
        );
        // the robot's stages take the cross-jet pass (three y directions, three of d)
        let c = &jets.core;
        assert!((0..c.layout.horizon).all(|k| c.patterns[k].dynamics_dirs.len() == 3));
        assert_eq!(c.layout.nd, 3);
        for fixed in [true, false] {
            let (a, b) = (
                derivatives(&jets.core, fixed),
                derivatives(&plain.core, fixed),
            );
            assert_eq!(bits(&a), bits(&b), "fixed dimensions: {fixed}");
        }
    }
}
