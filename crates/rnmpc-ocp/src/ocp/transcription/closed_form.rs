//! Closed-form first and second derivatives of one stage's rows and Lagrangian, for the
//! solver's Jacobian and Hessian. The AD of the parent module stays the reference (the
//! tests compare the two to rounding) and serves the sensitivities.
//!
//! Notation for stage `k`: `y = (x_k, u_k)` (`u_k` only where it is a variable),
//! `S = Sigma_k` (symmetric, packed entries `sigma_pr`, `p <= r`), the closed-loop
//! Jacobians `A = df/dx - df/du K_k`, `B = df/dd`, and subscripts for derivatives in `y`:
//! `A_a = dA/dy_a`, `A_ac = d2A/dy_a dy_c`. Only the *model's* Jacobians are
//! differentiated, by forward AD on [`Dynamics::jacobians`] and
//! [`InequalityConstraints::jacobians`], and only along the directions they depend on
//! (the unicycle's `A`, `B` depend on `psi, v, omega`; the ellipses' gradients on
//! `px, py`: found by the sparsity probe). Everything else is assembled here.
//!
//! **Covariance rows** `-c`, `c = A S A' + B Lambda B'`, with multipliers `w` and `N` the
//! symmetric matrix of `w` (`N_pp = w_pp`, `N_pr = N_rp = w_pr / 2`, so that
//! `w' c = tr(N c)`):
//!
//! ```text
//! dc/dy_a          = A_a S A' + A S A_a' + B_a Lambda B' + B Lambda B_a'
//! d2(w'c)/dy_a dy_c = 2 tr(N A_ac S A') + 2 tr(N A_a S A_c')
//!                   + 2 tr(N B_ac Lambda B') + 2 tr(N B_a Lambda B_c')
//! d2(w'c)/dy_a dsigma_pr = G_a,pr (p = r),  2 G_a,pr (p < r),   G_a = A_a' N A + A' N A_a
//! ```
//!
//! and no `Sigma`-`Sigma` block (linear in `Sigma`). **Dynamics rows** `-f`:
//! `-df/dy = -(df/dx, df/du)`, second derivatives `f_ac` from the same AD passes.
//!
//! **Obstacle rows** `h_j(x, u) + m r(q_j)`, `q_j = b_j' S b_j`,
//! `b_j = (dh_j/dx - dh_j/du K_k)'` (no margin at `k = 0` and in the nominal scheme):
//!
//! ```text
//! q_a  = 2 b' S b_a,                q_pr   = b_p b_r (x2 for p < r)
//! q_ac = 2 (b_a' S b_c + b' S b_ac), q_a,pr = (b_a,p b_r + b_p b_a,r) (x2 for p < r)
//! d row = dh + m r'(q) dq,          d2 row = d2h + m (r''(q) dq dq' + r'(q) d2q)
//! ```
//!
//! with the guarded root `r(q) = sqrt(q + eps)`: `r' = 1 / (2 r)`,
//! `r'' = -1 / (4 r^3)`; for `q < 0`, `r = sqrt(eps) exp(q / (2 eps))`: `r' = r / (2 eps)`,
//! `r'' = r / (4 eps^2)`.
//!
//! This file holds the model's derivatives along the directions (jet or dual-number
//! passes, cached per stage, in [`Work`]) and the small dense kernels; the formulas above
//! are assembled in `stage`.

use num_dual::{Dual64, HyperDual64};
use rnmpc_model::covariance::{packed_index, packed_len, unpack_symmetric as unpack};
use rnmpc_model::jet::Jet;
use rnmpc_model::{Dynamics, InequalityConstraints, Scalar, StageCost, TerminalCost};
use smallvec::SmallVec;

use super::{Buf, Core};
use crate::ocp::layout::StageParameters;

/// A few constants of a generic scalar type (a stage's `dbar`, a held input): a small
/// inline capacity, since the buffer is built in every AD pass.
type Small<T> = SmallVec<[T; 8]>;

/// A function of `y` whose directional derivatives are needed: one model's Jacobians.
trait YFunction {
    /// Number of outputs.
    fn len(&self) -> usize;
    /// The outputs at `y`.
    fn eval<S: Scalar>(&self, y: &[S], out: &mut [S]);
    /// The outputs on jets (one pass for all directions), if the model provides them
    /// (`false` otherwise, and nothing written).
    fn eval_jet<const N: usize>(&self, y: &[Jet<N>], out: &mut [Jet<N>]) -> bool;
    /// Appends the inputs other than `y` that the outputs depend on (the cache key of
    /// [`Work::derivatives`] is `y` and these).
    fn extra_inputs(&self, key: &mut Vec<f64>);
}

/// `[f | df/dx | df/du | df/dd]` of stage `k` as a function of `y = (x_k, u_k)`.
struct DynamicsOutputs<'a, F, L, T, H> {
    core: &'a Core<F, L, T, H>,
    d: &'a [f64],
}

impl<F: Dynamics, L, T, H> YFunction for DynamicsOutputs<'_, F, L, T, H> {
    fn len(&self) -> usize {
        let (nx, nu, nd) = (
            self.core.layout.nx,
            self.core.layout.nu,
            self.core.layout.nd,
        );
        nx * (1 + nx + nu + nd)
    }
    fn eval<S: Scalar>(&self, y: &[S], out: &mut [S]) {
        let (nx, nu) = (self.core.layout.nx, self.core.layout.nu);
        let d: Small<S> = self.d.iter().map(|&v| S::cst(v)).collect();
        let (xn, jx, ju, jd) = split_model_outputs(out, nx, nu);
        self.core
            .model
            .dynamics
            .jacobians(&y[..nx], &y[nx..nx + nu], &d, xn, jx, ju, jd);
    }
    fn eval_jet<const N: usize>(&self, y: &[Jet<N>], out: &mut [Jet<N>]) -> bool {
        let (nx, nu) = (self.core.layout.nx, self.core.layout.nu);
        let d: Small<Jet<N>> = self.d.iter().map(|&v| Jet::cst(v)).collect();
        let (xn, jx, ju, jd) = split_model_outputs(out, nx, nu);
        self.core
            .model
            .dynamics
            .jacobians_jet(&y[..nx], &y[nx..nx + nu], &d, xn, jx, ju, jd)
    }
    fn extra_inputs(&self, key: &mut Vec<f64>) {
        key.extend_from_slice(self.d);
    }
}

/// `[h | dh/dx | dh/du]` of stage `k` as a function of `y` (at `k = N` of `x_N`, with the
/// terminal input `u_ref_{N-1}` held).
struct ConstraintOutputs<'a, F, L, T, H> {
    core: &'a Core<F, L, T, H>,
    k: usize,
}

impl<F, L, T, H: InequalityConstraints> YFunction for ConstraintOutputs<'_, F, L, T, H> {
    fn len(&self) -> usize {
        let l = &self.core.layout;
        l.nh * (1 + l.nx + l.nu)
    }
    fn eval<S: Scalar>(&self, y: &[S], out: &mut [S]) {
        let l = &self.core.layout;
        let (nx, nu, nh) = (l.nx, l.nu, l.nh);
        let u: Small<S> = if self.k < l.horizon {
            y[nx..nx + nu].iter().copied().collect()
        } else {
            let n = l.horizon;
            self.core.u_ref[(n - 1) * nu..n * nu]
                .iter()
                .map(|&c| S::cst(c))
                .collect()
        };
        let (h, rest) = out.split_at_mut(nh);
        let (hx, hu) = rest.split_at_mut(nh * nx);
        self.core
            .model
            .constraints
            .jacobians(&y[..nx], &u, h, hx, hu);
    }
    fn eval_jet<const N: usize>(&self, y: &[Jet<N>], out: &mut [Jet<N>]) -> bool {
        let l = &self.core.layout;
        let (nx, nu, nh) = (l.nx, l.nu, l.nh);
        let u: Small<Jet<N>> = if self.k < l.horizon {
            y[nx..nx + nu].iter().copied().collect()
        } else {
            self.held_input().iter().map(|&c| Jet::cst(c)).collect()
        };
        let (h, rest) = out.split_at_mut(nh);
        let (hx, hu) = rest.split_at_mut(nh * nx);
        self.core
            .model
            .constraints
            .jacobians_jet(&y[..nx], &u, h, hx, hu)
    }
    fn extra_inputs(&self, key: &mut Vec<f64>) {
        if self.k >= self.core.layout.horizon {
            key.extend_from_slice(self.held_input());
        }
    }
}

impl<F, L, T, H> ConstraintOutputs<'_, F, L, T, H> {
    /// The terminal input `u_ref_{N-1}` that `h(x_N, u)` is evaluated with.
    fn held_input(&self) -> &[f64] {
        let (n, nu) = (self.core.layout.horizon, self.core.layout.nu);
        &self.core.u_ref[(n - 1) * nu..n * nu]
    }
}

/// Scratch of the closed-form derivatives, allocated once for the model's dimensions.
#[derive(Debug, Clone, Default)]
pub(super) struct Work {
    // AD passes: inputs and outputs in `Dual64` / `HyperDual64`
    y1: Vec<Dual64>,
    o1: Vec<Dual64>,
    y2: Vec<HyperDual64>,
    o2: Vec<HyperDual64>,
    /// The outputs in `f64`, their first derivatives along the directions
    /// (`d1[i * len + o]`) and second derivatives (`d2[packed_index(s, i, j) * len + o]`).
    out: Vec<f64>,
    d1: Vec<f64>,
    d2: Vec<f64>,
    // model: A, B and their derivatives along the directions and pairs
    a: Vec<f64>,
    b: Vec<f64>,
    aa: Vec<f64>,
    ba: Vec<f64>,
    /// Weights of the raw model outputs' second derivatives in the Hessian.
    wv: Vec<f64>,
    // full S, Lambda, N and products
    sig: Vec<f64>,
    lam: Vec<f64>,
    nm: Vec<f64>,
    sat: Vec<f64>,
    lbt: Vec<f64>,
    t: Vec<f64>,
    u: Vec<f64>,
    na: Vec<f64>,
    pa: Vec<f64>,
    qa: Vec<f64>,
    m1: Vec<f64>,
    m2: Vec<f64>,
    // obstacles: b_j, S b_j, b_j along the directions and pairs, q_j along the directions
    bv: Vec<f64>,
    sbv: Vec<f64>,
    bva: Vec<f64>,
    bvac: Vec<f64>,
    qv: Vec<f64>,
    sba: Vec<f64>,
    // jet passes for 1 to 4 directions
    j1: JetBufs<1>,
    j2: JetBufs<2>,
    j3: JetBufs<3>,
    j4: JetBufs<4>,
    /// The last derivatives of each stage's two functions (slot `2 k` the constraints',
    /// `2 k + 1` the dynamics'), and the key they were computed for.
    cache: Vec<Cached>,
    key: Vec<f64>,
}

/// Inputs and outputs of one jet pass in `N` directions.
#[derive(Debug, Clone, Default)]
struct JetBufs<const N: usize> {
    y: Vec<Jet<N>>,
    o: Vec<Jet<N>>,
}

impl<const N: usize> JetBufs<N> {
    fn new(ny: usize, len: usize) -> Self {
        Self {
            y: vec![Jet::cst(0.0); ny],
            o: vec![Jet::cst(0.0); len],
        }
    }
}

/// One function's derivatives as [`Work::derivatives`] last computed them: `out`, `d1`
/// and (if `second`) `d2` in [`Work`]'s layout (`Work::out`, `d1`, `d2`), for the inputs `key` (`y` and the
/// function's other inputs, compared bit for bit) and the directions `dirs`.
#[derive(Debug, Clone, Default)]
struct Cached {
    valid: bool,
    second: bool,
    key: Vec<f64>,
    dirs: Vec<usize>,
    out: Vec<f64>,
    d1: Vec<f64>,
    d2: Vec<f64>,
}

impl Cached {
    fn new(key: usize, ny: usize, len: usize) -> Self {
        Self {
            valid: false,
            second: false,
            key: Vec::with_capacity(key),
            dirs: Vec::with_capacity(ny),
            out: vec![0.0; len],
            d1: vec![0.0; ny * len],
            d2: vec![0.0; packed_len(ny) * len],
        }
    }
}

/// One jet pass of `g` along `dirs` (`N = dirs.len()`): `out`, `d1` and `d2` in
/// [`Work`]'s layout; `false` if the model has no jet evaluation.
fn jet_pass<const N: usize, G: YFunction>(
    g: &G,
    y: &[f64],
    dirs: &[usize],
    bufs: &mut JetBufs<N>,
    out: &mut [f64],
    d1: &mut [f64],
    d2: &mut [f64],
) -> bool {
    let len = g.len();
    let yj = &mut bufs.y[..y.len()];
    for (j, &v) in yj.iter_mut().zip(y) {
        *j = Jet::cst(v);
    }
    for (i, &a) in dirs.iter().enumerate() {
        yj[a].g[i] = 1.0;
    }
    let oj = &mut bufs.o[..len];
    if !g.eval_jet(yj, oj) {
        return false;
    }
    for (o, v) in oj.iter().enumerate() {
        out[o] = v.re;
        for i in 0..N {
            d1[i * len + o] = v.g[i];
            for j in i..N {
                d2[packed_index(N, i, j) * len + o] = v.h[i][j];
            }
        }
    }
    true
}

impl Work {
    /// Room for a model with `nx, nu, nd` and `nh` constraints, and a cache for
    /// `stages` stages.
    pub fn new(nx: usize, nu: usize, nd: usize, nh: usize, stages: usize) -> Self {
        let ny = nx + nu;
        let np = packed_len(ny);
        let len = (nx * (1 + nx + nu + nd)).max(nh * (1 + nx + nu));
        let key = ny + nd.max(nu);
        let z = |n: usize| vec![0.0; n];
        Self {
            y1: vec![Dual64::from_re(0.0); ny],
            o1: vec![Dual64::from_re(0.0); len],
            y2: vec![HyperDual64::from_re(0.0); ny],
            o2: vec![HyperDual64::from_re(0.0); len],
            out: z(len),
            d1: z(ny * len),
            d2: z(np * len),
            a: z(nx * nx),
            b: z(nx * nd),
            aa: z(ny * nx * nx),
            ba: z(ny * nx * nd),
            wv: z(len),
            sig: z(nx * nx),
            lam: z(nd * nd),
            nm: z(nx * nx),
            sat: z(nx * nx),
            lbt: z(nd * nx),
            t: z(nx * nx),
            u: z(nd * nx),
            na: z(nx * nx),
            pa: z(ny * nx * nx),
            qa: z(ny * nx * nd),
            m1: z(nx * nx.max(nd)),
            m2: z(nx * nx.max(nd)),
            bv: z(nh * nx),
            sbv: z(nh * nx),
            bva: z(nh * ny * nx),
            bvac: z(nh * np * nx),
            qv: z(nh * ny),
            sba: z(nx),
            j1: JetBufs::new(ny, len),
            j2: JetBufs::new(ny, len),
            j3: JetBufs::new(ny, len),
            j4: JetBufs::new(ny, len),
            cache: vec![Cached::new(key, ny, len); 2 * stages],
            key: Vec::with_capacity(key),
        }
    }

    /// `out`, `d1` and, for [`Order::Second`], `d2` of `g` along `dirs` into cache slot
    /// `slot` (read them there, `self.cache[slot]`): kept when the slot holds them for
    /// the same inputs (bit for bit) and directions (the solver evaluates the Jacobian,
    /// then the Hessian at the same point); otherwise computed, by one jet pass when the
    /// model provides jets (which gives the second derivatives too), else by `Dual64`
    /// ([`Order::First`]) or `HyperDual64` passes.
    fn derivatives<G: YFunction>(
        &mut self,
        g: &G,
        y: &[f64],
        dirs: &[usize],
        slot: usize,
        order: Order,
    ) {
        let (len, s) = (g.len(), dirs.len());
        let (n1, n2) = (s * len, packed_len(s) * len);
        self.key.clear();
        self.key.extend_from_slice(y);
        g.extra_inputs(&mut self.key);
        let c = &mut self.cache[slot];
        let hit = c.valid
            && (c.second || order == Order::First)
            && c.dirs == dirs
            && c.key.len() == self.key.len()
            && c.key
                .iter()
                .zip(&self.key)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if hit {
            return;
        }
        let (out, d1, d2) = (&mut c.out, &mut c.d1, &mut c.d2);
        let jet = match s {
            1 => jet_pass(g, y, dirs, &mut self.j1, out, d1, d2),
            2 => jet_pass(g, y, dirs, &mut self.j2, out, d1, d2),
            3 => jet_pass(g, y, dirs, &mut self.j3, out, d1, d2),
            4 => jet_pass(g, y, dirs, &mut self.j4, out, d1, d2),
            _ => false,
        };
        if !jet {
            match order {
                Order::First => self.first_order(g, y, dirs),
                Order::Second => self.second_order(g, y, dirs),
            }
        }
        let c = &mut self.cache[slot];
        if !jet {
            c.out[..len].copy_from_slice(&self.out[..len]);
            c.d1[..n1].copy_from_slice(&self.d1[..n1]);
            if order == Order::Second {
                c.d2[..n2].copy_from_slice(&self.d2[..n2]);
            }
        }
        c.valid = true;
        c.second = jet || order == Order::Second;
        c.key.clear();
        c.key.extend_from_slice(&self.key);
        c.dirs.clear();
        c.dirs.extend_from_slice(dirs);
    }

    /// Values and first derivatives of `g` along `dirs` (one `Dual64` pass each).
    fn first_order<G: YFunction>(&mut self, g: &G, y: &[f64], dirs: &[usize]) {
        let len = g.len();
        g.eval(y, &mut self.out[..len]);
        let yd = &mut self.y1[..y.len()];
        for (d, &v) in yd.iter_mut().zip(y) {
            *d = Dual64::from_re(v);
        }
        let od = &mut self.o1[..len];
        for (i, &a) in dirs.iter().enumerate() {
            yd[a].eps = 1.0;
            g.eval(yd, od);
            yd[a].eps = 0.0;
            for (t, v) in self.d1[i * len..(i + 1) * len].iter_mut().zip(od.iter()) {
                *t = v.eps;
            }
        }
    }

    /// Values, first and second derivatives of `g` along `dirs` (one `HyperDual64`
    /// pass per pair of directions).
    fn second_order<G: YFunction>(&mut self, g: &G, y: &[f64], dirs: &[usize]) {
        let len = g.len();
        let s = dirs.len();
        g.eval(y, &mut self.out[..len]);
        let yd = &mut self.y2[..y.len()];
        for (d, &v) in yd.iter_mut().zip(y) {
            *d = HyperDual64::from_re(v);
        }
        let od = &mut self.o2[..len];
        for i in 0..s {
            for j in i..s {
                yd[dirs[i]].eps1 = 1.0;
                yd[dirs[j]].eps2 = 1.0;
                g.eval(yd, od);
                yd[dirs[i]].eps1 = 0.0;
                yd[dirs[j]].eps2 = 0.0;
                let pij = packed_index(s, i, j);
                for (t, v) in self.d2[pij * len..(pij + 1) * len]
                    .iter_mut()
                    .zip(od.iter())
                {
                    *t = v.eps1eps2;
                }
                if i == j {
                    for (t, v) in self.d1[i * len..(i + 1) * len].iter_mut().zip(od.iter()) {
                        *t = v.eps1;
                    }
                }
            }
        }
    }
}

/// The model's outputs `[f | df/dx | df/du | df/dd]` (row-major blocks) split into
/// `f` (`nx`), `df/dx` (`nx x nx`), `df/du` (`nx x nu`) and the rest, `df/dd`.
pub(super) fn split_model_outputs<T>(
    out: &mut [T],
    nx: usize,
    nu: usize,
) -> (&mut [T], &mut [T], &mut [T], &mut [T]) {
    let (xn, rest) = out.split_at_mut(nx);
    let (jx, rest) = rest.split_at_mut(nx * nx);
    let (ju, jd) = rest.split_at_mut(nx * nu);
    (xn, jx, ju, jd)
}

/// `out = a b` (`m x k` times `k x n`, row-major).
#[inline(always)]
pub(super) fn matmul(m: usize, k: usize, n: usize, a: &[f64], b: &[f64], out: &mut [f64]) {
    // one bounds check per operand: with constant sizes the loops unroll check-free
    let (a, b, out) = (&a[..m * k], &b[..k * n], &mut out[..m * n]);
    for i in 0..m {
        for j in 0..n {
            let mut acc = 0.0;
            for c in 0..k {
                acc += a[i * k + c] * b[c * n + j];
            }
            out[i * n + j] = acc;
        }
    }
}

/// `out = a b'` (`m x k` times (`n x k`)', row-major).
#[inline(always)]
fn matmul_bt(m: usize, k: usize, n: usize, a: &[f64], b: &[f64], out: &mut [f64]) {
    let (a, b, out) = (&a[..m * k], &b[..n * k], &mut out[..m * n]);
    for i in 0..m {
        for j in 0..n {
            let mut acc = 0.0;
            for c in 0..k {
                acc += a[i * k + c] * b[j * k + c];
            }
            out[i * n + j] = acc;
        }
    }
}

/// `sum_ij a_ij b_ij`.
#[inline(always)]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `b_j = dh_j/dx' - K' dh_j/du'` (`with_gain`; else `dh_j/dx'`) of `nh` rows `hx`
/// (`nh x nx`) and `hu` (`nh x nu`) into `dst` (`nh x nx`).
#[inline(always)]
fn feedback_gradients<D: Dims>(
    dims: D,
    nh: usize,
    with_gain: bool,
    gain: &[f64],
    hx: &[f64],
    hu: &[f64],
    dst: &mut [f64],
) {
    let (nx, nu) = (dims.nx(), dims.nu());
    let gain = if with_gain { &gain[..nu * nx] } else { gain };
    for j in 0..nh {
        let (hx, hu, dst) = (
            &hx[j * nx..(j + 1) * nx],
            &hu[j * nu..(j + 1) * nu],
            &mut dst[j * nx..(j + 1) * nx],
        );
        for i in 0..nx {
            let mut v = hx[i];
            if with_gain {
                for c in 0..nu {
                    v -= hu[c] * gain[c * nx + i];
                }
            }
            dst[i] = v;
        }
    }
}

/// `A = df/dx - df/du K` of `jx` (`nx x nx`) and `ju` (`nx x nu`) into `a`.
#[inline(always)]
pub(super) fn closed_loop<D: Dims>(dims: D, gain: &[f64], jx: &[f64], ju: &[f64], a: &mut [f64]) {
    let (nx, nu) = (dims.nx(), dims.nu());
    let (gain, jx, ju, a) = (
        &gain[..nu * nx],
        &jx[..nx * nx],
        &ju[..nx * nu],
        &mut a[..nx * nx],
    );
    for i in 0..nx {
        for j in 0..nx {
            let mut v = jx[i * nx + j];
            for c in 0..nu {
                v -= ju[i * nu + c] * gain[c * nx + j];
            }
            a[i * nx + j] = v;
        }
    }
}

/// `r'(q)`, `r''(q)` of the guarded root.
fn guarded_root_derivatives(q: f64, eps: f64) -> (f64, f64) {
    if q >= 0.0 {
        let r = (q + eps).sqrt();
        (0.5 / r, -0.25 / (r * r * r))
    } else {
        let r = eps.sqrt() * (q / (2.0 * eps)).exp();
        (r / (2.0 * eps), r / (4.0 * eps * eps))
    }
}

/// Multiplicity of the packed entry `(p, r)` in a symmetric quadratic form.
#[inline(always)]
pub(super) fn mult(p: usize, r: usize) -> f64 {
    if p == r { 1.0 } else { 2.0 }
}

/// Adds `v` to the symmetric pair `(a, c)` of a full `nz x nz` matrix.
#[inline(always)]
fn add_sym(hess: &mut [f64], nz: usize, a: usize, c: usize, v: f64) {
    hess[a * nz + c] += v;
    if a != c {
        hess[c * nz + a] += v;
    }
}

// The stage dimensions of the kernels below come from the model
// (`Dynamics::with_dims`): constants for a model that fixes them (the unicycle's
// `FixedDims<3, 2, 3>`, for which the compiler unrolls the small loops and drops most
// bounds checks), run-time values otherwise; the same code serves both.
pub(super) use rnmpc_model::DimsKernel;
pub(super) use rnmpc_model::StageDims as Dims;
#[cfg(test)]
use rnmpc_model::{FixedDims, RuntimeDims};

/// Which derivatives of the stage to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Order {
    First,
    Second,
}

mod stage;
#[cfg(test)]
pub(super) mod tests;
