//! A discounted linear-quadratic problem whose optimal Q-function is known in closed
//! form, and a quadratic approximator that contains it (for tests and examples).
//!
//! System and cost (`x in R^n`, `u in R^m`, `w ~ (0, W)` independent of `x`, `u`):
//!
//! ```text
//!   x+ = A x + B u + w,     L(x, u) = x' Qc x + u' R u,     discount gamma in (0, 1).
//! ```
//!
//! With `P` the solution of the discounted Riccati equation
//! `P = Qc + gamma A'PA - gamma^2 A'PB (R + gamma B'PB)^-1 B'PA`, the optimal
//! value is `V*(x) = x'Px + c` and
//!
//! ```text
//!   Q*(x, u) = L(x, u) + gamma E[V*(x+)] = z' H z + c,   z = [x; u],
//!   H = [[Qc + gamma A'PA, gamma A'PB], [gamma B'PA, R + gamma B'PB]],
//! ```
//!
//! where the constant satisfies `c = gamma (tr(P W) + c)` (the noise adds
//! `E[w'Pw] = tr(PW)` per step), so `c = gamma tr(P W) / (1 - gamma)`; without noise
//! `c = 0`.
//!
//! The approximator [`QuadraticQ`] has `theta = (h_11, h_12, .., h_1N, h_22, .., h_NN, c)`
//! (the packed upper triangle of a symmetric `H(theta)`, row by row, `N = n + m`, then
//! the constant): `Q_theta(x, u) = z'H(theta)z + c`, linear in `theta` with
//! `dQ/dh_ij = (2 - [i = j]) z_i z_j`, `dQ/dc = 1`, and a zero Hessian (exact and
//! approximate alike). The policy minimises in `u`: `u* = -H_uu^-1 H_ux x` (an evaluation
//! fails when `H_uu` is not positive definite), `V_theta(x) = Q_theta(x, u*)`, and by the
//! envelope theorem `grad V_theta(x) = grad Q_theta(x, u*)`.
//!
//! Sampled noise makes the sample equation `mean(delta g) = 0` hold at `theta*` only on
//! average; [`LqrProblem::noise_sigma_points`] gives `2n` noise vectors `+- sqrt(n) L_k`
//! (`L` the Cholesky factor of `W`) whose empirical mean is 0 and covariance is exactly
//! `W`: for the `2n` successors of one `(x, u)`, `sum delta = gamma sum (2 xbar'Pw +
//! w'Pw - tr(PW)) = 0` at `theta*`, so `theta*` is an exact root of the batch equations.

use faer::Side;
use faer::linalg::solvers::Solve;

use crate::approximator::{
    EvaluationFailure, HessianKind, QApproximator, QEvaluation, ValueEvaluation, check_parameters,
};
use crate::dense::{row_major, view};
use crate::error::{LstdqError, ParameterError, check_finite, check_len};

/// A discounted LQR problem (matrices row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct LqrProblem {
    n: usize,
    m: usize,
    a: Vec<f64>,
    b: Vec<f64>,
    q_cost: Vec<f64>,
    r_cost: Vec<f64>,
    noise_cov: Vec<f64>,
    discount: f64,
}

/// The closed-form solution of an [`LqrProblem`].
#[derive(Debug, Clone, PartialEq)]
pub struct LqrSolution {
    /// `P` (n x n).
    pub p: Vec<f64>,
    /// `K` (m x n) of the optimal policy `u = -K x`.
    pub gain: Vec<f64>,
    /// `H` (N x N) of `Q*(x, u) = z'Hz + c`.
    pub h: Vec<f64>,
    /// `c = gamma tr(PW) / (1 - gamma)`.
    pub constant: f64,
}

impl LqrProblem {
    /// A problem with `n` states and `m` actions.
    ///
    /// # Errors
    /// Wrong lengths, non-finite entries, or a discount outside `(0, 1)`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        n: usize,
        m: usize,
        a: &[f64],
        b: &[f64],
        q_cost: &[f64],
        r_cost: &[f64],
        noise_cov: &[f64],
        discount: f64,
    ) -> Result<Self, LstdqError> {
        check_len("A", a, n * n)?;
        check_len("B", b, n * m)?;
        check_len("Q cost", q_cost, n * n)?;
        check_len("R cost", r_cost, m * m)?;
        check_len("noise covariance", noise_cov, n * n)?;
        for (w, v) in [
            ("A", a),
            ("B", b),
            ("Q cost", q_cost),
            ("R cost", r_cost),
            ("noise covariance", noise_cov),
        ] {
            check_finite(w, v)?;
        }
        if !(discount > 0.0 && discount < 1.0) {
            return Err(LstdqError::InvalidSetting {
                field: "discount",
                reason: format!("{discount} is not in (0, 1)"),
            });
        }
        Ok(Self {
            n,
            m,
            a: a.to_vec(),
            b: b.to_vec(),
            q_cost: q_cost.to_vec(),
            r_cost: r_cost.to_vec(),
            noise_cov: noise_cov.to_vec(),
            discount,
        })
    }

    /// State dimension `n`.
    pub fn state_dim(&self) -> usize {
        self.n
    }

    /// Action dimension `m`.
    pub fn action_dim(&self) -> usize {
        self.m
    }

    /// Discount `gamma`.
    pub fn discount(&self) -> f64 {
        self.discount
    }

    /// `L(x, u) = x'Qc x + u'R u`.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn stage_cost(&self, x: &[f64], u: &[f64]) -> Result<f64, LstdqError> {
        check_len("x", x, self.n)?;
        check_len("u", u, self.m)?;
        Ok(quad(&self.q_cost, x) + quad(&self.r_cost, u))
    }

    /// `x+ = A x + B u + w`.
    ///
    /// # Errors
    /// Wrong lengths.
    pub fn next_state(&self, x: &[f64], u: &[f64], w: &[f64]) -> Result<Vec<f64>, LstdqError> {
        check_len("x", x, self.n)?;
        check_len("u", u, self.m)?;
        check_len("w", w, self.n)?;
        let (n, m) = (self.n, self.m);
        let next = view(&self.a, n, n) * view(x, n, 1) + view(&self.b, n, m) * view(u, m, 1);
        Ok((0..n).map(|i| next[(i, 0)] + w[i]).collect())
    }

    /// The `2n` noise vectors `+- sqrt(n) L_k` (columns of the Cholesky factor of `W`).
    ///
    /// # Errors
    /// `W` not positive definite.
    pub fn noise_sigma_points(&self) -> Result<Vec<Vec<f64>>, LstdqError> {
        let n = self.n;
        let llt = view(&self.noise_cov, n, n).llt(Side::Lower).map_err(|_| {
            LstdqError::InvalidSetting {
                field: "noise covariance",
                reason: "not positive definite".into(),
            }
        })?;
        let l = llt.L();
        let r = (n as f64).sqrt();
        let mut out = Vec::with_capacity(2 * n);
        for k in 0..n {
            let col: Vec<f64> = (0..n).map(|i| r * l[(i, k)]).collect();
            out.push(col.iter().map(|v| -v).collect());
            out.push(col);
        }
        Ok(out)
    }

    /// Solves the discounted Riccati equation by value iteration (to a relative change of
    /// `1e-15`) and returns `P`, `K`, `H`, `c`.
    ///
    /// # Errors
    /// `R + gamma B'PB` not positive definite, or no convergence in 100000 iterations.
    pub fn solve(&self) -> Result<LqrSolution, LstdqError> {
        let (n, m, g) = (self.n, self.m, self.discount);
        let (a, b) = (view(&self.a, n, n), view(&self.b, n, m));
        let (q_cost, r_cost) = (view(&self.q_cost, n, n), view(&self.r_cost, m, m));
        let mut p = q_cost.to_owned();
        let not_pd =
            |_| LstdqError::LinearAlgebra("R + gamma B'PB is not positive definite".into());
        for _ in 0..100_000 {
            let pa = &p * a;
            let bpa = b.transpose() * &pa;
            let s = r_cost + g * (b.transpose() * (&p * b));
            let x = s.llt(Side::Lower).map_err(not_pd)?.solve(&bpa);
            let next = q_cost + g * (a.transpose() * &pa) - (g * g) * (bpa.transpose() * x);
            let mut scale = 1.0f64;
            let mut change = 0.0f64;
            for j in 0..n {
                for i in 0..n {
                    scale = scale.max(next[(i, j)].abs());
                    change = change.max((next[(i, j)] - p[(i, j)]).abs());
                }
            }
            p = next;
            if change <= 1e-15 * scale {
                return self.solution_from(row_major(p.as_ref()));
            }
        }
        Err(LstdqError::LinearAlgebra(
            "Riccati iteration did not converge".into(),
        ))
    }

    fn solution_from(&self, p: Vec<f64>) -> Result<LqrSolution, LstdqError> {
        let (n, m, g) = (self.n, self.m, self.discount);
        let nn = n + m;
        let (a, b, pm) = (view(&self.a, n, n), view(&self.b, n, m), view(&p, n, n));
        let (pa, pb) = (pm * a, pm * b);
        let apa = a.transpose() * &pa;
        let apb = a.transpose() * &pb;
        let bpb = b.transpose() * &pb;
        let mut h = vec![0.0; nn * nn];
        for i in 0..n {
            for j in 0..n {
                h[i * nn + j] = self.q_cost[i * n + j] + g * apa[(i, j)];
            }
            for j in 0..m {
                h[i * nn + n + j] = g * apb[(i, j)];
                h[(n + j) * nn + i] = g * apb[(i, j)];
            }
        }
        for i in 0..m {
            for j in 0..m {
                h[(n + i) * nn + n + j] = self.r_cost[i * m + j] + g * bpb[(i, j)];
            }
        }
        // K = H_uu^-1 H_ux.
        let hm = view(&h, nn, nn);
        let gain = hm
            .submatrix(n, n, m, m)
            .llt(Side::Lower)
            .map_err(|_| LstdqError::LinearAlgebra("H_uu not positive definite".into()))?
            .solve(hm.submatrix(n, 0, m, n));
        let gain = row_major(gain.as_ref());
        let trace_pw: f64 = (0..n)
            .map(|i| {
                (0..n)
                    .map(|k| p[i * n + k] * self.noise_cov[k * n + i])
                    .sum::<f64>()
            })
            .sum();
        let constant = g * trace_pw / (1.0 - g);
        Ok(LqrSolution {
            p,
            gain,
            h,
            constant,
        })
    }

    /// `theta*` of [`QuadraticQ`] for this problem.
    ///
    /// # Errors
    /// As [`solve`](Self::solve).
    pub fn true_parameters(&self) -> Result<Vec<f64>, LstdqError> {
        let s = self.solve()?;
        Ok(QuadraticQ::pack(&s.h, self.n + self.m, s.constant))
    }
}

fn quad(m: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut v = 0.0;
    for i in 0..n {
        for j in 0..n {
            v += x[i] * m[i * n + j] * x[j];
        }
    }
    v
}

/// `Q_theta(x, u) = [x; u]' H(theta) [x; u] + c(theta)` (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct QuadraticQ {
    n: usize,
    m: usize,
    discount: f64,
    theta: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl QuadraticQ {
    /// Number of parameters for `n` states and `m` actions: `N(N+1)/2 + 1`, `N = n + m`.
    pub fn parameter_count(n: usize, m: usize) -> usize {
        let nn = n + m;
        nn * (nn + 1) / 2 + 1
    }

    /// The approximator with parameters `theta` (unbounded actions).
    ///
    /// # Errors
    /// A wrong length or non-finite `theta`, or a discount outside `(0, 1]`.
    pub fn new(n: usize, m: usize, discount: f64, theta: &[f64]) -> Result<Self, LstdqError> {
        check_parameters(theta, Self::parameter_count(n, m))?;
        if !(discount > 0.0 && discount <= 1.0) {
            return Err(LstdqError::InvalidSetting {
                field: "discount",
                reason: format!("{discount} is not in (0, 1]"),
            });
        }
        Ok(Self {
            n,
            m,
            discount,
            theta: theta.to_vec(),
            lower: vec![f64::NEG_INFINITY; m],
            upper: vec![f64::INFINITY; m],
        })
    }

    /// Packs a symmetric `nn x nn` matrix and a constant into `theta`.
    pub fn pack(h: &[f64], nn: usize, c: f64) -> Vec<f64> {
        let mut t = Vec::with_capacity(nn * (nn + 1) / 2 + 1);
        for i in 0..nn {
            for j in i..nn {
                t.push(h[i * nn + j]);
            }
        }
        t.push(c);
        t
    }

    /// The index range of `H`'s packed entries in `theta` (for a
    /// [`crate::projection::PsdBlock`]).
    pub fn h_indices(&self) -> std::ops::Range<usize> {
        0..self.theta.len() - 1
    }

    /// The index of `c` in `theta`.
    pub fn constant_index(&self) -> usize {
        self.theta.len() - 1
    }

    fn h(&self) -> Vec<f64> {
        let nn = self.n + self.m;
        let mut h = vec![0.0; nn * nn];
        let mut k = 0;
        for i in 0..nn {
            for j in i..nn {
                h[i * nn + j] = self.theta[k];
                h[j * nn + i] = self.theta[k];
                k += 1;
            }
        }
        h
    }

    fn features(&self, x: &[f64], u: &[f64]) -> Vec<f64> {
        let z: Vec<f64> = x.iter().chain(u).copied().collect();
        let nn = z.len();
        let mut g = Vec::with_capacity(self.theta.len());
        for i in 0..nn {
            for j in i..nn {
                g.push(if i == j {
                    z[i] * z[i]
                } else {
                    2.0 * z[i] * z[j]
                });
            }
        }
        g.push(1.0);
        g
    }

    fn check_dims(&self, x: &[f64], u: Option<&[f64]>) -> Result<(), EvaluationFailure> {
        if x.len() != self.n || u.is_some_and(|u| u.len() != self.m) {
            return Err(EvaluationFailure::new("wrong state or action length"));
        }
        Ok(())
    }
}

impl QApproximator for QuadraticQ {
    fn num_parameters(&self) -> usize {
        self.theta.len()
    }
    fn state_dim(&self) -> usize {
        self.n
    }
    fn action_dim(&self) -> usize {
        self.m
    }
    fn parameters(&self) -> &[f64] {
        &self.theta
    }
    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError> {
        check_parameters(theta, self.theta.len())?;
        self.theta.copy_from_slice(theta);
        Ok(())
    }
    fn discount(&self) -> f64 {
        self.discount
    }
    fn action_lower_bounds(&self) -> &[f64] {
        &self.lower
    }
    fn action_upper_bounds(&self) -> &[f64] {
        &self.upper
    }
    fn supports_hessian(&self, _kind: HessianKind) -> bool {
        true
    }

    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        self.check_dims(state, None)?;
        let (n, m) = (self.n, self.m);
        let nn = n + m;
        let h = self.h();
        // u* = -H_uu^-1 H_ux x.
        let hm = view(&h, nn, nn);
        let k_x = hm
            .submatrix(n, n, m, m)
            .llt(Side::Lower)
            .map_err(|_| EvaluationFailure::new("H_uu is not positive definite"))?
            .solve(hm.submatrix(n, 0, m, n) * view(state, n, 1));
        let u: Vec<f64> = (0..m).map(|i| -k_x[(i, 0)]).collect();
        let q = self.evaluate_q(state, &u, HessianKind::Exact)?;
        Ok(ValueEvaluation {
            value: q.value,
            action: u,
            gradient: q.gradient,
        })
    }

    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        _hessian: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure> {
        self.check_dims(state, Some(action))?;
        let g = self.features(state, action);
        let value = g.iter().zip(&self.theta).map(|(a, b)| a * b).sum();
        let p = self.theta.len();
        Ok(QEvaluation {
            value,
            gradient: g,
            hessian: vec![0.0; p * p],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_riccati_closed_form() {
        // n = m = 1, A = B = Qc = R = 1, gamma = 1/2: P = 1 + P/2 - (P/2)^2/(1 + P/2)
        // -> P^2 - P - 2 = 0 ... solve 2P(1 + P/2) = ... check the fixed point directly.
        let lqr = LqrProblem::new(1, 1, &[1.0], &[1.0], &[1.0], &[1.0], &[0.25], 0.5).unwrap();
        let s = lqr.solve().unwrap();
        let p = s.p[0];
        let rhs = 1.0 + 0.5 * p - 0.25 * p * p / (1.0 + 0.5 * p);
        assert!((p - rhs).abs() < 1e-13);
        assert!((s.constant - 0.5 * p * 0.25 / 0.5).abs() < 1e-14);
        // V*(x) = min_u Q*(x, u) = P x^2 + c.
        let theta = lqr.true_parameters().unwrap();
        let mut q = QuadraticQ::new(1, 1, 0.5, &theta).unwrap();
        let v = q.evaluate_v(&[2.0]).unwrap();
        assert!((v.value - (4.0 * p + s.constant)).abs() < 1e-12);
        assert!((v.action[0] + s.gain[0] * 2.0).abs() < 1e-12);
    }
}

/// The linear policy `u = -K x` with `theta = K` (row-major `m x n`), for the
/// policy-gradient learner: `d u_i / d K_ij = -x_j`. Its critic baseline features are
/// `chi(x) = (1, x_i x_j for i <= j)`, which hold the value `x'P_K x + c` of every gain
/// exactly, so the compatible critic is exact in expectation and the deterministic
/// policy gradient converges to the optimal gain of [`LqrProblem::solve`].
#[derive(Debug, Clone, PartialEq)]
pub struct LinearPolicy {
    n: usize,
    m: usize,
    discount: f64,
    gain: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl LinearPolicy {
    /// `u = -K x` for `n` states and `m` actions, unbounded actions.
    ///
    /// # Errors
    /// A gain of the wrong length or not finite, or a discount outside `(0, 1]`.
    pub fn new(n: usize, m: usize, discount: f64, gain: &[f64]) -> Result<Self, LstdqError> {
        check_parameters(gain, n * m)?;
        if !(discount > 0.0 && discount <= 1.0) {
            return Err(LstdqError::InvalidSetting {
                field: "discount",
                reason: format!("{discount} is not in (0, 1]"),
            });
        }
        Ok(Self {
            n,
            m,
            discount,
            gain: gain.to_vec(),
            lower: vec![f64::NEG_INFINITY; m],
            upper: vec![f64::INFINITY; m],
        })
    }
}

impl crate::policy::PolicyApproximator for LinearPolicy {
    fn num_parameters(&self) -> usize {
        self.n * self.m
    }

    fn state_dim(&self) -> usize {
        self.n
    }

    fn action_dim(&self) -> usize {
        self.m
    }

    fn num_value_features(&self) -> usize {
        1 + self.n * (self.n + 1) / 2
    }

    fn parameters(&self) -> &[f64] {
        &self.gain
    }

    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError> {
        check_parameters(theta, self.n * self.m)?;
        self.gain.copy_from_slice(theta);
        Ok(())
    }

    fn discount(&self) -> f64 {
        self.discount
    }

    fn action_lower_bounds(&self) -> &[f64] {
        &self.lower
    }

    fn action_upper_bounds(&self) -> &[f64] {
        &self.upper
    }

    fn evaluate_policy(
        &mut self,
        state: &[f64],
    ) -> Result<crate::policy::PolicyEvaluation, EvaluationFailure> {
        let (n, m) = (self.n, self.m);
        if state.len() != n {
            return Err(EvaluationFailure::new(format!(
                "state of length {}, expected {n}",
                state.len()
            )));
        }
        let action: Vec<f64> = (0..m)
            .map(|i| -(0..n).map(|j| self.gain[i * n + j] * state[j]).sum::<f64>())
            .collect();
        let mut jacobian = vec![0.0; m * n * m];
        for i in 0..m {
            for j in 0..n {
                jacobian[i * (n * m) + i * n + j] = -state[j];
            }
        }
        let mut value_features = vec![1.0];
        for i in 0..n {
            for j in i..n {
                value_features.push(state[i] * state[j]);
            }
        }
        Ok(crate::policy::PolicyEvaluation {
            action,
            jacobian,
            value_features,
        })
    }
}
