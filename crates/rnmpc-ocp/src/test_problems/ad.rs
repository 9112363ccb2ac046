//! Dense forward-mode automatic differentiation for small test problems.
//!
//! A problem written once as generic code, `f(x)` and `g(x)` over a scalar type `S`, is
//! turned into an [`Nlp`] by [`DenseAd`]. With `e_j` the `j`-th unit vector,
//!
//! ```text
//!     grad f(x)_j   = eps( f(x + eps e_j) )                       (Dual64, n passes)
//!     J(x)_{ij}     = eps( g_i(x + eps e_j) )                     (Dual64, n passes)
//!     H_{rc}        = eps1eps2( sigma_f f(y) + sum_i lambda_i g_i(y) ),
//!                     y = x + eps1 e_r + eps2 e_c,  c <= r        (HyperDual64, n(n+1)/2 passes)
//! ```
//!
//! where `H = sigma_f hess f + sum_i lambda_i hess g_i` is the Hessian of IPOPT's Lagrangian.
//! The patterns are dense: the Jacobian states all `m n` entries in row-major order
//! (`k = i n + j`), and the Hessian the full lower triangle in row-major order
//! (`(0,0), (1,0), (1,1), (2,0), ...`). Every derivative is exact to rounding; the cost
//! grows like `n^2` passes for the Hessian, which is right for the few variables of the
//! Hock-Schittkowski problems and wrong for anything large.
//!
//! All scratch (the dual-number copies of `x` and of `g`) is allocated by
//! [`DenseAd::new`]; evaluations do not allocate, provided the problem's own generic
//! code does not.
//!
//! Non-finite results (for instance `ln` of a negative number) are reported as
//! [`EvalError`], which is what a solver expects when it steps outside the domain.

use num_dual::{Dual64, DualNum, HyperDual64};

use crate::nlp::{EvalError, EvalResult, Nlp};

/// The scalar types a generic problem is evaluated with: `f64`, [`Dual64`] and
/// [`HyperDual64`] (any [`DualNum`] over `f64` that is `Copy`).
pub trait Scalar: DualNum<Primitive = f64> + Copy {}

impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// A constant as a scalar of type `S` (constants on the left of an operator need it:
/// `c::<S>(5.0) - x[0]`).
#[inline]
pub fn c<S: Scalar>(value: f64) -> S {
    S::from(value)
}

/// A small NLP whose objective and constraints are written once, generically over the
/// scalar type, and differentiated by [`DenseAd`].
///
/// The problem is
/// `min f(x)  s.t.  g_l <= g(x) <= g_u,  x_l <= x <= x_u` as in [`Nlp`].
pub trait AdProblem {
    /// A short name, e.g. `"HS071"`.
    fn name(&self) -> &str;

    /// Number of variables `n`.
    fn n(&self) -> usize;

    /// Number of constraints `m`.
    fn m(&self) -> usize;

    /// Writes `x_l, x_u` (length `n`) and `g_l, g_u` (length `m`); infinite bounds are
    /// `f64::INFINITY` / `f64::NEG_INFINITY`.
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]);

    /// Writes the starting point (length `n`).
    fn x0(&self, x: &mut [f64]);

    /// The objective `f(x)`.
    fn objective<S: Scalar>(&self, x: &[S]) -> S;

    /// The constraint values `g(x)` written into `g` (length `m`).
    fn constraints<S: Scalar>(&self, x: &[S], g: &mut [S]);
}

/// An [`AdProblem`] as an [`Nlp`] with dense derivative patterns computed by forward-mode
/// dual numbers (see the module documentation for the formulas and the patterns).
#[derive(Debug, Clone)]
pub struct DenseAd<P> {
    problem: P,
    n: usize,
    m: usize,
    x_dual: Vec<Dual64>,
    g_dual: Vec<Dual64>,
    x_hyper: Vec<HyperDual64>,
    g_hyper: Vec<HyperDual64>,
}

impl<P: AdProblem> DenseAd<P> {
    /// Wraps `problem`, allocating all scratch for later evaluations.
    pub fn new(problem: P) -> Self {
        let n = problem.n();
        let m = problem.m();
        Self {
            problem,
            n,
            m,
            x_dual: vec![Dual64::new(0.0, 0.0); n],
            g_dual: vec![Dual64::new(0.0, 0.0); m],
            x_hyper: vec![HyperDual64::new(0.0, 0.0, 0.0, 0.0); n],
            g_hyper: vec![HyperDual64::new(0.0, 0.0, 0.0, 0.0); m],
        }
    }

    /// The wrapped problem.
    pub fn problem(&self) -> &P {
        &self.problem
    }

    /// The wrapped problem's name.
    pub fn name(&self) -> &str {
        self.problem.name()
    }

    /// Unwraps the problem.
    pub fn into_inner(self) -> P {
        self.problem
    }

    fn seed_dual(&mut self, x: &[f64], j: usize) {
        for (i, (xd, &xi)) in self.x_dual.iter_mut().zip(x).enumerate() {
            *xd = Dual64::new(xi, if i == j { 1.0 } else { 0.0 });
        }
    }
}

fn finite(v: f64) -> EvalResult<f64> {
    if v.is_finite() { Ok(v) } else { Err(EvalError) }
}

impl<P: AdProblem> Nlp for DenseAd<P> {
    fn num_variables(&self) -> usize {
        self.n
    }

    fn num_constraints(&self) -> usize {
        self.m
    }

    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        self.problem.bounds(x_l, x_u, g_l, g_u);
    }

    fn initial_point(&self, x: &mut [f64]) {
        self.problem.x0(x);
    }

    fn jacobian_nnz(&self) -> usize {
        self.m * self.n
    }

    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        for i in 0..self.m {
            for j in 0..self.n {
                rows[i * self.n + j] = i;
                cols[i * self.n + j] = j;
            }
        }
    }

    fn hessian_nnz(&self) -> usize {
        self.n * (self.n + 1) / 2
    }

    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        let mut k = 0;
        for r in 0..self.n {
            for c in 0..=r {
                rows[k] = r;
                cols[k] = c;
                k += 1;
            }
        }
    }

    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        finite(self.problem.objective::<f64>(x))
    }

    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()> {
        for j in 0..self.n {
            self.seed_dual(x, j);
            let f = self.problem.objective(&self.x_dual);
            grad[j] = finite(f.eps)?;
        }
        Ok(())
    }

    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        self.problem.constraints::<f64>(x, g);
        for &gi in g.iter() {
            finite(gi)?;
        }
        Ok(())
    }

    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> EvalResult<()> {
        if self.m == 0 {
            return Ok(());
        }
        for j in 0..self.n {
            self.seed_dual(x, j);
            self.problem.constraints(&self.x_dual, &mut self.g_dual);
            for (i, gi) in self.g_dual.iter().enumerate() {
                values[i * self.n + j] = finite(gi.eps)?;
            }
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
        let mut k = 0;
        for r in 0..self.n {
            for c in 0..=r {
                for (i, (xh, &xi)) in self.x_hyper.iter_mut().zip(x).enumerate() {
                    *xh = HyperDual64::new(
                        xi,
                        if i == r { 1.0 } else { 0.0 },
                        if i == c { 1.0 } else { 0.0 },
                        0.0,
                    );
                }
                let mut h = 0.0;
                if obj_factor != 0.0 {
                    h += obj_factor * self.problem.objective(&self.x_hyper).eps1eps2;
                }
                if self.m > 0 {
                    self.problem.constraints(&self.x_hyper, &mut self.g_hyper);
                    for (gi, &li) in self.g_hyper.iter().zip(lambda) {
                        h += li * gi.eps1eps2;
                    }
                }
                values[k] = finite(h)?;
                k += 1;
            }
        }
        Ok(())
    }
}
