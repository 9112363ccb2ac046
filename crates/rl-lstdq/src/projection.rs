//! The constrained step (the paper's eq. (sdp)):
//!
//! ```text
//!   min_d  0.5 ||d||_W^2 - F' W d     (= 0.5 ||d - F||_W^2 + const)
//!   s.t.   Lambda_b(theta + d) PSD    for every block b,
//!          theta_i + d_i >= 0         for i in the non-negative set,
//! ```
//!
//! where each `Lambda_b` is a symmetric `k x k` matrix whose packed upper triangle, row
//! by row `(11, 12, .., 1k, 22, .., kk)`, is a given set of entries of `theta`. The
//! unconstrained minimiser is `d = F`, so the problem is the projection of `theta + F`
//! onto the feasible set in the norm `||.||_W`:
//!
//! * [`StepNorm::Euclidean`] (the default), `W = I`: the plain norm on `theta`, so each
//!   of the `k(k+1)/2` entries of `Lambda` counts once. This is the paper's
//!   `0.5 ||dtheta||^2` read literally, and it is the metric in which `F` is computed:
//!   the Newton step lives in `theta` coordinates, and an off-diagonal entry of `Lambda`
//!   is one parameter like any other.
//! * [`StepNorm::Frobenius`]: off-diagonal entries of `Lambda` weigh 2, so that
//!   `||d||_W` restricted to a block is the Frobenius norm of the matrix step. With only
//!   matrix entries constrained, the projection is then eigenvalue clipping:
//!   `Lambda(theta + d) = Q max(D, 0) Q'` for `Lambda(theta + F) = Q D Q'`.
//!
//! The objective is separable and the constraints touch only the constrained entries,
//! so every other entry gets `d_i = F_i` and the conic problem has only the constrained
//! entries as variables. It is solved by clarabel in the form `A x + s = b`, `s in K`,
//! with `K` a product of `PSDTriangleConeT(k)` (the upper triangle in column-major order,
//! off-diagonal entries scaled by `sqrt 2`) and one non-negative cone. The constrained
//! entries of the result are read back from the slack `s`, which the interior-point
//! method keeps inside the cone, so the projected point is feasible up to rounding
//! (non-negative entries exactly; an entry in both a block and the non-negative set takes
//! the block's value, clamped at zero).
//!
//! If `theta + F` is feasible already (every block's smallest eigenvalue `>= 0`, every
//! non-negative entry `>= 0`), the SDP is skipped and `d = F` exactly. If the SDP fails,
//! the fallback ([`ProjectionFallback`]) is the largest feasible multiple `t F`,
//! `t in [0, 1]` (found by bisection when `theta` is feasible), or no step.

use crate::error::{LstdqError, check_finite, check_len};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, PSDTriangleConeT, SolverStatus,
    SupportedConeT,
};

/// A symmetric `size x size` matrix formed by entries of `theta`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PsdBlock {
    /// Matrix size `k`.
    pub size: usize,
    /// Indices into `theta` of the packed upper triangle, row by row
    /// `(11, 12, .., 1k, 22, .., kk)`; length `k(k+1)/2`.
    pub indices: Vec<usize>,
}

impl PsdBlock {
    /// A block of size `k` whose packed upper triangle is `theta[first..first + k(k+1)/2]`.
    pub fn contiguous(size: usize, first: usize) -> Self {
        Self {
            size,
            indices: (first..first + size * (size + 1) / 2).collect(),
        }
    }

    /// Position in `indices` of the entry `(i, j)`, `i <= j`.
    fn packed(&self, i: usize, j: usize) -> usize {
        let k = self.size;
        i * k - i * i.saturating_sub(1) / 2 + (j - i)
    }

    /// The full matrix (row-major) from `theta`.
    pub fn matrix(&self, theta: &[f64]) -> Vec<f64> {
        let k = self.size;
        let mut m = vec![0.0; k * k];
        for i in 0..k {
            for j in i..k {
                let v = theta[self.indices[self.packed(i, j)]];
                m[i * k + j] = v;
                m[j * k + i] = v;
            }
        }
        m
    }
}

/// The constraints of the step.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct StepConstraints {
    /// Matrices that must stay positive semidefinite.
    pub psd_blocks: Vec<PsdBlock>,
    /// Entries of `theta` that must stay non-negative.
    pub nonnegative: Vec<usize>,
}

impl StepConstraints {
    /// No constraint: the projection returns `F`.
    pub fn none() -> Self {
        Self::default()
    }

    /// Whether there is no constraint.
    pub fn is_empty(&self) -> bool {
        self.psd_blocks.is_empty() && self.nonnegative.is_empty()
    }

    /// Checks the constraints against `p` parameters.
    ///
    /// # Errors
    /// [`LstdqError::InvalidConstraints`] for an index out of range, a block of the wrong
    /// length, an entry in two blocks, or a repeated index.
    pub fn validate(&self, p: usize) -> Result<(), LstdqError> {
        let mut in_block = vec![false; p];
        for (bi, b) in self.psd_blocks.iter().enumerate() {
            let want = b.size * (b.size + 1) / 2;
            if b.size == 0 || b.indices.len() != want {
                return Err(LstdqError::InvalidConstraints(format!(
                    "PSD block {bi} of size {} needs {want} indices, has {}",
                    b.size,
                    b.indices.len()
                )));
            }
            for &i in &b.indices {
                if i >= p {
                    return Err(LstdqError::InvalidConstraints(format!(
                        "PSD block {bi}: index {i} out of range for {p} parameters"
                    )));
                }
                if in_block[i] {
                    return Err(LstdqError::InvalidConstraints(format!(
                        "parameter {i} appears twice in the PSD blocks"
                    )));
                }
                in_block[i] = true;
            }
        }
        let mut seen = vec![false; p];
        for &i in &self.nonnegative {
            if i >= p {
                return Err(LstdqError::InvalidConstraints(format!(
                    "non-negative index {i} out of range for {p} parameters"
                )));
            }
            if seen[i] {
                return Err(LstdqError::InvalidConstraints(format!(
                    "parameter {i} appears twice in the non-negative set"
                )));
            }
            seen[i] = true;
        }
        Ok(())
    }

    /// Smallest eigenvalue over the blocks at `theta` (`None` without blocks).
    ///
    /// # Errors
    /// An eigensolver failure.
    pub fn min_block_eigenvalue(&self, theta: &[f64]) -> Result<Option<f64>, LstdqError> {
        let mut out: Option<f64> = None;
        for b in &self.psd_blocks {
            let e = crate::dense::sym_eigenvalues(&b.matrix(theta), b.size)?;
            let m = e[0];
            out = Some(out.map_or(m, |o| o.min(m)));
        }
        Ok(out)
    }

    /// Smallest non-negative-constrained entry at `theta` (`None` without any).
    pub fn min_nonnegative(&self, theta: &[f64]) -> Option<f64> {
        self.nonnegative.iter().map(|&i| theta[i]).reduce(f64::min)
    }

    /// Whether `theta` satisfies every constraint exactly (eigenvalues `>= 0`).
    ///
    /// # Errors
    /// An eigensolver failure.
    pub fn is_feasible(&self, theta: &[f64]) -> Result<bool, LstdqError> {
        if self
            .min_nonnegative(theta)
            .is_some_and(|m| m.is_nan() || m < 0.0)
        {
            return Ok(false);
        }
        Ok(self.min_block_eigenvalue(theta)?.is_none_or(|m| m >= 0.0))
    }
}

/// The norm of the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepNorm {
    /// Plain Euclidean norm on `theta`: each packed entry of a block counts once.
    #[default]
    Euclidean,
    /// Off-diagonal block entries count twice (the Frobenius norm of the matrix step).
    Frobenius,
}

/// What to do when the SDP fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProjectionFallback {
    /// The largest feasible `t F`, `t in [0, 1]` (no step if `theta` is infeasible).
    #[default]
    ScaledStep,
    /// No step.
    NoStep,
}

/// Settings of the projection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectionSettings {
    /// Norm of the step.
    pub norm: StepNorm,
    /// Fallback when the SDP fails.
    pub fallback: ProjectionFallback,
    /// clarabel's `max_iter`.
    pub max_iter: u32,
    /// clarabel's `tol_gap_abs`, `tol_gap_rel`, `tol_feas`.
    pub tol: f64,
}

impl Default for ProjectionSettings {
    fn default() -> Self {
        Self {
            norm: StepNorm::Euclidean,
            fallback: ProjectionFallback::ScaledStep,
            max_iter: 200,
            tol: 1e-10,
        }
    }
}

impl ProjectionSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`LstdqError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> Result<(), LstdqError> {
        if self.max_iter == 0 {
            return Err(LstdqError::InvalidSetting {
                field: "projection.max_iter",
                reason: "must be positive".into(),
            });
        }
        if !(self.tol > 0.0 && self.tol < 1.0) {
            return Err(LstdqError::InvalidSetting {
                field: "projection.tol",
                reason: format!("{} is not in (0, 1)", self.tol),
            });
        }
        Ok(())
    }
}

/// How clarabel ended (a copy of its `SolverStatus`, so that this crate's API does not
/// expose clarabel's types).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdpStatus {
    /// The SDP was not run (no constraint, or `theta + F` feasible).
    NotRun,
    /// Solved to the requested tolerance.
    Solved,
    /// Solved to reduced accuracy.
    AlmostSolved,
    /// Certificate of primal infeasibility (possibly reduced accuracy).
    PrimalInfeasible,
    /// Certificate of dual infeasibility (possibly reduced accuracy).
    DualInfeasible,
    /// Iteration limit.
    MaxIterations,
    /// Time limit.
    MaxTime,
    /// Numerical error.
    NumericalError,
    /// Lack of progress.
    InsufficientProgress,
    /// Any other ending, or the solver could not be set up.
    Other,
}

impl From<SolverStatus> for SdpStatus {
    fn from(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => Self::Solved,
            SolverStatus::AlmostSolved => Self::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Self::PrimalInfeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                Self::DualInfeasible
            }
            SolverStatus::MaxIterations => Self::MaxIterations,
            SolverStatus::MaxTime => Self::MaxTime,
            SolverStatus::NumericalError => Self::NumericalError,
            SolverStatus::InsufficientProgress => Self::InsufficientProgress,
            _ => Self::Other,
        }
    }
}

/// What the projection did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProjectionOutcome {
    /// `theta + F` was feasible: the step is `F`, the SDP was skipped.
    AlreadyFeasible,
    /// The SDP was solved; the step is its solution.
    Projected,
    /// The SDP failed; the step is `scale * F`, the largest feasible multiple found.
    FallbackScaled {
        /// `t in [0, 1]`.
        scale: f64,
    },
    /// The SDP failed and no feasible multiple of `F` was used: the step is zero.
    FallbackNoStep,
}

/// The step before and after projection, and how it was obtained.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectionReport {
    /// `F`.
    pub step_before: Vec<f64>,
    /// The step taken.
    pub step_after: Vec<f64>,
    /// What happened.
    pub outcome: ProjectionOutcome,
    /// clarabel's ending.
    pub sdp_status: SdpStatus,
    /// clarabel's iterations (0 if not run).
    pub sdp_iterations: u32,
    /// Smallest block eigenvalue at `theta + step_after`.
    pub min_eigenvalue_after: Option<f64>,
    /// Smallest non-negative-constrained entry at `theta + step_after`.
    pub min_nonnegative_after: Option<f64>,
}

/// Projects the step `F` (see the module documentation).
///
/// # Errors
/// Wrong lengths, non-finite input, invalid constraints or settings, an eigensolver
/// failure. A failed SDP is not an error: see [`ProjectionReport::outcome`].
pub fn project_step(
    theta: &[f64],
    step: &[f64],
    constraints: &StepConstraints,
    settings: &ProjectionSettings,
) -> Result<ProjectionReport, LstdqError> {
    let p = theta.len();
    check_len("step", step, p)?;
    check_finite("theta", theta)?;
    check_finite("step", step)?;
    constraints.validate(p)?;
    settings.validate()?;
    let after = |d: &[f64]| -> Vec<f64> { theta.iter().zip(d).map(|(t, d)| t + d).collect() };
    let finish = |d: Vec<f64>,
                  outcome,
                  sdp_status,
                  sdp_iterations|
     -> Result<ProjectionReport, LstdqError> {
        let t = after(&d);
        Ok(ProjectionReport {
            step_before: step.to_vec(),
            min_eigenvalue_after: constraints.min_block_eigenvalue(&t)?,
            min_nonnegative_after: constraints.min_nonnegative(&t),
            step_after: d,
            outcome,
            sdp_status,
            sdp_iterations,
        })
    };
    if constraints.is_feasible(&after(step))? {
        return finish(
            step.to_vec(),
            ProjectionOutcome::AlreadyFeasible,
            SdpStatus::NotRun,
            0,
        );
    }
    match solve_sdp(theta, step, constraints, settings) {
        Ok((d, status, iters)) => finish(d, ProjectionOutcome::Projected, status, iters),
        Err((status, iters)) => {
            let (d, outcome) = match settings.fallback {
                ProjectionFallback::NoStep => (vec![0.0; p], ProjectionOutcome::FallbackNoStep),
                ProjectionFallback::ScaledStep => {
                    if constraints.is_feasible(theta)? {
                        let t = largest_feasible_scale(theta, step, constraints)?;
                        (
                            step.iter().map(|f| t * f).collect(),
                            ProjectionOutcome::FallbackScaled { scale: t },
                        )
                    } else {
                        (vec![0.0; p], ProjectionOutcome::FallbackNoStep)
                    }
                }
            };
            finish(d, outcome, status, iters)
        }
    }
}

/// Largest `t in [0, 1]` with `theta + t F` feasible, by bisection (the feasible set is
/// convex and contains `theta`).
fn largest_feasible_scale(
    theta: &[f64],
    step: &[f64],
    c: &StepConstraints,
) -> Result<f64, LstdqError> {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let point = |t: f64| -> Vec<f64> { theta.iter().zip(step).map(|(x, f)| x + t * f).collect() };
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if c.is_feasible(&point(mid))? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo)
}

/// Solves the conic projection; `Err((status, iterations))` when it does not succeed.
fn solve_sdp(
    theta: &[f64],
    step: &[f64],
    c: &StepConstraints,
    settings: &ProjectionSettings,
) -> Result<(Vec<f64>, SdpStatus, u32), (SdpStatus, u32)> {
    let p = theta.len();
    // Local variables: the constrained entries, in first-appearance order.
    let mut local = vec![usize::MAX; p];
    let mut globals = Vec::new();
    let mut weight = Vec::new();
    let mut push = |g: usize, w: f64, local: &mut Vec<usize>| {
        if local[g] == usize::MAX {
            local[g] = globals.len();
            globals.push(g);
            weight.push(w);
        }
    };
    for b in &c.psd_blocks {
        for i in 0..b.size {
            for j in i..b.size {
                let w = if i != j && settings.norm == StepNorm::Frobenius {
                    2.0
                } else {
                    1.0
                };
                push(b.indices[b.packed(i, j)], w, &mut local);
            }
        }
    }
    for &g in &c.nonnegative {
        push(g, 1.0, &mut local);
    }
    let n = globals.len();
    let pmat = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), weight.clone());
    let q: Vec<f64> = (0..n).map(|l| -weight[l] * step[globals[l]]).collect();
    let (mut ri, mut ci, mut vals, mut rhs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
    let sqrt2 = std::f64::consts::SQRT_2;
    // Rows of each block, clarabel order: upper triangle, column-major.
    let mut block_rows: Vec<(usize, usize, f64)> = Vec::new(); // (row, global, scale)
    for b in &c.psd_blocks {
        for j in 0..b.size {
            for i in 0..=j {
                let g = b.indices[b.packed(i, j)];
                let scale = if i == j { 1.0 } else { sqrt2 };
                let row = rhs.len();
                ri.push(row);
                ci.push(local[g]);
                vals.push(-scale);
                rhs.push(scale * theta[g]);
                block_rows.push((row, g, scale));
            }
        }
        cones.push(PSDTriangleConeT(b.size));
    }
    let nn_first = rhs.len();
    for &g in &c.nonnegative {
        ri.push(rhs.len());
        ci.push(local[g]);
        vals.push(-1.0);
        rhs.push(theta[g]);
    }
    if !c.nonnegative.is_empty() {
        cones.push(NonnegativeConeT(c.nonnegative.len()));
    }
    let amat = CscMatrix::new_from_triplets(rhs.len(), n, ri, ci, vals);
    let s = DefaultSettings::<f64> {
        verbose: false,
        max_iter: settings.max_iter,
        tol_gap_abs: settings.tol,
        tol_gap_rel: settings.tol,
        tol_feas: settings.tol,
        ..DefaultSettings::default()
    };
    let Ok(mut solver) = DefaultSolver::new(&pmat, &q, &amat, &rhs, &cones, s) else {
        return Err((SdpStatus::Other, 0));
    };
    solver.solve();
    let sol = &solver.solution;
    let status = SdpStatus::from(sol.status);
    let iters = sol.iterations;
    if !matches!(status, SdpStatus::Solved | SdpStatus::AlmostSolved)
        || sol.x.iter().chain(&sol.s).any(|v| !v.is_finite())
    {
        return Err((status, iters));
    }
    let mut d = step.to_vec();
    for (l, &g) in globals.iter().enumerate() {
        d[g] = sol.x[l];
    }
    // Read the constrained entries back from the slack, which lies in the cone.
    for &(row, g, scale) in &block_rows {
        d[g] = sol.s[row] / scale - theta[g];
    }
    for (r, &g) in c.nonnegative.iter().enumerate() {
        let v = sol.s[nn_first + r].max(0.0);
        if block_rows.iter().all(|&(_, bg, _)| bg != g) {
            d[g] = v - theta[g];
        }
        if theta[g] + d[g] < 0.0 {
            d[g] = -theta[g];
        }
    }
    Ok((d, status, iters))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packed_row_major_order() {
        let b = PsdBlock::contiguous(3, 0);
        let got: Vec<usize> = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
            .iter()
            .map(|&(i, j)| b.packed(i, j))
            .collect();
        assert_eq!(got, vec![0, 1, 2, 3, 4, 5]);
        let m = b.matrix(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(m, vec![1.0, 2.0, 3.0, 2.0, 4.0, 5.0, 3.0, 5.0, 6.0]);
    }
}
