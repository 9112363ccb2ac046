//! The approximate robust NMPC (and the nominal NMPC) as an [`Nlp`].
//!
//! For a model `f(x, u, d)` with stage cost `l`, terminal cost `T` and constraints
//! `h(x, u) <= 0`, horizon `N`, discount `gamma`, state `s` and parameters
//! `theta = {M, dbar, Lambda, sigma}`, the robust scheme is
//!
//! ```text
//!   min   sum_{k<N} gamma^k (l(x_k, u_k) + phi_k + w' zeta_k) + gamma^N (T(x_N) + w_f' zeta_N)
//!   s.t.  x_0 = s,   x_{k+1} = f(x_k, u_k, dbar_k),
//!         Sigma_{k+1} = A_k Sigma_k A_k' + B_k Lambda B_k',   Sigma_0 = 0,
//!         h_j(x_k, u_k) + m(sigma_k) r(b_kj' Sigma_k b_kj) <= zeta_kj   (k >= 1),
//!         h_j(x_0, u_0) <= zeta_0j,   u_lo <= u_k <= u_hi,   zeta_k >= 0,
//! ```
//!
//! with `A_k = df/dx - df/du K_k`, `B_k = df/dd` at `(x_k, u_k, dbar_k)`,
//! `b_kj = (dh_j/dx - dh_j/du K_k)'` at `(x_k, u_k)` (`K_N = 0`),
//! `phi_k = Tr(H_k M Sigma_k)` with `H_k = d2l/dx2` at the stage's reference (constant `2Q`
//! for a quadratic cost), margin `m(sigma) = sqrt(2 sigma)` or `sigma`, and the C1-guarded
//! root `r(q) = sqrt(q + eps)` for `q >= 0`, `sqrt(eps) exp(q / (2 eps))` for `q < 0`
//! (iterates may make `Sigma_k` indefinite). At `k = N` the constraint `h(x_N, u)` is
//! evaluated with `u = u_ref_{N-1}` (the robot's obstacles do not depend on `u`).
//!
//! `V(s)` is the optimal value, `pi(s) = u_0*`; `Q(s, a)` is the same NLP with `u_0` fixed
//! to `a` through equal bounds (a fixed variable, removed from the KKT system, so an
//! action on an input bound does not break LICQ). The nominal scheme drops `Sigma`, the
//! covariance rows and the margins.
//!
//! Derivatives come from `rnmpc-model`'s forward-mode AD applied stage by stage to one
//! generic function of the stage block `z_k = (x_k, u_k, Sigma_k)` and the stage
//! parameters `p_k = (dbar_k, Lambda, sigma_k, M)`: the Jacobian and the Hessian of the
//! Lagrangian in `z_k` for the solver, and the derivatives in `(z_k, p_k)` for the
//! sensitivities ([`RobustOcp::stage_parameter_derivatives`]).

use rnmpc_model::ad::{
    ScalarFunction, StageCostFn, VectorFunction, gradient, hessian, hessian_masked, jacobian,
    jacobian_masked,
};
use rnmpc_model::covariance::{
    packed_index, packed_len, propagate_covariance, propagate_with_next_state, unpack_symmetric,
};
use rnmpc_model::{Dynamics, InequalityConstraints, Scalar, StageCost, TerminalCost};
use smallvec::SmallVec;

mod closed_form;
mod nlp;
mod parameters;
#[cfg(feature = "test-support")]
mod reference_ad;
mod sparsity;
mod warm_start;

use closed_form::Work;
pub use parameters::ThetaDerivativesMut;

use super::config::{FeedbackGain, Margin, OcpConfig, OcpError, Scheme};
use super::layout::{Layout, StageParameters};
use super::lqr::lqr_gains;
use crate::nlp::{EvalError, EvalResult, Nlp, Solution, Stages, WarmStart};

type Buf<T> = SmallVec<[T; 32]>;

/// The model-side ingredients of an OCP.
#[derive(Debug, Clone)]
pub struct OcpModel<F, L, T, H> {
    /// Dynamics `f(x, u, d)`.
    pub dynamics: F,
    /// Stage cost `l(x, u; r)`.
    pub stage_cost: L,
    /// Terminal cost `T(x; r)`.
    pub terminal_cost: T,
    /// Constraints `h(x, u) <= 0`.
    pub constraints: H,
}

/// Everything the stage functions read (immutable during an evaluation).
#[derive(Debug, Clone)]
struct Core<F, L, T, H> {
    model: OcpModel<F, L, T, H>,
    config: OcpConfig,
    layout: Layout,
    state: Vec<f64>,
    action: Option<Vec<f64>>,
    x_ref: Vec<f64>,
    u_ref: Vec<f64>,
    gains: Vec<f64>,
    cost_hessians: Vec<f64>,
    theta: Vec<f64>,
    /// Column indices of each stage's block `z_k`.
    blocks: Vec<Vec<usize>>,
    discounts: Vec<f64>,
    /// Structural sparsity of each stage's derivatives (see [`StagePattern`]).
    patterns: Vec<StagePattern>,
}

/// The structural non-zeros of one stage's derivatives, in block coordinates
/// (positions within `z_k`), found by probing (see `RobustOcp::probe_sparsity`).
#[derive(Debug, Clone, Default, PartialEq)]
struct StagePattern {
    /// For each nonlinear row of the stage, the block positions it depends on.
    row_cols: Vec<Vec<usize>>,
    /// `nz x nz` mask of the Hessian of the model part (objective, dynamics, covariance).
    model_mask: Vec<bool>,
    /// `nz x nz` mask of the Hessian of the obstacle rows.
    obstacle_mask: Vec<bool>,
    /// Lower-triangle pairs `(a, b)`, `a >= b`, of the union of both masks.
    hess_pairs: Vec<(usize, usize)>,
    /// `(nz + np)^2` mask of the Hessian of the whole stage Lagrangian in `(z_k, p_k)`.
    param_hessian_mask: Vec<bool>,
    /// Which inputs of `(z_k, p_k)` the stage's rows depend on.
    param_columns: Vec<bool>,
    /// `nz x nz` mask of the Hessian of the stage objective (without slacks).
    cost_mask: Vec<bool>,
    /// Positions in `y = (x_k, u_k)` the model's Jacobians `df/d(x, u, d)` depend on
    /// (`k < N`); the directions of the closed-form derivatives' AD passes.
    dynamics_dirs: Vec<usize>,
    /// Positions in `y` the constraints' Jacobians `dh/d(x, u)` depend on.
    constraint_dirs: Vec<usize>,
}

/// SplitMix64, for the sparsity probe's random points.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Evaluation scratch (allocated once).
#[derive(Debug, Clone)]
struct Scratch {
    work: Work,
    jac: Vec<f64>,
    hess: Vec<f64>,
    #[cfg(feature = "test-support")]
    hess2: Vec<f64>,
    grad: Vec<f64>,
    rows: Vec<f64>,
}

/// The robust (or nominal) NMPC as an NLP; see the module docs.
#[derive(Debug, Clone)]
pub struct RobustOcp<F, L, T, H> {
    core: Core<F, L, T, H>,
    scratch: Scratch,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
}

/// The guarded root `r(q)`.
fn guarded_sqrt<S: Scalar>(q: S, eps: f64) -> S {
    if q.value() >= 0.0 {
        (q + eps).sqrt()
    } else {
        (q * (0.5 / eps)).exp() * eps.sqrt()
    }
}

impl<F, L, T, H> Core<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn dims(&self) -> (usize, usize, usize, usize, usize) {
        let l = &self.layout;
        (l.nx, l.nu, l.nd, l.nh, l.ns)
    }

    /// A random point `z_k` for the sparsity probe, with a diagonally dominant
    /// `Sigma_k` so that `b' Sigma b > 0`: on the guarded root's exponential branch
    /// derivatives underflow to exact zeros and would look structural.
    fn probe_point(&self, k: usize, rng: &mut SplitMix) -> Vec<f64> {
        let nz = self.block_len(k);
        let mut z: Vec<f64> = (0..nz).map(|_| rng.next()).collect();
        if self.layout.variables[k].has_sigma {
            let (nx, start) = (self.layout.nx, nz - self.layout.ns);
            for i in 0..nx {
                z[start + packed_index(nx, i, i)] = 2.0 + 0.5 * rng.next();
                for j in i + 1..nx {
                    z[start + packed_index(nx, i, j)] *= 0.3;
                }
            }
        }
        z
    }

    /// Length of `z_k`.
    fn block_len(&self, k: usize) -> usize {
        self.blocks[k].len()
    }

    /// Number of nonlinear rows of stage `k`: obstacles, dynamics, covariance.
    fn rows_len(&self, k: usize) -> usize {
        let (nx, _, _, nh, ns) = self.dims();
        nh + if k < self.layout.horizon { nx + ns } else { 0 }
    }

    /// The stage parameters `p_k` from `theta` (unused entries zero).
    fn stage_params(&self, k: usize, p: &mut Buf<f64>) {
        let (nx, _, nd, _, _) = self.dims();
        let po = StageParameters::new(nx, nd);
        let tl = &self.layout.theta;
        p.clear();
        p.resize(po.len, 0.0);
        if k < self.layout.horizon {
            p[po.dbar..po.dbar + nd].copy_from_slice(&self.theta[tl.dbar(k)..tl.dbar(k) + nd]);
        }
        let nl = packed_len(nd);
        p[po.lambda..po.lambda + nl].copy_from_slice(&self.theta[tl.lambda()..tl.lambda() + nl]);
        if k >= 1 {
            p[po.sigma] = self.theta[tl.sigma(k)];
        }
        p[po.m..po.m + nx * nx].copy_from_slice(&self.theta[..nx * nx]);
    }

    /// The entry of `theta` behind each stage parameter of `p_k` (`None` where the stage's
    /// functions do not depend on it: `dbar` and `Lambda` at `k = N`, `sigma` and `M` at
    /// `k = 0`, `M` at `k = N`, all but `dbar` for the nominal scheme). `out` has
    /// `StageParameters::new(nx, nd).len` entries.
    fn stage_theta_index(&self, k: usize, out: &mut [Option<usize>]) {
        let (nx, _, nd, _, _) = self.dims();
        let po = StageParameters::new(nx, nd);
        let tl = &self.layout.theta;
        let n = self.layout.horizon;
        out.fill(None);
        if k < n {
            for i in 0..nd {
                out[po.dbar + i] = Some(tl.dbar(k) + i);
            }
        }
        if self.layout.robust() {
            if k < n {
                for i in 0..packed_len(nd) {
                    out[po.lambda + i] = Some(tl.lambda() + i);
                }
            }
            if k >= 1 {
                out[po.sigma] = Some(tl.sigma(k));
                if k < n {
                    for i in 0..nx * nx {
                        out[po.m + i] = Some(tl.m() + i);
                    }
                }
            }
        }
    }

    /// Splits `z_k` into `(x, u, Sigma)`; `u` and `Sigma` default to the terminal input
    /// and zero where the stage has none.
    fn split<'a, S: Scalar>(
        &self,
        k: usize,
        z: &'a [S],
        u_buf: &'a mut Buf<S>,
        sigma_buf: &'a mut Buf<S>,
    ) -> (&'a [S], &'a [S], &'a [S]) {
        let (nx, nu, _, _, ns) = self.dims();
        let v = &self.layout.variables[k];
        let (x, rest) = z.split_at(nx);
        let (u, rest): (&[S], &[S]) = if v.has_u {
            rest.split_at(nu)
        } else {
            u_buf.clear();
            let n = self.layout.horizon;
            u_buf.extend(self.u_ref[(n - 1) * nu..n * nu].iter().map(|&c| S::cst(c)));
            (&u_buf[..], rest)
        };
        let sigma: &[S] = if v.has_sigma {
            &rest[..ns]
        } else {
            sigma_buf.clear();
            sigma_buf.resize(packed_len(nx), S::cst(0.0));
            &sigma_buf[..]
        };
        (x, u, sigma)
    }

    /// Nonlinear parts of the stage's rows: `[h + margin (nh) | -f (nx) | -c (ns)]`.
    fn stage_rows<S: Scalar>(&self, k: usize, z: &[S], p: &[S], out: &mut [S]) {
        let nh = self.layout.nh;
        let (obstacles, model) = out.split_at_mut(nh);
        self.obstacle_rows(k, z, p, obstacles);
        self.model_rows(k, z, p, model);
    }

    /// The ingredients of stage `k`'s tightened rows: `h(x, u)` into `h`, the
    /// feedback-corrected gradients `b_j = (dh_j/dx - dh_j/du K_k)'` (`K_N = 0`) into `b`
    /// (`nh x nx`), `q_j = b_j' Sigma b_j` into `q`; returns the margin `m(sigma_k)`.
    #[allow(clippy::too_many_arguments)] // the stage's pieces and the three outputs
    fn tightening<S: Scalar>(
        &self,
        k: usize,
        x: &[S],
        u: &[S],
        sigma: &[S],
        p: &[S],
        h: &mut [S],
        b: &mut [S],
        q: &mut [S],
    ) -> S {
        let (nx, nu, nd, nh, _) = self.dims();
        let n = self.layout.horizon;
        let mut hx_buf: Buf<S> = SmallVec::from_elem(S::cst(0.0), nh * nx);
        let mut hu_buf: Buf<S> = SmallVec::from_elem(S::cst(0.0), nh * nu);
        let (hx, hu) = (&mut hx_buf[..], &mut hu_buf[..]);
        self.model.constraints.jacobians(x, u, h, hx, hu);
        // Sigma in full (the same numbers as the packed lookups)
        let mut sig_buf: Buf<S> = SmallVec::from_elem(S::cst(0.0), nx * nx);
        let sig = &mut sig_buf[..];
        unpack_symmetric(nx, sigma, sig);
        let gain = if k < n {
            &self.gains[k * nu * nx..(k + 1) * nu * nx]
        } else {
            &[][..]
        };
        for j in 0..nh {
            for i in 0..nx {
                let mut bi = hx[j * nx + i];
                if k < n {
                    for c in 0..nu {
                        bi -= hu[j * nu + c] * gain[c * nx + i];
                    }
                }
                b[j * nx + i] = bi;
            }
            let bj = &b[j * nx..(j + 1) * nx];
            let mut acc = S::cst(0.0);
            for a in 0..nx {
                for c in 0..nx {
                    acc += bj[a] * sig[a * nx + c] * bj[c];
                }
            }
            q[j] = acc;
        }
        let sig = p[StageParameters::new(nx, nd).sigma];
        match self.config.margin {
            Margin::Paper => (sig * 2.0).sqrt(),
            Margin::Radius => sig,
        }
    }

    /// `h(x_k, u_k) + m(sigma_k) r(b' Sigma_k b)` (no margin at `k = 0` or nominal).
    fn obstacle_rows<S: Scalar>(&self, k: usize, z: &[S], p: &[S], out: &mut [S]) {
        let (nx, _, _, nh, _) = self.dims();
        let (mut ub, mut sb) = (Buf::new(), Buf::new());
        let (x, u, sigma) = self.split(k, z, &mut ub, &mut sb);
        self.model.constraints.eval(x, u, &mut out[..nh]);
        if !(self.layout.robust() && k >= 1) {
            return;
        }
        let mut hv: Buf<S> = SmallVec::from_elem(S::cst(0.0), nh);
        let mut b: Buf<S> = SmallVec::from_elem(S::cst(0.0), nh * nx);
        let mut q: Buf<S> = SmallVec::from_elem(S::cst(0.0), nh);
        let margin = self.tightening(k, x, u, sigma, p, &mut hv, &mut b, &mut q);
        for j in 0..nh {
            out[j] += margin * guarded_sqrt(q[j], self.config.sqrt_eps);
        }
    }

    /// `[-f (nx) | -c (ns)]` for `k < N` (nothing at `k = N`).
    fn model_rows<S: Scalar>(&self, k: usize, z: &[S], p: &[S], out: &mut [S]) {
        let (nx, nu, nd, _, ns) = self.dims();
        if k >= self.layout.horizon {
            return;
        }
        let po = StageParameters::new(nx, nd);
        let (mut ub, mut sb) = (Buf::new(), Buf::new());
        let (x, u, sigma) = self.split(k, z, &mut ub, &mut sb);
        let d = &p[po.dbar..po.dbar + nd];
        let (dyn_out, rest) = out.split_at_mut(nx);
        if self.layout.robust() {
            // f and Sigma+ from one evaluation of the model's Jacobians
            let lambda = &p[po.lambda..po.lambda + packed_len(nd)];
            let gain = &self.gains[k * nu * nx..(k + 1) * nu * nx];
            let cov_out = &mut rest[..ns];
            propagate_with_next_state(
                &self.model.dynamics,
                x,
                u,
                d,
                gain,
                sigma,
                lambda,
                dyn_out,
                cov_out,
            );
            for v in cov_out.iter_mut() {
                *v = -*v;
            }
        } else {
            self.model.dynamics.next_state(x, u, d, dyn_out);
        }
        for v in dyn_out.iter_mut() {
            *v = -*v;
        }
    }

    /// Nonlinear part of the stage's objective (without slacks).
    fn stage_objective<S: Scalar>(&self, k: usize, z: &[S], p: &[S]) -> S {
        let (nx, nu, nd, _, _) = self.dims();
        let n = self.layout.horizon;
        let gk = self.discounts[k];
        let x = &z[..nx];
        let x_ref = &self.x_ref[k * nx..(k + 1) * nx];
        if k == n {
            return self.model.terminal_cost.terminal_cost(x, x_ref) * gk;
        }
        let u = &z[nx..nx + nu];
        let u_ref = &self.u_ref[k * nu..(k + 1) * nu];
        let mut cost = self.model.stage_cost.stage_cost(x, u, x_ref, u_ref);
        if self.layout.variables[k].has_sigma {
            // phi = Tr(H M Sigma) = sum_ij (H M)_ij Sigma_ji
            let po = StageParameters::new(nx, nd);
            let sigma = &z[nx + nu..];
            let h = &self.cost_hessians[k * nx * nx..(k + 1) * nx * nx];
            for i in 0..nx {
                for j in 0..nx {
                    let mut hm = S::cst(0.0);
                    for l in 0..nx {
                        hm += p[po.m + l * nx + j] * h[i * nx + l];
                    }
                    cost += hm * sigma[packed_index(nx, j, i)];
                }
            }
        }
        cost * gk
    }
}

/// What a [`StageEval`] evaluates.
#[derive(Debug, Clone, Copy)]
enum Kind<'a> {
    Rows,
    Objective,
    /// `obj_factor * objective + weights' rows` (all rows).
    Lagrangian {
        obj_factor: f64,
        weights: &'a [f64],
    },
    /// The part of the Lagrangian that is at most linear in `Sigma_k`: objective,
    /// dynamics and covariance rows (`weights` over those rows).
    LagrangianModel {
        obj_factor: f64,
        weights: &'a [f64],
    },
    /// The obstacle rows' part (`weights` over the obstacle rows).
    LagrangianObstacles {
        weights: &'a [f64],
    },
}

/// One stage's functions, of `z_k` (parameters fixed) or of `(z_k, p_k)`.
struct StageEval<'a, F, L, T, H> {
    core: &'a Core<F, L, T, H>,
    k: usize,
    params: &'a [f64],
    with_params: bool,
    kind: Kind<'a>,
}

impl<F, L, T, H> StageEval<'_, F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn nz(&self) -> usize {
        self.core.block_len(self.k)
    }

    fn with_p<S: Scalar, R>(&self, input: &[S], body: impl FnOnce(&[S], &[S]) -> R) -> R {
        let nz = self.nz();
        if self.with_params {
            body(&input[..nz], &input[nz..])
        } else {
            let p: Buf<S> = self.params.iter().map(|&v| S::cst(v)).collect();
            body(input, &p)
        }
    }
}

impl<F, L, T, H> VectorFunction for StageEval<'_, F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn input_dim(&self) -> usize {
        self.nz()
            + if self.with_params {
                self.params.len()
            } else {
                0
            }
    }
    fn output_dim(&self) -> usize {
        self.core.rows_len(self.k)
    }
    fn eval<S: Scalar>(&self, input: &[S], out: &mut [S]) {
        self.with_p(input, |z, p| self.core.stage_rows(self.k, z, p, out));
    }
}

impl<F, L, T, H> ScalarFunction for StageEval<'_, F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    fn input_dim(&self) -> usize {
        VectorFunction::input_dim(self)
    }
    fn eval<S: Scalar>(&self, input: &[S]) -> S {
        self.with_p(input, |z, p| match self.kind {
            Kind::Objective => self.core.stage_objective(self.k, z, p),
            Kind::Rows => S::cst(0.0),
            Kind::Lagrangian {
                obj_factor,
                weights,
            } => {
                let mut acc = self.core.stage_objective(self.k, z, p) * obj_factor;
                let m = self.core.rows_len(self.k);
                let mut rows: Buf<S> = SmallVec::from_elem(S::cst(0.0), m);
                self.core.stage_rows(self.k, z, p, &mut rows);
                for (r, w) in rows.iter().zip(weights) {
                    acc += *r * *w;
                }
                acc
            }
            Kind::LagrangianModel {
                obj_factor,
                weights,
            } => {
                let mut acc = self.core.stage_objective(self.k, z, p) * obj_factor;
                let m = self.core.rows_len(self.k) - self.core.layout.nh;
                let mut rows: Buf<S> = SmallVec::from_elem(S::cst(0.0), m);
                self.core.model_rows(self.k, z, p, &mut rows);
                for (r, w) in rows.iter().zip(weights) {
                    acc += *r * *w;
                }
                acc
            }
            Kind::LagrangianObstacles { weights } => {
                let nh = self.core.layout.nh;
                let mut rows: Buf<S> = SmallVec::from_elem(S::cst(0.0), nh);
                self.core.obstacle_rows(self.k, z, p, &mut rows);
                let mut acc = S::cst(0.0);
                for (r, w) in rows.iter().zip(weights) {
                    acc += *r * *w;
                }
                acc
            }
        })
    }
}

/// Derivatives of one stage's Lagrangian piece in `(z_k, p_k)`, for sensitivities.
#[derive(Debug, Clone, PartialEq)]
pub struct StageParameterDerivatives {
    /// Global variable indices of `z_k`.
    pub block: Vec<usize>,
    /// For each entry of `p_k`, its index in `theta` (or `None` if the stage does not use
    /// it).
    pub theta_index: Vec<Option<usize>>,
    /// Gradient of the stage Lagrangian in `(z_k, p_k)`.
    pub gradient: Vec<f64>,
    /// Hessian of the stage Lagrangian in `(z_k, p_k)`, full, row-major.
    pub hessian: Vec<f64>,
    /// Jacobian of the stage's nonlinear rows in `(z_k, p_k)`, row-major; row `i` is
    /// constraint row `rows_offset + i`.
    pub rows_jacobian: Vec<f64>,
    /// First constraint row of the stage's nonlinear rows.
    pub rows_offset: usize,
}

impl<F, L, T, H> RobustOcp<F, L, T, H>
where
    F: Dynamics,
    L: StageCost,
    T: TerminalCost,
    H: InequalityConstraints,
{
    /// Builds the OCP's structure for `model` and `config`. Call
    /// [`RobustOcp::set_problem`] and [`RobustOcp::set_theta`] before solving (the state,
    /// the reference window and `theta` start at zero).
    ///
    /// # Errors
    /// [`OcpError::InvalidOption`] for a bad configuration.
    pub fn new(model: OcpModel<F, L, T, H>, config: OcpConfig) -> Result<Self, OcpError> {
        let dims = model.dynamics.dims();
        let (nx, nu, nd) = (dims.nx, dims.nu, dims.nd);
        let nh = model.constraints.count();
        config.validate(nx, nu, nh)?;
        let n = config.horizon;
        let layout = Layout::new(nx, nu, nd, nh, n, config.scheme == Scheme::Robust);
        let blocks: Vec<Vec<usize>> = layout
            .variables
            .iter()
            .map(|v| {
                let mut b: Vec<usize> = (v.x..v.x + nx).collect();
                if v.has_u {
                    b.extend(v.u..v.u + nu);
                }
                if v.has_sigma {
                    b.extend(v.sigma..v.sigma + layout.ns);
                }
                b
            })
            .collect();
        let discounts = (0..=n).map(|k| config.discount.powi(k as i32)).collect();
        let theta = vec![0.0; layout.theta.len()];
        let gains = match &config.feedback {
            FeedbackGain::Constant(k) => k.repeat(n),
            _ => vec![0.0; n * nu * nx],
        };
        let core = Core {
            model,
            config,
            state: vec![0.0; nx],
            action: None,
            x_ref: vec![0.0; (n + 1) * nx],
            u_ref: vec![0.0; n * nu],
            gains,
            cost_hessians: vec![0.0; n * nx * nx],
            theta,
            blocks,
            discounts,
            layout,
            patterns: Vec::new(),
        };
        let max_block = core.blocks.iter().map(Vec::len).max().unwrap_or(0);
        let max_rows = nh + nx + core.layout.ns;
        let po = StageParameters::new(nx, nd);
        let zp = max_block + po.len;
        let scratch = Scratch {
            work: Work::new(nx, nu, nd, nh, n + 1),
            jac: vec![0.0; max_rows * zp],
            hess: vec![0.0; zp * zp],
            #[cfg(feature = "test-support")]
            hess2: vec![0.0; zp * zp],
            grad: vec![0.0; zp],
            rows: vec![0.0; max_rows],
        };
        let mut ocp = Self {
            core,
            scratch,
            jac_rows: Vec::new(),
            jac_cols: Vec::new(),
            hess_rows: Vec::new(),
            hess_cols: Vec::new(),
        };
        ocp.probe_sparsity(true);
        ocp.build_structures();
        Ok(ocp)
    }

    /// The layout of variables, rows and parameters.
    pub fn layout(&self) -> &Layout {
        &self.core.layout
    }

    /// The configuration.
    pub fn config(&self) -> &OcpConfig {
        &self.core.config
    }

    /// The model.
    pub fn model(&self) -> &OcpModel<F, L, T, H> {
        &self.core.model
    }

    /// The feedback gains `K_0..K_{N-1}` (each `nu x nx` row-major) of the current call.
    pub fn gains(&self) -> &[f64] {
        &self.core.gains
    }

    /// The current `theta`.
    pub fn theta(&self) -> &[f64] {
        &self.core.theta
    }

    /// The current state `s`.
    pub fn state(&self) -> &[f64] {
        &self.core.state
    }

    /// Sets the state `s` and the reference window: `x_ref` holds `N + 1` states,
    /// `u_ref` `N` inputs (row by row). Recomputes the LQR gains and the cost Hessians.
    ///
    /// # Errors
    /// [`OcpError::DimensionMismatch`] or [`OcpError::InvalidData`] (non-finite values, or
    /// a Riccati recursion that lost definiteness).
    pub fn set_problem(
        &mut self,
        state: &[f64],
        x_ref: &[f64],
        u_ref: &[f64],
    ) -> Result<(), OcpError> {
        let l = &self.core.layout;
        let (nx, nu, n) = (l.nx, l.nu, l.horizon);
        check_len("state", state, nx)?;
        check_len("x_ref", x_ref, (n + 1) * nx)?;
        check_len("u_ref", u_ref, n * nu)?;
        for (what, v) in [("state", state), ("x_ref", x_ref), ("u_ref", u_ref)] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(OcpError::InvalidData {
                    what,
                    reason: "must be finite".into(),
                });
            }
        }
        let c = &mut self.core;
        c.state.copy_from_slice(state);
        c.x_ref.copy_from_slice(x_ref);
        c.u_ref.copy_from_slice(u_ref);
        if let FeedbackGain::Lqr {
            state_weights,
            input_weights,
            terminal_weights,
        } = &c.config.feedback
            && !lqr_gains(
                &c.model.dynamics,
                n,
                x_ref,
                u_ref,
                state_weights,
                input_weights,
                terminal_weights,
                &mut c.gains,
            )
        {
            return Err(OcpError::InvalidData {
                what: "x_ref",
                reason: "the LQR recursion lost positive definiteness".into(),
            });
        }
        let nz = nx + nu;
        let (mut g, mut h) = (vec![0.0; nz], vec![0.0; nz * nz]);
        for k in 0..n {
            let z: Vec<f64> = x_ref[k * nx..(k + 1) * nx]
                .iter()
                .chain(&u_ref[k * nu..(k + 1) * nu])
                .copied()
                .collect();
            let f = StageCostFn {
                cost: &c.model.stage_cost,
                x_ref: &x_ref[k * nx..(k + 1) * nx],
                u_ref: &u_ref[k * nu..(k + 1) * nu],
            };
            hessian(&f, z.as_slice(), &mut g, &mut h);
            for i in 0..nx {
                for j in 0..nx {
                    c.cost_hessians[k * nx * nx + i * nx + j] = h[i * nz + j];
                }
            }
        }
        Ok(())
    }

    /// Fixes `u_0 = a` (the NLP of `Q(s, a)`), or frees it (`V(s)`) with `None`.
    ///
    /// # Errors
    /// A wrong length, a non-finite entry or an action outside the input bounds.
    pub fn set_action(&mut self, action: Option<&[f64]>) -> Result<(), OcpError> {
        let nu = self.core.layout.nu;
        if let Some(a) = action {
            check_len("action", a, nu)?;
            let cfg = &self.core.config;
            for i in 0..nu {
                if !(a[i].is_finite() && a[i] >= cfg.input_lower[i] && a[i] <= cfg.input_upper[i]) {
                    return Err(OcpError::InvalidData {
                        what: "action",
                        reason: format!(
                            "entry {i} = {:e} lies outside the input bounds [{}, {}]",
                            a[i], cfg.input_lower[i], cfg.input_upper[i]
                        ),
                    });
                }
            }
        }
        self.core.action = action.map(<[f64]>::to_vec);
        Ok(())
    }

    /// The fixed action of `Q(s, a)`, if any.
    pub fn action(&self) -> Option<&[f64]> {
        self.core.action.as_deref()
    }

    /// Sets `theta` (canonical order).
    ///
    /// # Errors
    /// A wrong length, a non-finite entry or a negative `sigma_k`.
    pub fn set_theta(&mut self, theta: &[f64]) -> Result<(), OcpError> {
        let tl = self.core.layout.theta;
        check_len("theta", theta, tl.len())?;
        if let Some(i) = theta.iter().position(|v| !v.is_finite()) {
            return Err(OcpError::InvalidData {
                what: "theta",
                reason: format!("entry {i} ({}) is not finite", tl.name(i)),
            });
        }
        for k in 1..=tl.horizon {
            if theta[tl.sigma(k)] < 0.0 {
                return Err(OcpError::InvalidData {
                    what: "theta",
                    reason: format!("sigma_{k} = {} is negative", theta[tl.sigma(k)]),
                });
            }
        }
        self.core.theta.copy_from_slice(theta);
        Ok(())
    }

    /// Sets `eps` of the guarded root `sqrt(q + eps)` (the NLP's structure does not
    /// change, so a solver workspace stays valid). A continuation in `eps` solves the
    /// NLP with a larger `eps` first and warm-starts the next from it (the last rung of
    /// the robot's one-off solves, `docs/ocp.md`).
    ///
    /// # Errors
    /// [`OcpError::InvalidOption`] for an `eps` that is not positive and finite.
    pub fn set_sqrt_eps(&mut self, eps: f64) -> Result<(), OcpError> {
        if !(eps.is_finite() && eps > 0.0) {
            return Err(OcpError::InvalidOption {
                field: "sqrt_eps",
                reason: format!("must be positive, got {eps}"),
            });
        }
        self.core.config.sqrt_eps = eps;
        Ok(())
    }

    /// The gradient of stage `k`'s Lagrangian piece in `(z_k, p_k)` at `(x, lambda)` (the
    /// `hessian` and `rows_jacobian` fields are left empty): enough for `dL/dtheta`.
    pub fn stage_parameter_gradient(
        &self,
        k: usize,
        x: &[f64],
        lambda: &[f64],
    ) -> StageParameterDerivatives {
        self.stage_derivatives(k, x, lambda, false)
    }

    /// Derivatives of stage `k`'s Lagrangian piece and rows in `(z_k, p_k)` at the primal
    /// point `x` with multipliers `lambda` and objective factor 1 (for sensitivities).
    pub fn stage_parameter_derivatives(
        &self,
        k: usize,
        x: &[f64],
        lambda: &[f64],
    ) -> StageParameterDerivatives {
        self.stage_derivatives(k, x, lambda, true)
    }

    fn stage_derivatives(
        &self,
        k: usize,
        x: &[f64],
        lambda: &[f64],
        second_order: bool,
    ) -> StageParameterDerivatives {
        let c = &self.core;
        let l = &c.layout;
        let (nx, nd) = (l.nx, l.nd);
        let po = StageParameters::new(nx, nd);
        let mut p = Buf::new();
        c.stage_params(k, &mut p);
        let block = c.blocks[k].clone();
        let nz = block.len();
        let mut zp: Vec<f64> = block.iter().map(|&i| x[i]).collect();
        zp.extend_from_slice(&p);
        let mut theta_index = vec![None; po.len];
        c.stage_theta_index(k, &mut theta_index);
        let rows_len = c.rows_len(k);
        let rows_offset = l.rows[k].obstacles;
        let weights = &lambda[rows_offset..rows_offset + rows_len];
        let f = StageEval {
            core: c,
            k,
            params: &p,
            with_params: true,
            kind: Kind::Lagrangian {
                obj_factor: 1.0,
                weights,
            },
        };
        let dim = nz + po.len;
        let mut g = vec![0.0; dim];
        let (mut h, mut jac) = (Vec::new(), Vec::new());
        if second_order {
            h = vec![0.0; dim * dim];
            let pat = &c.patterns[k];
            // Only the blocks with a parameter (L_z,theta and L_theta,theta) are needed.
            hessian_masked(&f, zp.as_slice(), &mut g, &mut h, |i, j| {
                j >= nz && pat.param_hessian_mask[i * dim + j]
            });
            // The masked Hessian skips the diagonal of inputs that enter linearly (M,
            // Lambda): the gradient takes its own passes.
            gradient(&f, zp.as_slice(), &mut g);
            let rows_f = StageEval {
                kind: Kind::Rows,
                ..f
            };
            let mut v = vec![0.0; rows_len];
            jac = vec![0.0; rows_len * dim];
            jacobian_masked(&rows_f, zp.as_slice(), &mut v, &mut jac, |j| {
                pat.param_columns[j]
            });
        } else {
            gradient(&f, zp.as_slice(), &mut g);
        }
        StageParameterDerivatives {
            block,
            theta_index,
            gradient: g,
            hessian: h,
            rows_jacobian: jac,
            rows_offset,
        }
    }

    /// Objective gradient with respect to `theta` at `x` (the slack and tracking terms do
    /// not depend on `theta`; `M` enters through `phi`).
    fn check_x(&self, x: &[f64]) -> EvalResult<()> {
        if x.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(EvalError)
        }
    }
}

/// Marks the exactly-non-zero entries of `values` in `mask`.
fn mark(mask: &mut [bool], values: &[f64]) {
    for (m, v) in mask.iter_mut().zip(values) {
        *m |= *v != 0.0;
    }
}

fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), OcpError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(OcpError::DimensionMismatch {
            what,
            expected,
            got: v.len(),
        })
    }
}

fn finite_or_err(values: &[f64]) -> EvalResult<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(EvalError)
    }
}
