//! The linear-solver interface of the interior-point iteration: what a backend of the
//! KKT system must offer. A symbolic analysis once per pattern (ordering, fill), a
//! numeric factorisation per iteration that reports the inertia of the matrix (the
//! inertia correction relies on it: `(n_free, m_active, 0)` is required), and solves
//! with the last factorisation. [`KktMatrix`](super::kkt::KktMatrix) owns the pattern,
//! the values and the iterative refinement and calls a backend through this trait; the
//! sparse `L D L^T` with 2x2 pivots ([`Ldlt`](super::ldlt::Ldlt)) serves any pattern; the
//! block-tridiagonal `L D L^T` over stages ([`StagewiseLdlt`](super::stagewise::StagewiseLdlt))
//! serves the patterns whose nodes carry stages, and the Riccati recursion
//! ([`RiccatiLdlt`](super::riccati::RiccatiLdlt)) those whose stages have an optimal
//! control problem's structure. [`Backend`] is the interior-point iteration's choice
//! among them, made once per structure.

use super::ldlt::Ldlt;
use super::riccati::RiccatiLdlt;
use super::stagewise::StagewiseLdlt;
use super::types::SolverError;

/// Inertia of a factorised matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct Inertia {
    /// Positive eigenvalues.
    pub positive: usize,
    /// Negative eigenvalues.
    pub negative: usize,
}

impl Inertia {
    /// Counts a 1x1 pivot `d` by its sign; `false` when it is zero.
    pub fn count_single(&mut self, d: f64) -> bool {
        if d > 0.0 {
            self.positive += 1;
        } else if d < 0.0 {
            self.negative += 1;
        } else {
            return false;
        }
        true
    }

    /// Counts a 2x2 pivot block by its determinant and trace (one eigenvalue of each
    /// sign when `det < 0`, two of the trace's sign when `det > 0`); `false` when it is
    /// singular.
    pub fn count_block(&mut self, det: f64, trace: f64) -> bool {
        if det < 0.0 {
            self.positive += 1;
            self.negative += 1;
        } else if det > 0.0 && trace > 0.0 {
            self.positive += 2;
        } else if det > 0.0 && trace < 0.0 {
            self.negative += 2;
        } else {
            return false;
        }
        true
    }
}

/// `(a, b) <- D_b^-1 (a, b)` for a 2x2 pivot block `D_b = [[d1, e], [e, d2]]`.
#[inline(always)]
pub(crate) fn solve_block(d1: f64, d2: f64, e: f64, a: &mut f64, b: &mut f64) {
    let det = d1 * d2 - e * e;
    let (x, y) = (*a, *b);
    *a = (d2 * x - e * y) / det;
    *b = (d1 * y - e * x) / det;
}

/// Outcome of a numeric factorisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FactorOutcome {
    /// All pivots finite and non-zero.
    Ok(Inertia),
    /// A zero pivot was met (structurally or numerically singular in this ordering).
    Singular,
    /// A pivot was NaN or infinite.
    NonFinite,
}

/// The pattern a backend analyses: the lower triangle of the symmetric KKT matrix in
/// compressed sparse columns (rows sorted, every diagonal entry present), the number of
/// primal rows (`n_primal`; the rows after them are constraint rows), and the pivot pairs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct KktPattern<'a> {
    /// Dimension.
    pub dim: usize,
    /// Primal rows (free variables); rows `n_primal..dim` are constraint rows.
    pub n_primal: usize,
    /// Column pointers of the lower triangle.
    pub col_ptr: &'a [usize],
    /// Row indices of the lower triangle.
    pub row_idx: &'a [usize],
    /// `(variable, row)` pairs to be pivoted together where needed (validated).
    pub pivot_pairs: &'a [(usize, usize)],
    /// The partner of each node in a pivot pair, or `usize::MAX`.
    pub partner: &'a [usize],
    /// The stage of each node, when the problem declares stages.
    pub stage: Option<&'a [usize]>,
    /// Which backend over the stages [`Backend`] builds when there are stages.
    pub staged: Staged,
}

/// The backends over stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum Staged {
    /// The block-tridiagonal `L D L^T` with dense stage blocks ([`StagewiseLdlt`]).
    #[default]
    Blocks,
    /// The Riccati recursion ([`RiccatiLdlt`]).
    Riccati,
}

/// A backend of the KKT system.
pub(crate) trait LinearSolver: std::fmt::Debug + Send {
    /// The symbolic analysis of `pattern`, once per structure.
    ///
    /// # Errors
    /// [`SolverError::SymbolicFactorization`] when the pattern cannot be analysed.
    fn analyse(pattern: &KktPattern<'_>) -> Result<Self, SolverError>
    where
        Self: Sized;

    /// The numeric factorisation of `values` (the pattern's slots, all finite) and the
    /// inertia of the matrix.
    fn factor(&mut self, values: &[f64]) -> FactorOutcome;

    /// `rhs <- K^-1 rhs` with the last successful factorisation.
    fn solve_in_place(&mut self, rhs: &mut [f64]);

    /// Stored entries of the factor.
    fn factor_nnz(&self) -> usize;
}

/// The iteration's backend: the stagewise one for a pattern with stages, the sparse one
/// otherwise.
#[derive(Debug)]
pub(crate) enum Backend {
    /// Sparse `L D L^T` on a constrained AMD ordering.
    Sparse(Ldlt),
    /// Block-tridiagonal `L D L^T` over the stages.
    Stagewise(StagewiseLdlt),
    /// The Riccati recursion over the stages, with a sparse fallback.
    Riccati(Box<RiccatiLdlt>),
}

impl Backend {
    /// Whether this is the stagewise backend.
    pub fn is_stagewise(&self) -> bool {
        matches!(self, Self::Stagewise(_))
    }

    /// Whether this is the Riccati backend.
    pub fn is_riccati(&self) -> bool {
        matches!(self, Self::Riccati(_))
    }

    /// The Riccati backend's fallback factorisations (0 for the others).
    pub fn fallbacks(&self) -> usize {
        match self {
            Self::Riccati(r) => r.fallbacks(),
            _ => 0,
        }
    }
}

impl LinearSolver for Backend {
    fn analyse(pattern: &KktPattern<'_>) -> Result<Self, SolverError> {
        Ok(if pattern.stage.is_some() {
            match pattern.staged {
                Staged::Blocks => Self::Stagewise(StagewiseLdlt::analyse(pattern)?),
                Staged::Riccati => Self::Riccati(Box::new(RiccatiLdlt::analyse(pattern)?)),
            }
        } else {
            Self::Sparse(Ldlt::analyse(pattern)?)
        })
    }

    fn factor(&mut self, values: &[f64]) -> FactorOutcome {
        match self {
            Self::Sparse(s) => s.factor(values),
            Self::Stagewise(s) => s.factor(values),
            Self::Riccati(s) => s.factor(values),
        }
    }

    fn solve_in_place(&mut self, rhs: &mut [f64]) {
        match self {
            Self::Sparse(s) => s.solve_in_place(rhs),
            Self::Stagewise(s) => s.solve_in_place(rhs),
            Self::Riccati(s) => s.solve_in_place(rhs),
        }
    }

    fn factor_nnz(&self) -> usize {
        match self {
            Self::Sparse(s) => s.factor_nnz(),
            Self::Stagewise(s) => s.factor_nnz(),
            Self::Riccati(s) => s.factor_nnz(),
        }
    }
}
