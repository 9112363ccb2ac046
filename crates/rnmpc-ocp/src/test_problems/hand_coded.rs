//! Hand-coded, allocation-free test problems: HS071 with a perturbable equality (warm
//! starts) and a banded chain with a fixed variable (allocation and final-KKT tests).

use crate::nlp::{EvalResult, Nlp};

/// HS071: `min x1 x4 (x1 + x2 + x3) + x3` s.t. `x1 x2 x3 x4 >= 25`,
/// `sum x_i^2 = 40`, `1 <= x <= 5`, from `(1, 5, 5, 1)`; `f* = 17.0140172891551`.
#[derive(Debug, Clone, Default)]
pub struct Hs071 {
    /// Added to the right-hand side of the equality (perturbation for warm starts).
    pub eq_shift: f64,
}

/// The published optimum of HS071.
pub const HS071_F: f64 = 17.014_017_289_155_1;

impl Nlp for Hs071 {
    fn num_variables(&self) -> usize {
        4
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(1.0);
        x_u.fill(5.0);
        g_l[0] = 25.0;
        g_u[0] = f64::INFINITY;
        g_l[1] = 40.0 + self.eq_shift;
        g_u[1] = 40.0 + self.eq_shift;
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[1.0, 5.0, 5.0, 1.0]);
    }
    fn jacobian_nnz(&self) -> usize {
        8
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        for k in 0..8 {
            rows[k] = k / 4;
            cols[k] = k % 4;
        }
    }
    fn hessian_nnz(&self) -> usize {
        10
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        let mut k = 0;
        for r in 0..4 {
            for c in 0..=r {
                rows[k] = r;
                cols[k] = c;
                k += 1;
            }
        }
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        Ok(x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2])
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        g[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
        g[1] = x[0] * x[3];
        g[2] = x[0] * x[3] + 1.0;
        g[3] = x[0] * (x[0] + x[1] + x[2]);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        g[0] = x[0] * x[1] * x[2] * x[3];
        g[1] = x.iter().map(|v| v * v).sum();
        Ok(())
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> EvalResult<()> {
        v[0] = x[1] * x[2] * x[3];
        v[1] = x[0] * x[2] * x[3];
        v[2] = x[0] * x[1] * x[3];
        v[3] = x[0] * x[1] * x[2];
        for k in 0..4 {
            v[4 + k] = 2.0 * x[k];
        }
        Ok(())
    }
    fn hessian_values(&mut self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) -> EvalResult<()> {
        // lower triangle, row-wise: (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3)
        v[0] = s * 2.0 * x[3] + l[1] * 2.0;
        v[1] = s * x[3] + l[0] * x[2] * x[3];
        v[2] = l[1] * 2.0;
        v[3] = s * x[3] + l[0] * x[1] * x[3];
        v[4] = l[0] * x[0] * x[3];
        v[5] = l[1] * 2.0;
        v[6] = s * (2.0 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2];
        v[7] = s * x[0] + l[0] * x[0] * x[2];
        v[8] = s * x[0] + l[0] * x[0] * x[1];
        v[9] = l[1] * 2.0;
        Ok(())
    }
}

/// A banded equality-constrained chain: `min sum (x_i - 1)^2 + x_i^4 / 4`
/// s.t. `x_{i+1} - x_i / 2 - 0.1 sin(x_i) = 0`, `x_0 = 0.5` (as a fixed variable),
/// `-2 <= x_i <= 2`. Allocation-free, `n` variables, `n - 1` constraints.
#[derive(Debug, Clone)]
pub struct Chain {
    /// Number of variables.
    pub n: usize,
    /// The fixed first variable.
    pub x0: f64,
}

impl Nlp for Chain {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        self.n - 1
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(-2.0);
        x_u.fill(2.0);
        x_l[0] = self.x0;
        x_u[0] = self.x0;
        g_l.fill(0.0);
        g_u.fill(0.0);
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.fill(0.0);
    }
    fn jacobian_nnz(&self) -> usize {
        2 * (self.n - 1)
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        for i in 0..self.n - 1 {
            rows[2 * i] = i;
            cols[2 * i] = i;
            rows[2 * i + 1] = i;
            cols[2 * i + 1] = i + 1;
        }
    }
    fn hessian_nnz(&self) -> usize {
        self.n
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        for i in 0..self.n {
            rows[i] = i;
            cols[i] = i;
        }
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        Ok(x.iter().map(|v| (v - 1.0).powi(2) + 0.25 * v.powi(4)).sum())
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        for i in 0..self.n {
            g[i] = 2.0 * (x[i] - 1.0) + x[i].powi(3);
        }
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        for i in 0..self.n - 1 {
            g[i] = x[i + 1] - 0.5 * x[i] - 0.1 * x[i].sin();
        }
        Ok(())
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> EvalResult<()> {
        for i in 0..self.n - 1 {
            v[2 * i] = -0.5 - 0.1 * x[i].cos();
            v[2 * i + 1] = 1.0;
        }
        Ok(())
    }
    fn hessian_values(&mut self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) -> EvalResult<()> {
        for i in 0..self.n {
            v[i] = s * (2.0 + 3.0 * x[i] * x[i]);
            if i < self.n - 1 {
                v[i] += l[i] * 0.1 * x[i].sin();
            }
        }
        Ok(())
    }
}
