//! Where each variable, constraint row and parameter of the OCP lives.
//!
//! **Variables**, stage-major so that the KKT matrix is banded: for `k = 0..N`,
//!
//! ```text
//!   [ x_k (nx) | u_k (nu, k < N) | Sigma_k (nx(nx+1)/2 packed, robust and k >= 1) | zeta_k (nh) ]
//! ```
//!
//! **Constraint rows**, stage-major too: for `k = 0..N`,
//!
//! ```text
//!   k = 0 only:  x_0 - s = 0                                   (nx, equality)
//!   obstacles:   h(x_k, u_k) + m(sigma_k) r(b' Sigma_k b) - zeta_k <= 0
//!                (nh; at k = 0, and in the nominal scheme, without the margin)
//!   k < N:       x_{k+1} - f(x_k, u_k, dbar_k) = 0             (nx)
//!   k < N:       Sigma_{k+1} - (A_k Sigma_k A_k' + B_k Lambda B_k') = 0  (robust)
//! ```
//!
//! **Parameters** `theta` in the canonical order
//! `[M (nx x nx row-major) | dbar_0..dbar_{N-1} (nd each) | Lambda packed | sigma_1..sigma_N]`
//! (75 entries for the robot with `N = 15`), see [`ThetaLayout`]; each stage's functions
//! take theirs as `p_k = (dbar_k, Lambda, sigma_k, M)`, see [`StageParameters`].

use rnmpc_model::covariance::packed_len;

use crate::nlp::Stages;

/// Offsets of the canonical parameter vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ThetaLayout {
    /// States.
    pub nx: usize,
    /// Disturbances.
    pub nd: usize,
    /// Horizon.
    pub horizon: usize,
}

impl ThetaLayout {
    /// Total length `nx^2 + N nd + nd(nd+1)/2 + N`.
    pub fn len(&self) -> usize {
        self.nx * self.nx + self.horizon * self.nd + packed_len(self.nd) + self.horizon
    }

    /// Always false (a layout has at least `M`).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Offset of `M` (row-major).
    pub fn m(&self) -> usize {
        0
    }

    /// Offset of `dbar_k`, `k < N`.
    pub fn dbar(&self, k: usize) -> usize {
        self.nx * self.nx + k * self.nd
    }

    /// Offset of packed `Lambda`.
    pub fn lambda(&self) -> usize {
        self.nx * self.nx + self.horizon * self.nd
    }

    /// Offset of `sigma_k`, `1 <= k <= N`.
    pub fn sigma(&self, k: usize) -> usize {
        debug_assert!(k >= 1 && k <= self.horizon);
        self.lambda() + packed_len(self.nd) + k - 1
    }

    /// A name of entry `i` without commas or spaces, for CSV headers and reports:
    /// `M_0_1` (row, column), `dbar_3_2` (stage, component), `Lambda_1_2` (0-based row,
    /// column of the upper triangle), `sigma_7` (stage, 1-based).
    pub fn name(&self, i: usize) -> String {
        if i < self.dbar(0) {
            return format!("M_{}_{}", i / self.nx, i % self.nx);
        }
        if i < self.lambda() {
            let j = i - self.dbar(0);
            return format!("dbar_{}_{}", j / self.nd, j % self.nd);
        }
        if i < self.lambda() + packed_len(self.nd) {
            let mut p = i - self.lambda();
            for r in 0..self.nd {
                let row = self.nd - r;
                if p < row {
                    return format!("Lambda_{}_{}", r, r + p);
                }
                p -= row;
            }
        }
        format!("sigma_{}", i - self.lambda() - packed_len(self.nd) + 1)
    }
}

/// Offsets of one stage's parameter vector `p_k = (dbar_k (nd), Lambda packed, sigma_k,
/// M (nx^2 row-major))`, the order in which the stage functions take them (the
/// transcription gathers `p_k` from the canonical `theta` of [`ThetaLayout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageParameters {
    /// Offset of `dbar_k`.
    pub dbar: usize,
    /// Offset of packed `Lambda`.
    pub lambda: usize,
    /// Offset of `sigma_k`.
    pub sigma: usize,
    /// Offset of `M`.
    pub m: usize,
    /// Length of `p_k`.
    pub len: usize,
}

impl StageParameters {
    /// The offsets for `nx` states and `nd` disturbances.
    pub fn new(nx: usize, nd: usize) -> Self {
        let lambda = nd;
        let sigma = lambda + packed_len(nd);
        let m = sigma + 1;
        Self {
            dbar: 0,
            lambda,
            sigma,
            m,
            len: m + nx * nx,
        }
    }
}

/// Offsets of one stage's variables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageVariables {
    /// Offset of `x_k`.
    pub x: usize,
    /// Offset of `u_k` (meaningful for `k < N`).
    pub u: usize,
    /// Offset of packed `Sigma_k` (meaningful when [`StageVariables::has_sigma`]).
    pub sigma: usize,
    /// Offset of `zeta_k`.
    pub zeta: usize,
    /// Whether `u_k` exists.
    pub has_u: bool,
    /// Whether `Sigma_k` exists.
    pub has_sigma: bool,
}

impl StageVariables {
    /// Length of the stage's smooth block `z_k = (x_k, u_k, Sigma_k)`.
    pub fn block_len(&self, nx: usize, nu: usize, ns: usize) -> usize {
        nx + if self.has_u { nu } else { 0 } + if self.has_sigma { ns } else { 0 }
    }
}

/// Offsets of one stage's constraint rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageRows {
    /// Offset of the initial-state rows (stage 0 only).
    pub initial: usize,
    /// Offset of the obstacle rows.
    pub obstacles: usize,
    /// Offset of the dynamics rows (`k < N`).
    pub dynamics: usize,
    /// Offset of the covariance rows (`k < N`, robust).
    pub covariance: usize,
}

/// The whole layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// States.
    pub nx: usize,
    /// Inputs.
    pub nu: usize,
    /// Disturbances.
    pub nd: usize,
    /// Constraint rows of `h` per stage.
    pub nh: usize,
    /// Packed covariance length `nx(nx+1)/2` (0 in the nominal scheme).
    pub ns: usize,
    /// Horizon.
    pub horizon: usize,
    /// Per-stage variable offsets, `k = 0..=N`.
    pub variables: Vec<StageVariables>,
    /// Per-stage row offsets, `k = 0..=N`.
    pub rows: Vec<StageRows>,
    /// Number of variables.
    pub n: usize,
    /// Number of rows.
    pub m: usize,
    /// Parameter layout.
    pub theta: ThetaLayout,
}

impl Layout {
    /// The stages of the NLP's variables and rows ([`crate::nlp::Nlp::stages`]):
    /// `x_k, u_k, Sigma_k, zeta_k` and the obstacle rows of stage `k` in stage `k`, the
    /// initial-state rows in stage 0, and the dynamics and covariance rows of stage `k`,
    /// which define `x_{k+1}` and `Sigma_{k+1}`, in stage `k + 1`. Every Jacobian and
    /// Hessian entry then joins one stage or two adjacent ones.
    pub fn stages(&self) -> Stages {
        let mut variable = vec![0; self.n];
        for (k, v) in self.variables.iter().enumerate() {
            let end = self.variables.get(k + 1).map_or(self.n, |next| next.x);
            variable[v.x..end].fill(k);
        }
        let mut constraint = vec![0; self.m];
        for (k, r) in self.rows.iter().enumerate() {
            constraint[r.obstacles..r.obstacles + self.nh].fill(k);
            if k < self.horizon {
                constraint[r.dynamics..r.dynamics + self.nx].fill(k + 1);
                if self.robust() {
                    constraint[r.covariance..r.covariance + self.ns].fill(k + 1);
                }
            }
        }
        // the initial-state rows (before stage 0's obstacles) stay in stage 0
        Stages {
            variable,
            constraint,
        }
    }

    /// The layout for the given dimensions; `robust` adds the covariance variables.
    pub fn new(nx: usize, nu: usize, nd: usize, nh: usize, horizon: usize, robust: bool) -> Self {
        let ns = if robust { packed_len(nx) } else { 0 };
        let mut variables = Vec::with_capacity(horizon + 1);
        let mut rows = Vec::with_capacity(horizon + 1);
        let (mut n, mut m) = (0, 0);
        for k in 0..=horizon {
            let has_u = k < horizon;
            let has_sigma = robust && k >= 1;
            let x = n;
            n += nx;
            let u = n;
            if has_u {
                n += nu;
            }
            let sigma = n;
            if has_sigma {
                n += ns;
            }
            let zeta = n;
            n += nh;
            variables.push(StageVariables {
                x,
                u,
                sigma,
                zeta,
                has_u,
                has_sigma,
            });
            let initial = m;
            if k == 0 {
                m += nx;
            }
            let obstacles = m;
            m += nh;
            let dynamics = m;
            if k < horizon {
                m += nx;
            }
            let covariance = m;
            if k < horizon {
                m += ns;
            }
            rows.push(StageRows {
                initial,
                obstacles,
                dynamics,
                covariance,
            });
        }
        Self {
            nx,
            nu,
            nd,
            nh,
            ns,
            horizon,
            variables,
            rows,
            n,
            m,
            theta: ThetaLayout { nx, nd, horizon },
        }
    }

    /// Whether the covariance variables exist.
    pub fn robust(&self) -> bool {
        self.ns > 0
    }

    /// `u_k` of a primal vector.
    pub fn input<'a>(&self, x: &'a [f64], k: usize) -> &'a [f64] {
        let v = &self.variables[k];
        &x[v.u..v.u + self.nu]
    }

    /// `x_k` of a primal vector.
    pub fn state<'a>(&self, x: &'a [f64], k: usize) -> &'a [f64] {
        let v = &self.variables[k];
        &x[v.x..v.x + self.nx]
    }

    /// Packed `Sigma_k` of a primal vector (`k >= 1`, robust).
    pub fn sigma<'a>(&self, x: &'a [f64], k: usize) -> &'a [f64] {
        let v = &self.variables[k];
        &x[v.sigma..v.sigma + self.ns]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_robot_layout_has_the_spec_sizes() {
        let l = Layout::new(3, 2, 3, 3, 15, true);
        assert_eq!(l.theta.len(), 75);
        assert_eq!(l.theta.lambda(), 54);
        assert_eq!(l.theta.sigma(1), 60);
        assert_eq!(l.theta.sigma(15), 74);
        assert_eq!(l.theta.name(1), "M_0_1");
        assert_eq!(l.theta.name(9 + 3 * 4 + 2), "dbar_4_2");
        assert_eq!(l.theta.name(54), "Lambda_0_0");
        assert_eq!(l.theta.name(58), "Lambda_1_2");
        assert_eq!(l.theta.name(74), "sigma_15");
        // x_0 u_0 zeta_0 | 14 x (x u Sigma zeta) | x_N Sigma_N zeta_N
        assert_eq!(l.n, 8 + 14 * 14 + 12);
        // x_0 = s | 16 obstacle blocks | 15 x (dynamics + covariance)
        assert_eq!(l.m, 3 + 16 * 3 + 15 * 9);
        let nominal = Layout::new(3, 2, 3, 3, 15, false);
        assert_eq!(nominal.n, 15 * 8 + 6);
        assert_eq!(nominal.m, 3 + 16 * 3 + 15 * 3);
        // Stage-major: every stage's variables follow the previous stage's.
        for w in l.variables.windows(2) {
            assert!(w[1].x == w[0].zeta + 3);
        }
    }
}
