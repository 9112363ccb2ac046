//! Paired comparisons with Student-t confidence intervals.
//!
//! A controller is judged against a reference on the same `n` plant seeds (common random
//! numbers: seed `i` gives both runs the same disturbance sequence). With `x_i` the
//! candidate's and `y_i` the reference's mean lap cost on seed `i`, the paired
//! differences `d_i = x_i - y_i` have mean `dbar`, sample standard deviation
//! `s = sqrt(sum (d_i - dbar)^2 / (n - 1))`, and the 95 % interval
//!
//! ```text
//!   dbar -+ t_{0.975, n-1} s / sqrt(n),
//! ```
//!
//! `t_{q, nu}` the `q` quantile of Student's t with `nu` degrees of freedom. The
//! quantile is computed from the distribution function
//! `P(T <= t) = 1 - I_{nu / (nu + t^2)}(nu / 2, 1 / 2) / 2` (`t >= 0`), with the
//! regularised incomplete beta function `I_x(a, b)` by its continued fraction (modified
//! Lentz) and `ln Gamma` of `rnmpc_model::special`, and inverted by bisection to a
//! relative `1e-12`.

use rnmpc_model::special::ln_gamma;

/// The continued fraction of `I_x(a, b)` (modified Lentz).
fn beta_continued_fraction(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function `I_x(a, b)`, `0 <= x <= 1`.
fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_continued_fraction(a, b, x) / a
    } else {
        1.0 - front * beta_continued_fraction(b, a, 1.0 - x) / b
    }
}

/// `P(T <= t)` for Student's t with `nu > 0` degrees of freedom.
pub fn student_t_cdf(t: f64, nu: f64) -> f64 {
    let tail = 0.5 * incomplete_beta(0.5 * nu, 0.5, nu / (nu + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The `q` quantile of Student's t with `nu > 0` degrees of freedom, `0 < q < 1`
/// (`NaN` outside that domain).
pub fn student_t_quantile(q: f64, nu: f64) -> f64 {
    if !(q > 0.0 && q < 1.0 && nu > 0.0) {
        return f64::NAN;
    }
    if q < 0.5 {
        return -student_t_quantile(1.0 - q, nu);
    }
    if q == 0.5 {
        return 0.0;
    }
    let mut hi = 1.0;
    while student_t_cdf(hi, nu) < q {
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, nu) < q {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The mean paired difference of a candidate against a reference and its confidence
/// interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedChange {
    /// Number of pairs `n`.
    pub n: usize,
    /// `dbar`, the mean of `d_i = x_i - y_i`.
    pub mean: f64,
    /// The sample standard deviation of the `d_i` (`NaN` for `n < 2`).
    pub std: f64,
    /// The half-width `t_{(1 + level) / 2, n - 1} s / sqrt(n)` (`NaN` for `n < 2`).
    pub half_width: f64,
    /// The confidence level, e.g. `0.95`.
    pub level: f64,
    /// The mean of the reference's values `y_i` (to state the change relative to it).
    pub reference_mean: f64,
}

impl PairedChange {
    /// The paired change of `candidate` against `reference` at confidence `level`.
    /// The slices must have the same length (extra entries of the longer are ignored).
    pub fn of(candidate: &[f64], reference: &[f64], level: f64) -> Self {
        let n = candidate.len().min(reference.len());
        let d: Vec<f64> = candidate
            .iter()
            .zip(reference)
            .map(|(x, y)| x - y)
            .collect();
        let nf = n as f64;
        let mean = d.iter().sum::<f64>() / nf;
        let reference_mean = reference[..n].iter().sum::<f64>() / nf;
        let (std, half_width) = if n >= 2 {
            let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0);
            let s = var.sqrt();
            let t = student_t_quantile(0.5 * (1.0 + level), nf - 1.0);
            (s, t * s / nf.sqrt())
        } else {
            (f64::NAN, f64::NAN)
        };
        Self {
            n,
            mean,
            std,
            half_width,
            level,
            reference_mean,
        }
    }

    /// The interval's lower end.
    pub fn lower(&self) -> f64 {
        self.mean - self.half_width
    }

    /// The interval's upper end.
    pub fn upper(&self) -> f64 {
        self.mean + self.half_width
    }

    /// The mean change relative to the reference's mean, in percent.
    pub fn percent(&self) -> f64 {
        100.0 * self.mean / self.reference_mean
    }

    /// What the interval says: [`Verdict::Lower`] when it lies wholly below zero,
    /// [`Verdict::Higher`] wholly above, [`Verdict::Undecided`] otherwise (also for
    /// fewer than two pairs).
    pub fn verdict(&self) -> Verdict {
        if self.upper() < 0.0 {
            Verdict::Lower
        } else if self.lower() > 0.0 {
            Verdict::Higher
        } else {
            Verdict::Undecided
        }
    }
}

/// The sign of a paired change, as far as its interval decides it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The whole interval is below zero: the candidate's cost is lower.
    Lower,
    /// The whole interval is above zero: the candidate's cost is higher.
    Higher,
    /// The interval contains zero (or is undefined).
    Undecided,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % critical values (e.g. Abramowitz and Stegun, table 26.10).
        for (nu, t) in [
            (1.0, 12.706_204_736),
            (2.0, 4.302_652_730),
            (4.0, 2.776_445_105),
            (9.0, 2.262_157_163),
            (30.0, 2.042_272_456),
            (1000.0, 1.962_339_081),
        ] {
            let q = student_t_quantile(0.975, nu);
            assert!((q - t).abs() < 1e-8 * t, "nu = {nu}: {q} against {t}");
        }
        // One-sided 99 %, nu = 5: 3.364930.
        assert!((student_t_quantile(0.99, 5.0) - 3.364_929_997).abs() < 1e-8);
        assert!((student_t_quantile(0.025, 4.0) + 2.776_445_105).abs() < 1e-8);
        assert!(student_t_quantile(1.0, 4.0).is_nan());
    }

    #[test]
    fn t_cdf_is_a_distribution_function() {
        assert!((student_t_cdf(0.0, 3.0) - 0.5).abs() < 1e-15);
        // nu = 1 is the Cauchy distribution: 1/2 + atan(t) / pi.
        for t in [-3.0, -0.5, 0.7, 10.0] {
            let exact = 0.5 + f64::atan(t) / std::f64::consts::PI;
            assert!((student_t_cdf(t, 1.0) - exact).abs() < 1e-13, "t = {t}");
        }
    }

    #[test]
    fn paired_interval_against_a_hand_computation() {
        // d = (-0.2, -0.1, -0.3, -0.15, -0.25): mean -0.2, s^2 = 0.00625,
        // s = 0.0790569, half-width 2.7764451 * 0.0790569 / sqrt(5) = 0.0981622.
        let y = [16.0, 16.5, 15.8, 17.1, 16.2];
        let x = [15.8, 16.4, 15.5, 16.95, 15.95];
        let c = PairedChange::of(&x, &y, 0.95);
        assert_eq!(c.n, 5);
        assert!((c.mean + 0.2).abs() < 1e-12);
        assert!((c.std - 0.079_056_941_504).abs() < 1e-9);
        assert!((c.half_width - 0.098_162_158).abs() < 1e-8);
        assert_eq!(c.verdict(), Verdict::Lower);
        assert!((c.reference_mean - 16.32).abs() < 1e-12);
        let flat = PairedChange::of(&[1.0, 2.0], &[1.5, 1.5], 0.95);
        assert_eq!(flat.verdict(), Verdict::Undecided);
        let one = PairedChange::of(&[1.0], &[0.0], 0.95);
        assert!(one.half_width.is_nan());
        assert_eq!(one.verdict(), Verdict::Undecided);
    }
}
