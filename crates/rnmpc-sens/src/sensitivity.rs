//! The sensitivity computation (see the crate docs for the equations).

use rnmpc_ocp::nlp::{Nlp, Solution, Solver, SolverError};

use crate::kkt::OwnKkt;

/// The derivatives of a problem with respect to its `p` parameters at `(x, lambda)`.
///
/// Sparse blocks are triplets; duplicates are summed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParameterDerivatives {
    /// `dL/dtheta` (length `p`).
    pub gradient: Vec<f64>,
    /// `d2L/dtheta2`, dense row-major `p x p`.
    pub hessian: Vec<f64>,
    /// `d2L/(dx dtheta)` as `(variable, parameter, value)`.
    pub mixed: Vec<(usize, usize, f64)>,
    /// `dg/dtheta` as `(row, parameter, value)`.
    pub constraints: Vec<(usize, usize, f64)>,
}

/// An NLP whose objective and constraints depend on parameters `theta` (its bounds do
/// not).
pub trait ParametricNlp: Nlp {
    /// Number of parameters `p`.
    fn num_parameters(&self) -> usize;

    /// `dL/dtheta` at `(x, lambda)`, `L = f + lambda' g`, into `gradient` (length `p`).
    fn parameter_gradient(&self, x: &[f64], lambda: &[f64], gradient: &mut [f64]);

    /// All parameter derivatives at `(x, lambda)`.
    fn parameter_derivatives(&self, x: &[f64], lambda: &[f64], out: &mut ParameterDerivatives);
}

/// The largest relative residual `||b - K v||_inf / ||b||_inf` accepted from the solver's
/// own final KKT solve; above it the sensitivities switch to the equilibrated LU of
/// [`crate::kkt`].
pub const KKT_RESIDUAL_LIMIT: f64 = 1e-10;

/// `||b - K v||_inf / ||b||_inf` in the solver's reduced numbering.
fn plain_residual(
    k: &rnmpc_ocp::nlp::KktMatrixRef<'_>,
    bx: &[f64],
    bg: &[f64],
    vx: &[f64],
    vg: &[f64],
) -> f64 {
    let nf = k.free_variables.len();
    let (mut v, mut b) = (vec![0.0; k.dim], vec![0.0; k.dim]);
    for (a, &j) in k.free_variables.iter().enumerate() {
        v[a] = vx[j];
        b[a] = bx[j];
    }
    for (a, &i) in k.active_rows.iter().enumerate() {
        v[nf + a] = vg[i];
        b[nf + a] = bg[i];
    }
    let mut kv = vec![0.0; k.dim];
    k.multiply(&v, &mut kv);
    let num = kv
        .iter()
        .zip(&b)
        .fold(0.0f64, |acc, (x, y)| acc.max((x - y).abs()));
    let den = b.iter().fold(0.0f64, |acc, x| acc.max(x.abs()));
    if den > 0.0 { num / den } else { num }
}

/// What to compute (`dV/dtheta` always).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensitivityOptions {
    /// The paper's Hessian `d2L/dtheta2`.
    pub paper_hessian: bool,
    /// The primal-dual sensitivity `dz*/dtheta` (needed for the exact Hessian).
    pub primal_dual: bool,
    /// The exact Hessian `d2V/dtheta2` (implies `primal_dual` and `paper_hessian`).
    pub exact_hessian: bool,
}

impl SensitivityOptions {
    /// The gradient only (the cheapest: first derivatives of the stage functions).
    pub const GRADIENT: Self = Self {
        paper_hessian: false,
        primal_dual: false,
        exact_hessian: false,
    };
}

impl Default for SensitivityOptions {
    /// Everything.
    fn default() -> Self {
        Self {
            paper_hessian: true,
            primal_dual: true,
            exact_hessian: true,
        }
    }
}

/// Sensitivities of one solution.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SensitivityResult {
    /// `V = f(x*)`.
    pub value: f64,
    /// `dV/dtheta` (length `p`).
    pub gradient: Vec<f64>,
    /// The paper's Hessian `d2L/dtheta2`, row-major `p x p` (empty unless requested).
    pub paper_hessian: Vec<f64>,
    /// The exact Hessian `d2V/dtheta2`, row-major `p x p` (empty unless requested).
    pub exact_hessian: Vec<f64>,
    /// `dx*/dtheta`, row-major `n x p` (empty unless requested).
    pub dx_dtheta: Vec<f64>,
    /// `dlambda*/dtheta`, row-major `m x p` (empty unless requested).
    pub dlambda_dtheta: Vec<f64>,
    /// The worst relative residual of the KKT solves.
    pub kkt_residual: f64,
    /// Which factorisation the KKT solves used.
    pub kkt_source: KktSource,
}

/// The factorisation behind the sensitivities.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum KktSource {
    /// The solver's own final LDL^T factorisation.
    #[default]
    Solver,
    /// The independent equilibrated LU of [`crate::kkt`].
    Equilibrated,
}

impl SensitivityResult {
    /// Row `i` of `dx*/dtheta` (the sensitivity of variable `i`).
    pub fn dx_row(&self, i: usize) -> &[f64] {
        let p = self.gradient.len();
        &self.dx_dtheta[i * p..(i + 1) * p]
    }
}

/// Why sensitivities could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SensitivityError {
    /// The solve did not succeed; its sensitivities mean nothing.
    #[error("the solve ended with status {0:?}; no sensitivities")]
    NotConverged(rnmpc_ocp::nlp::Status),
    /// The final KKT system could not be used.
    #[error(transparent)]
    Kkt(#[from] SolverError),
    /// The final KKT matrix is singular (also for the fallback factorisation).
    #[error("the final KKT matrix is singular")]
    Singular,
}

/// Sensitivities of the solver's last solution of `problem`.
///
/// # Errors
/// [`SensitivityError::NotConverged`] for a failed solve, [`SensitivityError::Kkt`] when
/// the final KKT matrix is unavailable or singular.
pub fn compute<P: ParametricNlp + ?Sized>(
    solver: &mut Solver,
    problem: &mut P,
    options: SensitivityOptions,
) -> Result<SensitivityResult, SensitivityError> {
    let solution: &Solution = solver.solution();
    if !solution.status.is_success() {
        return Err(SensitivityError::NotConverged(solution.status));
    }
    let (x, lambda) = (solution.x.clone(), solution.lambda.clone());
    let value = solution.objective;
    let (n, m, p) = (
        problem.num_variables(),
        problem.num_constraints(),
        problem.num_parameters(),
    );
    let want_dz = options.primal_dual || options.exact_hessian;
    let mut result = SensitivityResult {
        value,
        ..Default::default()
    };
    if !want_dz {
        if options.paper_hessian {
            let mut d = ParameterDerivatives::default();
            problem.parameter_derivatives(&x, &lambda, &mut d);
            result.gradient = d.gradient;
            result.paper_hessian = d.hessian;
        } else {
            result.gradient = vec![0.0; p];
            problem.parameter_gradient(&x, &lambda, &mut result.gradient);
        }
        return Ok(result);
    }
    let mut d = ParameterDerivatives::default();
    problem.parameter_derivatives(&x, &lambda, &mut d);
    // Right-hand sides, one column per parameter: -[L_x,theta ; g_theta].
    let mut rhs_x = vec![0.0; p * n];
    let mut rhs_g = vec![0.0; p * m];
    for &(i, t, v) in &d.mixed {
        rhs_x[t * n + i] -= v;
    }
    for &(r, t, v) in &d.constraints {
        rhs_g[t * m + r] -= v;
    }
    let (mut dx, mut dl) = (vec![0.0; n * p], vec![0.0; m * p]);
    let mut worst: f64 = 0.0;
    // The solver's own final factorisation first; if it has none, or its residual is
    // above KKT_RESIDUAL_LIMIT, an equilibrated LU of the same matrix.
    let mut own: Option<OwnKkt> = None;
    for t in 0..p {
        let (cx, cg) = (
            &mut rhs_x[t * n..(t + 1) * n],
            &mut rhs_g[t * m..(t + 1) * m],
        );
        if cx.iter().chain(cg.iter()).all(|v| *v == 0.0) {
            continue;
        }
        let residual = match &own {
            Some(k) => k.solve(cx, cg),
            None => {
                let (bx, bg) = (cx.to_vec(), cg.to_vec());
                // The residual `solve_kkt` reports is not reliable at these points (it
                // returned 1.0 for accurate solutions): measure it with the exact matrix.
                let checked = solver
                    .solve_kkt(cx, cg)
                    .and_then(|_| solver.final_kkt_matrix())
                    .map(|k| plain_residual(&k, &bx, &bg, cx, cg));
                match checked {
                    Ok(r) if r <= KKT_RESIDUAL_LIMIT => r,
                    Ok(_) | Err(SolverError::KktUnavailable(_)) => {
                        // The solver's factorisation is missing or inaccurate here: an
                        // equilibrated LU of the same matrix instead, for every column.
                        let k = OwnKkt::new(problem, solver.solution())
                            .ok_or(SensitivityError::Singular)?;
                        result.kkt_source = KktSource::Equilibrated;
                        cx.copy_from_slice(&bx);
                        cg.copy_from_slice(&bg);
                        let r = k.solve(cx, cg);
                        own = Some(k);
                        r
                    }
                    Err(other) => return Err(other.into()),
                }
            }
        };
        worst = worst.max(residual);
        for i in 0..n {
            dx[i * p + t] = cx[i];
        }
        for r in 0..m {
            dl[r * p + t] = cg[r];
        }
    }
    if options.exact_hessian {
        // d2V = L_tt + L_tx dx + g_t' dlambda.
        let mut h = d.hessian.clone();
        for &(i, t, v) in &d.mixed {
            for s in 0..p {
                h[t * p + s] += v * dx[i * p + s];
            }
        }
        for &(r, t, v) in &d.constraints {
            for s in 0..p {
                h[t * p + s] += v * dl[r * p + s];
            }
        }
        for a in 0..p {
            for b in a + 1..p {
                let avg = 0.5 * (h[a * p + b] + h[b * p + a]);
                h[a * p + b] = avg;
                h[b * p + a] = avg;
            }
        }
        result.exact_hessian = h;
    }
    result.gradient = d.gradient;
    result.paper_hessian = d.hessian;
    result.dx_dtheta = dx;
    result.dlambda_dtheta = dl;
    result.kkt_residual = worst;
    Ok(result)
}
