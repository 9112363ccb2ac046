//! Errors of this crate: bad input and broken linear algebra.
//!
//! A failed evaluation of `Q` or `V` (an MPC solve that did not converge, say) is not an
//! error but an outcome ([`crate::approximator::EvaluationFailure`]): the learner drops
//! the transition and counts it. The enums here are for what the caller got wrong.

use thiserror::Error;

/// Why a parameter vector was rejected by [`crate::QApproximator::set_parameters`].
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ParameterError {
    /// The vector has the wrong length.
    #[error("parameter vector has length {found}, expected {expected}")]
    WrongLength {
        /// Expected length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// An entry is NaN or infinite.
    #[error("parameter {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first non-finite entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The approximator rejects the vector for a reason of its own.
    #[error("parameters rejected: {0}")]
    Rejected(String),
}

/// Errors of the learner, the Newton step and the projection.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum LstdqError {
    /// A slice has the wrong length.
    #[error("{what} has length {found}, expected {expected}")]
    DimensionMismatch {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        found: usize,
    },
    /// An input contains NaN or an infinity where a finite number is required.
    #[error("{what} is not finite")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// A setting is out of range; the field is named.
    #[error("invalid setting `{field}`: {reason}")]
    InvalidSetting {
        /// Name of the field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The step constraints are inconsistent with the parameter vector.
    #[error("invalid step constraints: {0}")]
    InvalidConstraints(String),
    /// An update was requested with no recorded transition.
    #[error("the batch is empty: no transition to learn from")]
    EmptyBatch,
    /// A dense factorisation failed (non-convergence of an SVD or eigensolver).
    #[error("linear algebra failure: {0}")]
    LinearAlgebra(String),
    /// A thread evaluating transitions panicked (a bug of the approximator).
    #[error("a transition-evaluation thread panicked")]
    ThreadPanicked,
    /// The approximator rejected the new parameters.
    #[error(transparent)]
    Parameter(#[from] ParameterError),
}

/// Checks a slice's length.
pub(crate) fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), LstdqError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(LstdqError::DimensionMismatch {
            what,
            expected,
            found: v.len(),
        })
    }
}

/// Checks that every entry is finite.
pub(crate) fn check_finite(what: &'static str, v: &[f64]) -> Result<(), LstdqError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(LstdqError::NonFinite { what })
    }
}
