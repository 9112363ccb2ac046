//! The regularised Newton step `F = -alpha A^+ b` and the conditioning of `A`.
//!
//! With the singular value decomposition `A = U S V'`, `S = diag(s_1 >= ... >= s_p >= 0)`,
//! every regularisation here is a spectral filter
//!
//! ```text
//!   F = -alpha sum_k phi(s_k) (u_k' b) v_k,
//! ```
//!
//! * [`Regularisation::PseudoInverse`] (the default): `phi(s) = 1/s` for
//!   `s > rel_cutoff * s_1`, else `0`: the minimum-norm least-squares solution of
//!   `A x = b` restricted to the well-determined directions. Directions of `theta` that
//!   `A` does not see (the antisymmetric part of `M` in the robot problem: rank 71 of 75)
//!   get no step at all, instead of a huge one. With the default `rel_cutoff = 1e-8`
//!   a nonsingular `A` gives the plain Newton step (and quadratic convergence) as long
//!   as `cond(A) < 1e8`.
//! * [`Regularisation::LevenbergMarquardt`]: `phi(s) = s / (s^2 + mu^2)` with
//!   `mu = lambda * s_1`: the Tikhonov / Levenberg-Marquardt solution
//!   `argmin ||A x - b||^2 + mu^2 ||x||^2 = (A'A + mu^2 I)^-1 A' b`, which shrinks
//!   rather than cuts the poorly determined directions. It works on `A` itself (not on
//!   its symmetric part), because `A` is not symmetric and the Newton direction is
//!   `A^-1 b`, not `sym(A)^-1 b`.
//!
//! [`Conditioning`] records the singular values of `A` (what `A^-1` amplifies) and, as a
//! diagnostic of (non-)convexity, the extreme eigenvalues of `sym(A) = (A + A')/2`.

use crate::error::{LstdqError, check_finite, check_len};

/// How `A^-1` is regularised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regularisation {
    /// Truncated-SVD pseudo-inverse: singular values `s <= rel_cutoff * s_max` are
    /// dropped.
    PseudoInverse {
        /// Relative cut-off in `[0, 1)`.
        rel_cutoff: f64,
    },
    /// Levenberg-Marquardt (Tikhonov) damping `mu = lambda * s_max`.
    LevenbergMarquardt {
        /// Relative damping, `> 0`.
        lambda: f64,
    },
}

impl Default for Regularisation {
    fn default() -> Self {
        Self::PseudoInverse { rel_cutoff: 1e-8 }
    }
}

impl Regularisation {
    /// Checks the option's parameter.
    ///
    /// # Errors
    /// [`LstdqError::InvalidSetting`] naming the field.
    pub fn validate(&self) -> Result<(), LstdqError> {
        match *self {
            Self::PseudoInverse { rel_cutoff } if !(0.0..1.0).contains(&rel_cutoff) => {
                Err(LstdqError::InvalidSetting {
                    field: "regularisation.rel_cutoff",
                    reason: format!("{rel_cutoff} is not in [0, 1)"),
                })
            }
            Self::LevenbergMarquardt { lambda } if !(lambda > 0.0 && lambda.is_finite()) => {
                Err(LstdqError::InvalidSetting {
                    field: "regularisation.lambda",
                    reason: format!("{lambda} is not a positive finite number"),
                })
            }
            _ => Ok(()),
        }
    }
}

/// Conditioning of `A` at one update.
#[derive(Debug, Clone, PartialEq)]
pub struct Conditioning {
    /// Singular values of `A`, nonincreasing.
    pub singular_values: Vec<f64>,
    /// Largest singular value.
    pub sigma_max: f64,
    /// Smallest singular value.
    pub sigma_min: f64,
    /// `sigma_max / sigma_min` (`inf` for a singular `A`).
    pub condition_number: f64,
    /// Number of singular values above `p * eps * sigma_max` (LAPACK's default rank
    /// tolerance), independent of the regularisation.
    pub numerical_rank: usize,
    /// Number of directions the regularised inverse keeps (the pseudo-inverse's rank, or
    /// the number of nonzero singular values for Levenberg-Marquardt).
    pub directions_used: usize,
    /// Smallest eigenvalue of `(A + A')/2`.
    pub sym_eigen_min: f64,
    /// Largest eigenvalue of `(A + A')/2`.
    pub sym_eigen_max: f64,
}

/// The regularised Newton step and the conditioning it was computed with.
#[derive(Debug, Clone, PartialEq)]
pub struct NewtonStep {
    /// `F = -alpha A^+ b`.
    pub step: Vec<f64>,
    /// Conditioning of `A`.
    pub conditioning: Conditioning,
}

/// `F = -alpha A^+ b` for the `p x p` row-major `a` and `b` of length `p`.
///
/// # Errors
/// Wrong lengths, non-finite input, invalid options, or an SVD that does not converge.
pub fn newton_step(
    a: &[f64],
    b: &[f64],
    alpha: f64,
    regularisation: &Regularisation,
) -> Result<NewtonStep, LstdqError> {
    let p = b.len();
    check_len("A", a, p * p)?;
    check_finite("A", a)?;
    check_finite("b", b)?;
    if !alpha.is_finite() {
        return Err(LstdqError::NonFinite { what: "alpha" });
    }
    regularisation.validate()?;
    if p == 0 {
        let conditioning = Conditioning {
            singular_values: Vec::new(),
            sigma_max: 0.0,
            sigma_min: 0.0,
            condition_number: f64::INFINITY,
            numerical_rank: 0,
            directions_used: 0,
            sym_eigen_min: 0.0,
            sym_eigen_max: 0.0,
        };
        return Ok(NewtonStep {
            step: Vec::new(),
            conditioning,
        });
    }
    let svd = crate::dense::view(a, p, p)
        .svd()
        .map_err(|e| LstdqError::LinearAlgebra(format!("SVD of A: {e:?}")))?;
    let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
    let sv: Vec<f64> = (0..p).map(|k| s[k]).collect();
    let sigma_max = sv[0];
    let sigma_min = sv[p - 1];
    let rank_tol = p as f64 * f64::EPSILON * sigma_max;
    let numerical_rank = sv.iter().filter(|&&x| x > rank_tol).count();
    let filter = |x: f64| -> f64 {
        match *regularisation {
            Regularisation::PseudoInverse { rel_cutoff } => {
                if x > rel_cutoff * sigma_max && x > 0.0 {
                    1.0 / x
                } else {
                    0.0
                }
            }
            Regularisation::LevenbergMarquardt { lambda } => {
                let mu = lambda * sigma_max;
                if x > 0.0 { x / (x * x + mu * mu) } else { 0.0 }
            }
        }
    };
    let mut step = vec![0.0; p];
    let mut directions_used = 0;
    for k in 0..p {
        let phi = filter(sv[k]);
        if phi == 0.0 {
            continue;
        }
        directions_used += 1;
        let mut ub = 0.0;
        for i in 0..p {
            ub += u[(i, k)] * b[i];
        }
        let c = -alpha * phi * ub;
        for i in 0..p {
            step[i] += c * v[(i, k)];
        }
    }
    let eig = crate::dense::sym_eigenvalues(a, p)?;
    let conditioning = Conditioning {
        condition_number: if sigma_min > 0.0 {
            sigma_max / sigma_min
        } else {
            f64::INFINITY
        },
        singular_values: sv,
        sigma_max,
        sigma_min,
        numerical_rank,
        directions_used,
        sym_eigen_min: eig[0],
        sym_eigen_max: eig[p - 1],
    };
    Ok(NewtonStep { step, conditioning })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nonsingular_is_plain_newton_and_singular_is_cut() {
        // A = [[2, 1], [0, 1]], b = (3, 1): A^-1 b = (1, 1).
        let r = newton_step(
            &[2.0, 1.0, 0.0, 1.0],
            &[3.0, 1.0],
            1.0,
            &Regularisation::default(),
        )
        .unwrap();
        assert!((r.step[0] + 1.0).abs() < 1e-14 && (r.step[1] + 1.0).abs() < 1e-14);
        assert_eq!(r.conditioning.numerical_rank, 2);
        // Singular A = diag(1, 0): the null direction gets no step.
        let r = newton_step(
            &[1.0, 0.0, 0.0, 0.0],
            &[2.0, 5.0],
            0.5,
            &Regularisation::default(),
        )
        .unwrap();
        assert_eq!(r.step, vec![-1.0, 0.0]);
        assert_eq!(r.conditioning.numerical_rank, 1);
        assert_eq!(r.conditioning.directions_used, 1);
        assert!(r.conditioning.condition_number.is_infinite());
        // Levenberg-Marquardt: (A'A + mu^2 I)^-1 A'b with A = 1, mu = 1: b / 2.
        let lm = Regularisation::LevenbergMarquardt { lambda: 1.0 };
        let r = newton_step(&[1.0], &[4.0], 1.0, &lm).unwrap();
        assert!((r.step[0] + 2.0).abs() < 1e-15);
        assert!(newton_step(&[1.0], &[4.0, 1.0], 1.0, &lm).is_err());
        assert!(newton_step(&[f64::NAN], &[4.0], 1.0, &lm).is_err());
        let bad = Regularisation::PseudoInverse { rel_cutoff: 1.5 };
        assert!(newton_step(&[1.0], &[4.0], 1.0, &bad).is_err());
    }
}
