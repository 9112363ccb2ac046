//! A scalable discretised optimal-control problem with hand-coded sparse derivatives:
//! a unicycle tracking a straight reference past a circular obstacle.
//!
//! State `s = (p_x, p_y, theta)`, input `u = (v, omega)`, step `h`, horizon `N`. The
//! dynamics are integrated by the explicit midpoint-heading rule (exact for constant
//! inputs up to `O(h^3)`),
//!
//! ```text
//!     phi_k       = theta_k + h omega_k / 2
//!     p_x,k+1     = p_x,k + h v_k cos(phi_k)
//!     p_y,k+1     = p_y,k + h v_k sin(phi_k)
//!     theta_k+1   = theta_k + h omega_k,
//! ```
//!
//! and the NLP is
//!
//! ```text
//!     min   sum_{k<N} [ q_p |p_k - r_k|^2 + q_th theta_k^2 + r_v (v_k - v_ref)^2 + r_w omega_k^2 ]
//!             + w_N [ q_p |p_N - r_N|^2 + q_th theta_N^2 ]
//!     s.t.  s_0 - s_init = 0                                   (3 equalities)
//!           s_k+1 - F(s_k, u_k) = 0,            k = 0..N-1     (3 equalities each)
//!           |p_k+1 - o|^2 - rho^2 >= 0,         k = 0..N-1     (obstacle, nonconvex)
//!           v_min <= v_k <= v_max,  |omega_k| <= omega_max,
//! ```
//!
//! with the reference `r_k = (v_ref h k, 0)`, which runs straight through the obstacle
//! (centre `o`, radius `rho`), so the obstacle constraint is active at the solution (at
//! stages 9 and 10, or 10 and 11, passing below the obstacle). An independent local
//! solver (SLSQP, from the same initial point) found these local optima with the default
//! parameters:
//!
//! | `N` | 11 | 12 | 15 | 30 | 60 |
//! | --- | --- | --- | --- | --- | --- |
//! | `f*` | 1.0806431673 | 1.2162621636 | 1.1169011790 | 0.9699753581 | 0.9830149135 |
//!
//! Variables are stage-major, `z = (s_0, u_0, s_1, u_1, ..., s_{N-1}, u_{N-1}, s_N)`
//! (`n = 5N + 3`), and so are the constraints (`m = 4N + 3`: the initial condition, then
//! per stage its three dynamics rows and the obstacle row of the next state): every
//! Jacobian and Hessian entry couples at most two consecutive stages, so the KKT matrix
//! is banded. The Jacobian has `15N + 3` entries and the Hessian's lower triangle
//! `8N + 3`; evaluations do not allocate.

use crate::nlp::{EvalResult, Nlp};

const INF: f64 = f64::INFINITY;
const NX: usize = 3;
const NU: usize = 2;
const NZ: usize = NX + NU;

/// The data of [`UnicycleTracking`]; [`Default`] gives the benchmark's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnicycleParams {
    /// Integration step `h` (s).
    pub dt: f64,
    /// Reference speed `v_ref` along the x axis (m/s).
    pub v_ref: f64,
    /// Obstacle centre `o` (m).
    pub obstacle: [f64; 2],
    /// Obstacle radius `rho` (m).
    pub radius: f64,
    /// Initial state `s_init`.
    pub x_init: [f64; 3],
    /// Position weight `q_p`.
    pub q_pos: f64,
    /// Heading weight `q_th`.
    pub q_theta: f64,
    /// Speed weight `r_v`.
    pub r_v: f64,
    /// Turn-rate weight `r_w`.
    pub r_w: f64,
    /// Terminal weight factor `w_N`.
    pub terminal: f64,
    /// Speed bounds `(v_min, v_max)`.
    pub v_bounds: (f64, f64),
    /// Turn-rate bound `omega_max`.
    pub omega_max: f64,
}

impl Default for UnicycleParams {
    fn default() -> Self {
        Self {
            dt: 0.1,
            v_ref: 1.0,
            obstacle: [1.0, 0.05],
            radius: 0.3,
            x_init: [0.0, 0.0, 0.0],
            q_pos: 1.0,
            q_theta: 0.01,
            r_v: 0.1,
            r_w: 0.05,
            terminal: 10.0,
            v_bounds: (0.0, 1.5),
            omega_max: 2.0,
        }
    }
}

/// The unicycle tracking problem of the module documentation, with `N` stages.
#[derive(Debug, Clone, PartialEq)]
pub struct UnicycleTracking {
    horizon: usize,
    params: UnicycleParams,
}

impl UnicycleTracking {
    /// The problem with `horizon` stages and the default parameters.
    ///
    /// # Panics
    /// If `horizon == 0`.
    pub fn new(horizon: usize) -> Self {
        Self::with_params(horizon, UnicycleParams::default())
    }

    /// The problem with `horizon` stages and the given parameters.
    ///
    /// # Panics
    /// If `horizon == 0`.
    pub fn with_params(horizon: usize, params: UnicycleParams) -> Self {
        assert!(horizon > 0, "the horizon must have at least one stage");
        Self { horizon, params }
    }

    /// The number of stages `N`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The parameters.
    pub fn params(&self) -> &UnicycleParams {
        &self.params
    }

    /// Index of the first component (`p_x`) of the state `s_k`, `k <= N`.
    pub fn state_index(&self, k: usize) -> usize {
        NZ * k
    }

    /// Index of the first component (`v`) of the input `u_k`, `k < N`.
    pub fn input_index(&self, k: usize) -> usize {
        NZ * k + NX
    }

    /// Row of the first dynamics constraint of stage `k < N` (the obstacle row of
    /// `s_{k+1}` is this plus 3).
    pub fn dynamics_row(&self, k: usize) -> usize {
        NX + (NX + 1) * k
    }

    fn reference_x(&self, k: usize) -> f64 {
        self.params.v_ref * self.params.dt * k as f64
    }

    /// Weight multiplying the stage cost of stage `k` (`w_N` for the terminal state).
    fn stage_weight(&self, k: usize) -> f64 {
        if k == self.horizon {
            self.params.terminal
        } else {
            1.0
        }
    }
}

impl Nlp for UnicycleTracking {
    fn num_variables(&self) -> usize {
        NZ * self.horizon + NX
    }

    fn num_constraints(&self) -> usize {
        (NX + 1) * self.horizon + NX
    }

    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(-INF);
        x_u.fill(INF);
        for k in 0..self.horizon {
            let iu = self.input_index(k);
            x_l[iu] = self.params.v_bounds.0;
            x_u[iu] = self.params.v_bounds.1;
            x_l[iu + 1] = -self.params.omega_max;
            x_u[iu + 1] = self.params.omega_max;
        }
        g_l.fill(0.0);
        g_u.fill(0.0);
        for k in 0..self.horizon {
            g_u[self.dynamics_row(k) + NX] = INF;
        }
    }

    /// The initial state repeated along the horizon, with the inputs at half the
    /// reference speed and no turn (dynamically infeasible, obstacle-feasible).
    fn initial_point(&self, x: &mut [f64]) {
        for k in 0..=self.horizon {
            let is = self.state_index(k);
            x[is..is + NX].copy_from_slice(&self.params.x_init);
            if k < self.horizon {
                let iu = self.input_index(k);
                x[iu] = 0.5 * self.params.v_ref;
                x[iu + 1] = 0.0;
            }
        }
    }

    fn jacobian_nnz(&self) -> usize {
        15 * self.horizon + NX
    }

    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        let mut e = 0;
        let mut push = |r: usize, c: usize| {
            rows[e] = r;
            cols[e] = c;
            e += 1;
        };
        for i in 0..NX {
            push(i, i);
        }
        for k in 0..self.horizon {
            let row = self.dynamics_row(k);
            let (is, iu, inext) = (
                self.state_index(k),
                self.input_index(k),
                self.state_index(k + 1),
            );
            for (r, comp) in [(row, 0), (row + 1, 1)] {
                push(r, inext + comp);
                push(r, is + comp);
                push(r, is + 2);
                push(r, iu);
                push(r, iu + 1);
            }
            push(row + 2, inext + 2);
            push(row + 2, is + 2);
            push(row + 2, iu + 1);
            push(row + 3, inext);
            push(row + 3, inext + 1);
        }
    }

    fn hessian_nnz(&self) -> usize {
        8 * self.horizon + NX
    }

    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        let mut e = 0;
        let mut push = |r: usize, c: usize| {
            rows[e] = r;
            cols[e] = c;
            e += 1;
        };
        for k in 0..self.horizon {
            let (is, iu) = (self.state_index(k), self.input_index(k));
            push(is, is);
            push(is + 1, is + 1);
            push(is + 2, is + 2);
            push(iu, is + 2);
            push(iu, iu);
            push(iu + 1, is + 2);
            push(iu + 1, iu);
            push(iu + 1, iu + 1);
        }
        let is = self.state_index(self.horizon);
        for i in 0..NX {
            push(is + i, is + i);
        }
    }

    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        let p = &self.params;
        let mut f = 0.0;
        for k in 0..=self.horizon {
            let is = self.state_index(k);
            let dx = x[is] - self.reference_x(k);
            let dy = x[is + 1];
            let th = x[is + 2];
            f += self.stage_weight(k) * (p.q_pos * (dx * dx + dy * dy) + p.q_theta * th * th);
            if k < self.horizon {
                let iu = self.input_index(k);
                let dv = x[iu] - p.v_ref;
                f += p.r_v * dv * dv + p.r_w * x[iu + 1] * x[iu + 1];
            }
        }
        Ok(f)
    }

    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()> {
        let p = &self.params;
        for k in 0..=self.horizon {
            let is = self.state_index(k);
            let w = self.stage_weight(k);
            grad[is] = 2.0 * w * p.q_pos * (x[is] - self.reference_x(k));
            grad[is + 1] = 2.0 * w * p.q_pos * x[is + 1];
            grad[is + 2] = 2.0 * w * p.q_theta * x[is + 2];
            if k < self.horizon {
                let iu = self.input_index(k);
                grad[iu] = 2.0 * p.r_v * (x[iu] - p.v_ref);
                grad[iu + 1] = 2.0 * p.r_w * x[iu + 1];
            }
        }
        Ok(())
    }

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        let p = &self.params;
        let h = p.dt;
        for i in 0..NX {
            g[i] = x[i] - p.x_init[i];
        }
        for k in 0..self.horizon {
            let row = self.dynamics_row(k);
            let (is, iu, inext) = (
                self.state_index(k),
                self.input_index(k),
                self.state_index(k + 1),
            );
            let (v, w) = (x[iu], x[iu + 1]);
            let (s, c) = (x[is + 2] + 0.5 * h * w).sin_cos();
            g[row] = x[inext] - x[is] - h * v * c;
            g[row + 1] = x[inext + 1] - x[is + 1] - h * v * s;
            g[row + 2] = x[inext + 2] - x[is + 2] - h * w;
            let ex = x[inext] - p.obstacle[0];
            let ey = x[inext + 1] - p.obstacle[1];
            g[row + 3] = ex * ex + ey * ey - p.radius * p.radius;
        }
        Ok(())
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> EvalResult<()> {
        let p = &self.params;
        let h = p.dt;
        values[..NX].fill(1.0);
        let mut e = NX;
        for k in 0..self.horizon {
            let (is, iu, inext) = (
                self.state_index(k),
                self.input_index(k),
                self.state_index(k + 1),
            );
            let (v, w) = (x[iu], x[iu + 1]);
            let (s, c) = (x[is + 2] + 0.5 * h * w).sin_cos();
            let block = [
                // p_x row: p_x,k+1, p_x,k, theta_k, v_k, omega_k
                1.0,
                -1.0,
                h * v * s,
                -h * c,
                0.5 * h * h * v * s,
                // p_y row
                1.0,
                -1.0,
                -h * v * c,
                -h * s,
                -0.5 * h * h * v * c,
                // theta row: theta_k+1, theta_k, omega_k
                1.0,
                -1.0,
                -h,
                // obstacle row of s_k+1: p_x,k+1, p_y,k+1
                2.0 * (x[inext] - p.obstacle[0]),
                2.0 * (x[inext + 1] - p.obstacle[1]),
            ];
            values[e..e + 15].copy_from_slice(&block);
            e += 15;
        }
        Ok(())
    }

    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> EvalResult<()> {
        let p = &self.params;
        let h = p.dt;
        // Objective part, and zero for the constraint terms.
        for k in 0..self.horizon {
            let e = 8 * k;
            let wq = 2.0 * obj_factor * self.stage_weight(k);
            values[e] = wq * p.q_pos;
            values[e + 1] = wq * p.q_pos;
            values[e + 2] = wq * p.q_theta;
            values[e + 3] = 0.0;
            values[e + 4] = 2.0 * obj_factor * p.r_v;
            values[e + 5] = 0.0;
            values[e + 6] = 0.0;
            values[e + 7] = 2.0 * obj_factor * p.r_w;
        }
        let et = 8 * self.horizon;
        let wq = 2.0 * obj_factor * self.stage_weight(self.horizon);
        values[et] = wq * p.q_pos;
        values[et + 1] = wq * p.q_pos;
        values[et + 2] = wq * p.q_theta;
        // Constraint parts.
        for k in 0..self.horizon {
            let row = self.dynamics_row(k);
            let (is, iu) = (self.state_index(k), self.input_index(k));
            let (v, w) = (x[iu], x[iu + 1]);
            let (s, c) = (x[is + 2] + 0.5 * h * w).sin_cos();
            let (l1, l2) = (lambda[row], lambda[row + 1]);
            let a = h * v * (l1 * c + l2 * s);
            let b = h * (l1 * s - l2 * c);
            let e = 8 * k;
            values[e + 2] += a; // (theta, theta)
            values[e + 3] += b; // (v, theta)
            values[e + 5] += 0.5 * h * a; // (omega, theta)
            values[e + 6] += 0.5 * h * b; // (omega, v)
            values[e + 7] += 0.25 * h * h * a; // (omega, omega)
            // Obstacle row of s_k+1: Hessian 2 I on (p_x, p_y) of stage k + 1.
            let e_next = 8 * (k + 1);
            let l_obs = 2.0 * lambda[row + 3];
            values[e_next] += l_obs;
            values[e_next + 1] += l_obs;
        }
        Ok(())
    }
}
