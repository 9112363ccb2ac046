//! Options of the OCP transcription, and their validation.

/// Which NLP to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Scheme {
    /// The approximate robust NMPC (eq. RNMPC): covariance variables and tightened rows.
    Robust,
    /// The nominal NMPC (eq. ClassicMPC): no `Sigma`, no margins, `h(xbar_k) <= zeta_k`.
    Nominal,
}

/// The margin function `m(sigma)` of the tightened rows
/// `h + m(sigma) sqrt(b' Sigma b + eps) <= zeta`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Margin {
    /// `m(sigma) = sqrt(2 sigma)`: the paper's NLP, literally; the ellipsoid
    /// `dx' Sigma^-1 dx <= 2 sigma`.
    Paper,
    /// `m(sigma) = sigma`: the ellipsoid `dx' Sigma^-1 dx <= sigma^2` of the paper's
    /// probability claim.
    Radius,
}

impl Margin {
    /// The squared Mahalanobis radius `r^2` of the ellipsoid the margin describes:
    /// `2 sigma` (Paper) or `sigma^2` (Radius).
    pub fn squared_radius(self, sigma: f64) -> f64 {
        match self {
            Margin::Paper => 2.0 * sigma,
            Margin::Radius => sigma * sigma,
        }
    }

    /// The probability that an `n`-dimensional Gaussian deviation lies in the ellipsoid:
    /// `P(chi2_n <= r^2) = gamma_inc(n/2, r^2/2) / Gamma(n/2)`.
    pub fn coverage_probability(self, sigma: f64, n: usize) -> f64 {
        regularized_lower_gamma(0.5 * n as f64, 0.5 * self.squared_radius(sigma))
    }
}

/// `P(a, x) = gamma(a, x) / Gamma(a)` by its power series (converges for all `x >= 0`;
/// used for `x` of order 1-10 here).
fn regularized_lower_gamma(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let mut term = 1.0 / a;
    let mut sum = term;
    let mut k = 1.0;
    while term > 1e-17 * sum && k < 10_000.0 {
        term *= x / (a + k);
        sum += term;
        k += 1.0;
    }
    (sum.ln() + a * x.ln() - x - rnmpc_model::special::ln_gamma(a))
        .exp()
        .min(1.0)
}

/// The feedback gain `K_k` used in the covariance propagation.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum FeedbackGain {
    /// Time-varying discrete LQR on the linearisation of `f(., ., 0)` along the reference,
    /// undiscounted backward Riccati recursion with `P_N = Q_f`, recomputed at every call.
    Lqr {
        /// Diagonal of the LQR state weight `Q`.
        state_weights: Vec<f64>,
        /// Diagonal of the LQR input weight `R` (positive).
        input_weights: Vec<f64>,
        /// Diagonal of the terminal weight `Q_f`.
        terminal_weights: Vec<f64>,
    },
    /// One gain for every stage, row-major `nu x nx`.
    Constant(Vec<f64>),
    /// `K = 0`.
    Zero,
}

/// Options of the transcription.
#[derive(Debug, Clone, PartialEq)]
pub struct OcpConfig {
    /// Horizon `N >= 1`.
    pub horizon: usize,
    /// Robust or nominal.
    pub scheme: Scheme,
    /// Margin function (robust scheme).
    pub margin: Margin,
    /// `eps > 0` of `sqrt(q + eps)`.
    pub sqrt_eps: f64,
    /// Discount `gamma` in `(0, 1]`.
    pub discount: f64,
    /// Slack weights `w` of stages `0..N-1` (one per constraint row of `h`).
    pub slack_weights: Vec<f64>,
    /// Slack weights `w_f` of stage `N`.
    pub terminal_slack_weights: Vec<f64>,
    /// Lower input bounds (length `nu`; `-inf` allowed).
    pub input_lower: Vec<f64>,
    /// Upper input bounds.
    pub input_upper: Vec<f64>,
    /// Feedback gain of the covariance propagation.
    pub feedback: FeedbackGain,
}

/// Bad OCP configuration or data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum OcpError {
    /// A configuration field is out of its domain.
    #[error("invalid OCP option `{field}`: {reason}")]
    InvalidOption {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// Data passed to the OCP has the wrong length.
    #[error("`{what}` has length {got}, expected {expected}")]
    DimensionMismatch {
        /// What.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// Data passed to the OCP is not finite or out of its domain.
    #[error("invalid OCP data `{what}`: {reason}")]
    InvalidData {
        /// What.
        what: &'static str,
        /// What is wrong.
        reason: String,
    },
}

fn option(field: &'static str, reason: impl Into<String>) -> OcpError {
    OcpError::InvalidOption {
        field,
        reason: reason.into(),
    }
}

impl OcpConfig {
    /// Checks the options against the model's `nx`, `nu` and constraint count `nh`.
    ///
    /// # Errors
    /// [`OcpError::InvalidOption`] naming the field.
    pub fn validate(&self, nx: usize, nu: usize, nh: usize) -> Result<(), OcpError> {
        if self.horizon == 0 {
            return Err(option("horizon", "must be at least 1"));
        }
        if !(self.sqrt_eps.is_finite() && self.sqrt_eps > 0.0) {
            return Err(option(
                "sqrt_eps",
                format!("must be positive, got {}", self.sqrt_eps),
            ));
        }
        if !(self.discount > 0.0 && self.discount <= 1.0) {
            return Err(option(
                "discount",
                format!("must be in (0, 1], got {}", self.discount),
            ));
        }
        for (field, w) in [
            ("slack_weights", &self.slack_weights),
            ("terminal_slack_weights", &self.terminal_slack_weights),
        ] {
            if w.len() != nh {
                return Err(option(
                    field,
                    format!("has {} entries, expected {nh}", w.len()),
                ));
            }
            if w.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(option(field, "entries must be finite and non-negative"));
            }
        }
        if self.input_lower.len() != nu || self.input_upper.len() != nu {
            return Err(option(
                "input_lower",
                format!("bounds must have {nu} entries"),
            ));
        }
        for i in 0..nu {
            if self.input_lower[i].is_nan()
                || self.input_upper[i].is_nan()
                || self.input_lower[i] > self.input_upper[i]
            {
                return Err(option(
                    "input_lower",
                    format!(
                        "entry {i}: lower {} must not exceed upper {}",
                        self.input_lower[i], self.input_upper[i]
                    ),
                ));
            }
        }
        match &self.feedback {
            FeedbackGain::Lqr {
                state_weights,
                input_weights,
                terminal_weights,
            } => {
                if state_weights.len() != nx
                    || terminal_weights.len() != nx
                    || input_weights.len() != nu
                {
                    return Err(option("feedback", "LQR weights have the wrong length"));
                }
                if state_weights
                    .iter()
                    .chain(terminal_weights)
                    .any(|v| !(v.is_finite() && *v >= 0.0))
                    || input_weights.iter().any(|v| !(v.is_finite() && *v > 0.0))
                {
                    return Err(option(
                        "feedback",
                        "LQR weights must be finite, Q and Q_f non-negative, R positive",
                    ));
                }
            }
            FeedbackGain::Constant(k) => {
                if k.len() != nu * nx || k.iter().any(|v| !v.is_finite()) {
                    return Err(option(
                        "feedback",
                        format!("constant gain needs {} finite entries", nu * nx),
                    ));
                }
            }
            FeedbackGain::Zero => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_probabilities_of_the_two_margins() {
        // Radius margin: P(chi2_3 <= 2.65^2) = 0.9288 (the paper's "about 93 %").
        let p = Margin::Radius.coverage_probability(2.65, 3);
        assert!((p - 0.928_8).abs() < 5e-4, "{p}");
        // Paper margin: P(chi2_3 <= 5.3) = 0.8489.
        let p = Margin::Paper.coverage_probability(2.65, 3);
        assert!((p - 0.848_9).abs() < 5e-4, "{p}");
        // Closed form for n = 3: erf(sqrt(q/2)) - sqrt(2q/pi) exp(-q/2), q = 1: 0.198748.
        let p = regularized_lower_gamma(1.5, 0.5);
        assert!((p - 0.198_748_043).abs() < 1e-8, "{p}");
        assert!((rnmpc_model::special::ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
    }
}
