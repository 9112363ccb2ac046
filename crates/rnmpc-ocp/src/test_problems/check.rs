//! Checks of an [`Nlp`]'s stated structure and derivatives, independent of any solver.
//!
//! Derivatives are compared with central finite differences, with the step
//! `h_j = step * max(1, |x_j|)`:
//!
//! ```text
//!     grad f(x)_j   ~ (f(x + h_j e_j) - f(x - h_j e_j)) / (2 h_j)
//!     J(x) e_j      ~ (g(x + h_j e_j) - g(x - h_j e_j)) / (2 h_j)
//!     H e_j         ~ (grad_x L(x + h_j e_j) - grad_x L(x - h_j e_j)) / (2 h_j),
//!     grad_x L      = sigma_f grad f + J' lambda,
//! ```
//!
//! so the Hessian is checked against the problem's own first derivatives (which are
//! checked against values). Errors are reported relative to `max(1, |a|, |b|)`, entry by
//! entry, and the largest is returned. With `step = 1e-6` a correct derivative shows
//! errors around `1e-8`; a wrong one usually `1e-2` or more.
//!
//! These helpers allocate; they are for tests.

use crate::nlp::{EvalResult, INFINITE_BOUND, Nlp};

/// The largest scaled errors of the derivatives found by [`derivative_errors`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DerivativeErrors {
    /// Largest scaled error of the objective gradient.
    pub gradient: f64,
    /// Largest scaled error of the constraint Jacobian.
    pub jacobian: f64,
    /// Largest scaled error of the Lagrangian Hessian.
    pub hessian: f64,
}

impl DerivativeErrors {
    /// The largest of the three errors.
    pub fn max(&self) -> f64 {
        self.gradient.max(self.jacobian).max(self.hessian)
    }
}

/// The problem's bounds as vectors `(x_l, x_u, g_l, g_u)`.
pub fn bounds_of<P: Nlp + ?Sized>(nlp: &P) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let (mut x_l, mut x_u) = (vec![0.0; n], vec![0.0; n]);
    let (mut g_l, mut g_u) = (vec![0.0; m], vec![0.0; m]);
    nlp.bounds(&mut x_l, &mut x_u, &mut g_l, &mut g_u);
    (x_l, x_u, g_l, g_u)
}

/// The problem's starting point.
pub fn initial_point_of<P: Nlp + ?Sized>(nlp: &P) -> Vec<f64> {
    let mut x = vec![0.0; nlp.num_variables()];
    nlp.initial_point(&mut x);
    x
}

/// Checks the stated structure: bounds ordered and not NaN, a finite starting point,
/// Jacobian indices in range, Hessian indices in the lower triangle.
///
/// # Errors
/// A message naming the first defect found.
pub fn check_structure<P: Nlp + ?Sized>(nlp: &P) -> Result<(), String> {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let (x_l, x_u, g_l, g_u) = bounds_of(nlp);
    for j in 0..n {
        if x_l[j].is_nan() || x_u[j].is_nan() || x_l[j] > x_u[j] {
            return Err(format!(
                "variable bounds of x[{j}]: [{}, {}]",
                x_l[j], x_u[j]
            ));
        }
    }
    for i in 0..m {
        if g_l[i].is_nan() || g_u[i].is_nan() || g_l[i] > g_u[i] {
            return Err(format!(
                "constraint bounds of g[{i}]: [{}, {}]",
                g_l[i], g_u[i]
            ));
        }
    }
    let x0 = initial_point_of(nlp);
    if let Some(j) = x0.iter().position(|v| !v.is_finite()) {
        return Err(format!("initial point x0[{j}] = {}", x0[j]));
    }
    let nj = nlp.jacobian_nnz();
    let (mut rows, mut cols) = (vec![usize::MAX; nj], vec![usize::MAX; nj]);
    nlp.jacobian_structure(&mut rows, &mut cols);
    for k in 0..nj {
        if rows[k] >= m || cols[k] >= n {
            return Err(format!(
                "Jacobian entry {k} at ({}, {}) with m = {m}, n = {n}",
                rows[k], cols[k]
            ));
        }
    }
    let nh = nlp.hessian_nnz();
    let (mut rows, mut cols) = (vec![usize::MAX; nh], vec![usize::MAX; nh]);
    nlp.hessian_structure(&mut rows, &mut cols);
    for k in 0..nh {
        if rows[k] >= n || cols[k] > rows[k] {
            return Err(format!(
                "Hessian entry {k} at ({}, {}) is not in the lower triangle of n = {n}",
                rows[k], cols[k]
            ));
        }
    }
    Ok(())
}

/// The largest violation of the variable bounds and the constraint bounds at `x`
/// (infinite bounds, beyond [`INFINITE_BOUND`], are ignored).
///
/// # Errors
/// When the constraints cannot be evaluated at `x`.
pub fn max_violation<P: Nlp + ?Sized>(nlp: &mut P, x: &[f64]) -> EvalResult<f64> {
    let (x_l, x_u, g_l, g_u) = bounds_of(nlp);
    let mut g = vec![0.0; nlp.num_constraints()];
    nlp.constraints(x, &mut g)?;
    let mut v: f64 = 0.0;
    let mut add = |value: f64, lo: f64, hi: f64| {
        if lo > -INFINITE_BOUND {
            v = v.max(lo - value);
        }
        if hi < INFINITE_BOUND {
            v = v.max(value - hi);
        }
    };
    for j in 0..x.len() {
        add(x[j], x_l[j], x_u[j]);
    }
    for i in 0..g.len() {
        add(g[i], g_l[i], g_u[i]);
    }
    Ok(v)
}

/// The dense `m x n` Jacobian at `x`, from the stated pattern (duplicates summed).
///
/// # Errors
/// When the Jacobian cannot be evaluated at `x`.
pub fn dense_jacobian<P: Nlp + ?Sized>(nlp: &mut P, x: &[f64]) -> EvalResult<Vec<Vec<f64>>> {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let nj = nlp.jacobian_nnz();
    let (mut rows, mut cols) = (vec![0; nj], vec![0; nj]);
    nlp.jacobian_structure(&mut rows, &mut cols);
    let mut values = vec![0.0; nj];
    nlp.jacobian_values(x, &mut values)?;
    let mut jac = vec![vec![0.0; n]; m];
    for k in 0..nj {
        jac[rows[k]][cols[k]] += values[k];
    }
    Ok(jac)
}

/// The dense symmetric `n x n` Lagrangian Hessian at `x`, from the stated lower triangle
/// (duplicates summed).
///
/// # Errors
/// When the Hessian cannot be evaluated at `x`.
pub fn dense_hessian<P: Nlp + ?Sized>(
    nlp: &mut P,
    x: &[f64],
    obj_factor: f64,
    lambda: &[f64],
) -> EvalResult<Vec<Vec<f64>>> {
    let n = nlp.num_variables();
    let nh = nlp.hessian_nnz();
    let (mut rows, mut cols) = (vec![0; nh], vec![0; nh]);
    nlp.hessian_structure(&mut rows, &mut cols);
    let mut values = vec![0.0; nh];
    nlp.hessian_values(x, obj_factor, lambda, &mut values)?;
    let mut hess = vec![vec![0.0; n]; n];
    for k in 0..nh {
        let (r, c) = (rows[k], cols[k]);
        hess[r][c] += values[k];
        if r != c {
            hess[c][r] += values[k];
        }
    }
    Ok(hess)
}

fn lagrangian_gradient<P: Nlp + ?Sized>(
    nlp: &mut P,
    x: &[f64],
    obj_factor: f64,
    lambda: &[f64],
) -> EvalResult<Vec<f64>> {
    let mut grad = vec![0.0; x.len()];
    nlp.gradient(x, &mut grad)?;
    for gj in &mut grad {
        *gj *= obj_factor;
    }
    let jac = dense_jacobian(nlp, x)?;
    for (row, &li) in jac.iter().zip(lambda) {
        for (gj, &a) in grad.iter_mut().zip(row) {
            *gj += li * a;
        }
    }
    Ok(grad)
}

fn scaled_error(a: f64, b: f64) -> f64 {
    let e = (a - b).abs() / 1f64.max(a.abs()).max(b.abs());
    if e.is_nan() { f64::INFINITY } else { e }
}

/// Compares gradient, Jacobian and Lagrangian Hessian at `x` with central finite
/// differences of step `step` (relative to `max(1, |x_j|)`); see the module docs.
///
/// # Errors
/// When the problem cannot be evaluated at `x` or at a perturbed point.
pub fn derivative_errors<P: Nlp + ?Sized>(
    nlp: &mut P,
    x: &[f64],
    obj_factor: f64,
    lambda: &[f64],
    step: f64,
) -> EvalResult<DerivativeErrors> {
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let mut grad = vec![0.0; n];
    nlp.gradient(x, &mut grad)?;
    let jac = dense_jacobian(nlp, x)?;
    let hess = dense_hessian(nlp, x, obj_factor, lambda)?;
    let mut errors = DerivativeErrors {
        gradient: 0.0,
        jacobian: 0.0,
        hessian: 0.0,
    };
    let mut xp = x.to_vec();
    let mut xm = x.to_vec();
    let (mut gp, mut gm) = (vec![0.0; m], vec![0.0; m]);
    for j in 0..n {
        let h = step * 1f64.max(x[j].abs());
        xp[j] = x[j] + h;
        xm[j] = x[j] - h;
        let fd = (nlp.objective(&xp)? - nlp.objective(&xm)?) / (2.0 * h);
        errors.gradient = errors.gradient.max(scaled_error(grad[j], fd));
        nlp.constraints(&xp, &mut gp)?;
        nlp.constraints(&xm, &mut gm)?;
        for i in 0..m {
            let fd = (gp[i] - gm[i]) / (2.0 * h);
            errors.jacobian = errors.jacobian.max(scaled_error(jac[i][j], fd));
        }
        let lp = lagrangian_gradient(nlp, &xp, obj_factor, lambda)?;
        let lm = lagrangian_gradient(nlp, &xm, obj_factor, lambda)?;
        for r in 0..n {
            let fd = (lp[r] - lm[r]) / (2.0 * h);
            errors.hessian = errors.hessian.max(scaled_error(hess[r][j], fd));
        }
        xp[j] = x[j];
        xm[j] = x[j];
    }
    Ok(errors)
}
