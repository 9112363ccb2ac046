//! Second-order jets in `N` directions: one evaluation gives a function's value, its `N`
//! first and its `N (N + 1) / 2` second directional derivatives.
//!
//! A [`Jet<N>`] carries `(v, g, H)` for a quantity `v(t)` of `t in R^N` at `t = 0`:
//! `g_i = dv/dt_i`, `H_ij = d2v/dt_i dt_j` (only the upper triangle `i <= j` is kept;
//! the entries below the diagonal stay zero). The rules are
//!
//! ```text
//!   (a + b)  = (a_v + b_v,  a_g + b_g,  a_H + b_H)
//!   (a b)_g  = a_g b_v + b_g a_v
//!   (a b)_H  = b_H a_v + a_g b_g' + b_g a_g' + a_H b_v        (entry by entry, i <= j)
//!   phi(a)   = (phi(a_v),  phi'(a_v) a_g,  phi'(a_v) a_H + phi''(a_v) a_g a_g')
//! ```
//!
//! which are `num_dual`'s `Dual` (for `g`) and `HyperDual` (for `H_ij`, with
//! `eps1 = e_i`, `eps2 = e_j`) rules written with the same operations in the same order:
//! a jet evaluation gives **bit for bit** what the `N` `Dual64` passes and the
//! `N (N + 1) / 2` `HyperDual64` passes give, in one pass, with the value part (and its
//! `sin`/`cos`) computed once instead of once per pass.
//!
//! A jet is not a [`crate::Scalar`] (it does not implement `num_dual::DualNum`); a model
//! opts in by writing its Jacobians over [`Arithmetic`] (implemented by every
//! [`crate::Scalar`] and by [`Jet`]) and overriding [`crate::Dynamics::jacobians_jet`] /
//! [`crate::InequalityConstraints::jacobians_jet`], as [`crate::unicycle`] and
//! [`crate::obstacles`] do. Callers fall back to `HyperDual64` passes for models that do
//! not.
//!
//! A [`CrossJet<A, B>`] is a jet in `A + B` directions that keeps only the second
//! derivatives with one of the last `B` directions in them (`A B + B (B + 1) / 2` of
//! them, not the `A (A + 1) / 2` among the first `A`), by the same rules: the derivatives
//! of the model's Jacobians in the state-input and disturbance directions that the
//! sensitivities need ([`crate::Dynamics::jacobians_cross`]).

use std::ops::{Add, Div, Mul, Neg, Sub};

use crate::Scalar;

/// The arithmetic a model's Jacobians are written with, shared by every [`Scalar`] and by
/// [`Jet`]: ring operations, operations with `f64` constants on the right, constants and
/// `sin`/`cos`.
pub trait Arithmetic:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// The constant `value` (all derivative parts zero).
    fn constant(value: f64) -> Self;
    /// `(sin a, cos a)`.
    fn sine_cosine(self) -> (Self, Self);
}

impl<S: Scalar> Arithmetic for S {
    #[inline]
    fn constant(value: f64) -> Self {
        S::cst(value)
    }
    #[inline]
    fn sine_cosine(self) -> (Self, Self) {
        num_dual::DualNum::sin_cos(&self)
    }
}

/// A second-order jet in `N` directions; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jet<const N: usize> {
    /// The value `v`.
    pub re: f64,
    /// The first derivatives `g_i = dv/dt_i`.
    pub g: [f64; N],
    /// The second derivatives `H_ij = d2v/dt_i dt_j`, `i <= j` (zero below the diagonal).
    pub h: [[f64; N]; N],
}

impl<const N: usize> Jet<N> {
    /// The constant `re`.
    #[inline]
    pub fn cst(re: f64) -> Self {
        Self {
            re,
            g: [0.0; N],
            h: [[0.0; N]; N],
        }
    }

    /// The independent variable `t_i` shifted to `re`: `g = e_i`, `H = 0`.
    #[inline]
    pub fn variable(re: f64, i: usize) -> Self {
        let mut j = Self::cst(re);
        j.g[i] = 1.0;
        j
    }

    /// `phi(self)` from `f0 = phi(v)`, `f1 = phi'(v)`, `f2 = phi''(v)`.
    #[inline]
    fn chain(&self, f0: f64, f1: f64, f2: f64) -> Self {
        let mut out = Self::cst(f0);
        for i in 0..N {
            out.g[i] = self.g[i] * f1;
            for j in i..N {
                out.h[i][j] = self.h[i][j] * f1 + self.g[i] * self.g[j] * f2;
            }
        }
        out
    }

    /// Every part times `f`.
    #[inline]
    fn scaled(mut self, f: f64) -> Self {
        self.re *= f;
        for i in 0..N {
            self.g[i] *= f;
            for j in i..N {
                self.h[i][j] *= f;
            }
        }
        self
    }

    /// Every part combined with `other`'s by `op`.
    #[inline]
    fn zip(mut self, other: Self, op: impl Fn(f64, f64) -> f64) -> Self {
        self.re = op(self.re, other.re);
        for i in 0..N {
            self.g[i] = op(self.g[i], other.g[i]);
            for j in i..N {
                self.h[i][j] = op(self.h[i][j], other.h[i][j]);
            }
        }
        self
    }
}

impl<const N: usize> Add for Jet<N> {
    type Output = Self;
    #[inline]
    fn add(self, other: Self) -> Self {
        self.zip(other, |a, b| a + b)
    }
}

impl<const N: usize> Sub for Jet<N> {
    type Output = Self;
    #[inline]
    fn sub(self, other: Self) -> Self {
        self.zip(other, |a, b| a - b)
    }
}

impl<const N: usize> Mul for Jet<N> {
    type Output = Self;
    /// The product rule, in `HyperDual`'s order of operations.
    #[inline]
    fn mul(self, b: Self) -> Self {
        let a = self;
        let mut out = Self::cst(a.re * b.re);
        for i in 0..N {
            out.g[i] = b.g[i] * a.re + a.g[i] * b.re;
            for j in i..N {
                out.h[i][j] =
                    b.h[i][j] * a.re + a.g[i] * b.g[j] + b.g[i] * a.g[j] + a.h[i][j] * b.re;
            }
        }
        out
    }
}

impl<const N: usize> Neg for Jet<N> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self.scaled(-1.0)
    }
}

impl<const N: usize> Add<f64> for Jet<N> {
    type Output = Self;
    #[inline]
    fn add(mut self, c: f64) -> Self {
        self.re += c;
        self
    }
}

impl<const N: usize> Sub<f64> for Jet<N> {
    type Output = Self;
    #[inline]
    fn sub(mut self, c: f64) -> Self {
        self.re -= c;
        self
    }
}

impl<const N: usize> Mul<f64> for Jet<N> {
    type Output = Self;
    #[inline]
    fn mul(self, c: f64) -> Self {
        self.scaled(c)
    }
}

impl<const N: usize> Div<f64> for Jet<N> {
    type Output = Self;
    /// Every part divided by `c` (as `num_dual` does, not times `1 / c`).
    #[inline]
    fn div(mut self, c: f64) -> Self {
        self.re /= c;
        for i in 0..N {
            self.g[i] /= c;
            for j in i..N {
                self.h[i][j] /= c;
            }
        }
        self
    }
}

impl<const N: usize> Arithmetic for Jet<N> {
    #[inline]
    fn constant(value: f64) -> Self {
        Self::cst(value)
    }
    /// `sin`: `phi' = cos`, `phi'' = -sin`; `cos`: `phi' = -sin`, `phi'' = -cos`.
    #[inline]
    fn sine_cosine(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (self.chain(s, c, -s), self.chain(c, -s, -c))
    }
}

/// A second-order jet in `A + B` directions `t = (s, r)` that keeps only the second
/// derivatives with an `r` in them: the cross pairs `(s_i, r_j)` and the pairs
/// `(r_i, r_j)`, `i <= j`, not `(s_i, s_j)`.
///
/// The sensitivities need exactly these of the model's Jacobians, `s` the state and
/// input directions and `r` the disturbance: a [`Jet<N>`] over all `A + B` directions
/// would also carry the `A (A + 1) / 2` pairs nobody reads. The rules are [`Jet`]'s,
/// entry by entry, so that one evaluation gives **bit for bit** what the `A B + B (B +
/// 1) / 2` `HyperDual64` passes (`eps1` along `s_i` or `r_i`, `eps2` along `r_j`) give,
/// and their first derivatives what `Dual64` passes give.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossJet<const A: usize, const B: usize> {
    /// The value.
    pub re: f64,
    /// The first derivatives along `s`.
    pub gs: [f64; A],
    /// The first derivatives along `r`.
    pub gr: [f64; B],
    /// `d2 / ds_i dr_j` at `[i][j]`.
    pub hsr: [[f64; B]; A],
    /// `d2 / dr_i dr_j` at `[i][j]`, `i <= j` (zero below the diagonal).
    pub hrr: [[f64; B]; B],
}

impl<const A: usize, const B: usize> CrossJet<A, B> {
    /// The constant `re`.
    #[inline]
    pub fn cst(re: f64) -> Self {
        Self {
            re,
            gs: [0.0; A],
            gr: [0.0; B],
            hsr: [[0.0; B]; A],
            hrr: [[0.0; B]; B],
        }
    }

    /// The independent variable `s_i` shifted to `re`.
    #[inline]
    pub fn along_s(re: f64, i: usize) -> Self {
        let mut j = Self::cst(re);
        j.gs[i] = 1.0;
        j
    }

    /// The independent variable `r_i` shifted to `re`.
    #[inline]
    pub fn along_r(re: f64, i: usize) -> Self {
        let mut j = Self::cst(re);
        j.gr[i] = 1.0;
        j
    }

    /// Every part mapped by `op(self's part, other's part)` (`other` may be `self`).
    #[inline]
    fn zip(mut self, other: &Self, op: impl Fn(f64, f64) -> f64) -> Self {
        self.re = op(self.re, other.re);
        for i in 0..A {
            self.gs[i] = op(self.gs[i], other.gs[i]);
            for j in 0..B {
                self.hsr[i][j] = op(self.hsr[i][j], other.hsr[i][j]);
            }
        }
        for i in 0..B {
            self.gr[i] = op(self.gr[i], other.gr[i]);
            for j in i..B {
                self.hrr[i][j] = op(self.hrr[i][j], other.hrr[i][j]);
            }
        }
        self
    }

    /// `phi(self)` from `f0 = phi(v)`, `f1 = phi'(v)`, `f2 = phi''(v)` ([`Jet`]'s rule).
    #[inline]
    fn chain(&self, f0: f64, f1: f64, f2: f64) -> Self {
        let mut out = Self::cst(f0);
        for i in 0..A {
            out.gs[i] = self.gs[i] * f1;
            for j in 0..B {
                out.hsr[i][j] = self.hsr[i][j] * f1 + self.gs[i] * self.gr[j] * f2;
            }
        }
        for i in 0..B {
            out.gr[i] = self.gr[i] * f1;
            for j in i..B {
                out.hrr[i][j] = self.hrr[i][j] * f1 + self.gr[i] * self.gr[j] * f2;
            }
        }
        out
    }
}

impl<const A: usize, const B: usize> Add for CrossJet<A, B> {
    type Output = Self;
    #[inline]
    fn add(self, other: Self) -> Self {
        self.zip(&other, |a, b| a + b)
    }
}

impl<const A: usize, const B: usize> Sub for CrossJet<A, B> {
    type Output = Self;
    #[inline]
    fn sub(self, other: Self) -> Self {
        self.zip(&other, |a, b| a - b)
    }
}

impl<const A: usize, const B: usize> Mul for CrossJet<A, B> {
    type Output = Self;
    /// [`Jet`]'s product rule (`HyperDual`'s order of operations).
    #[inline]
    fn mul(self, b: Self) -> Self {
        let a = self;
        let mut out = Self::cst(a.re * b.re);
        for i in 0..A {
            out.gs[i] = b.gs[i] * a.re + a.gs[i] * b.re;
            for j in 0..B {
                out.hsr[i][j] =
                    b.hsr[i][j] * a.re + a.gs[i] * b.gr[j] + b.gs[i] * a.gr[j] + a.hsr[i][j] * b.re;
            }
        }
        for i in 0..B {
            out.gr[i] = b.gr[i] * a.re + a.gr[i] * b.re;
            for j in i..B {
                out.hrr[i][j] =
                    b.hrr[i][j] * a.re + a.gr[i] * b.gr[j] + b.gr[i] * a.gr[j] + a.hrr[i][j] * b.re;
            }
        }
        out
    }
}

impl<const A: usize, const B: usize> Neg for CrossJet<A, B> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        self * -1.0
    }
}

impl<const A: usize, const B: usize> Add<f64> for CrossJet<A, B> {
    type Output = Self;
    #[inline]
    fn add(mut self, c: f64) -> Self {
        self.re += c;
        self
    }
}

impl<const A: usize, const B: usize> Sub<f64> for CrossJet<A, B> {
    type Output = Self;
    #[inline]
    fn sub(mut self, c: f64) -> Self {
        self.re -= c;
        self
    }
}

impl<const A: usize, const B: usize> Mul<f64> for CrossJet<A, B> {
    type Output = Self;
    #[inline]
    fn mul(self, c: f64) -> Self {
        self.zip(&self, |a, _| a * c)
    }
}

impl<const A: usize, const B: usize> Div<f64> for CrossJet<A, B> {
    type Output = Self;
    /// Every part divided by `c` (as `num_dual` does, not times `1 / c`).
    #[inline]
    fn div(self, c: f64) -> Self {
        self.zip(&self, |a, _| a / c)
    }
}

impl<const A: usize, const B: usize> Arithmetic for CrossJet<A, B> {
    #[inline]
    fn constant(value: f64) -> Self {
        Self::cst(value)
    }
    /// As [`Jet`]'s.
    #[inline]
    fn sine_cosine(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (self.chain(s, c, -s), self.chain(c, -s, -c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{Dual64, HyperDual64};

    /// A function using every operation of [`Arithmetic`].
    fn f<S: Arithmetic>(t: &[S]) -> S {
        let (s, c) = (t[0] * 0.7 + t[1]).sine_cosine();
        let q = (t[2] - 0.3) / 1.7 + S::constant(2.0);
        -(s * q * t[1]) + c * c * t[2] + (t[0] + 0.5) * t[0] - t[1] * 3.0
    }

    /// One jet pass equals the `Dual64` passes (first derivatives) and the
    /// `HyperDual64` passes (second) exactly.
    #[test]
    fn jet_equals_dual_and_hyperdual_passes_bitwise() {
        let y = [0.4, -1.3, 0.9];
        let jets: Vec<Jet<3>> = (0..3).map(|i| Jet::variable(y[i], i)).collect();
        let j = f(&jets);
        assert_eq!(j.re.to_bits(), f(&y).to_bits());
        for i in 0..3 {
            let mut d: Vec<Dual64> = y.iter().map(|&v| Dual64::from_re(v)).collect();
            d[i].eps = 1.0;
            assert_eq!(j.g[i].to_bits(), f(&d).eps.to_bits(), "g_{i}");
            for k in i..3 {
                let mut hd: Vec<HyperDual64> = y.iter().map(|&v| HyperDual64::from_re(v)).collect();
                hd[i].eps1 = 1.0;
                hd[k].eps2 = 1.0;
                let r = f(&hd);
                assert_eq!(j.h[i][k].to_bits(), r.eps1eps2.to_bits(), "H_{i}{k}");
                assert_eq!(j.h[k][i], if k == i { j.h[i][i] } else { 0.0 });
            }
        }
    }

    /// One cross-jet pass equals the `Dual64` passes (first derivatives) and the
    /// `HyperDual64` passes of the pairs it keeps exactly; the others stay zero.
    #[test]
    fn cross_jet_equals_the_dual_and_hyperdual_passes_bitwise() {
        let y = [0.4, -1.3, 0.9];
        // s = (t_0), r = (t_1, t_2)
        let jets: Vec<CrossJet<1, 2>> = vec![
            CrossJet::along_s(y[0], 0),
            CrossJet::along_r(y[1], 0),
            CrossJet::along_r(y[2], 1),
        ];
        let j = f(&jets);
        assert_eq!(j.re.to_bits(), f(&y).to_bits());
        let g = [j.gs[0], j.gr[0], j.gr[1]];
        for i in 0..3 {
            let mut d: Vec<Dual64> = y.iter().map(|&v| Dual64::from_re(v)).collect();
            d[i].eps = 1.0;
            assert_eq!(g[i].to_bits(), f(&d).eps.to_bits(), "g_{i}");
            for k in i.max(1)..3 {
                let mut hd: Vec<HyperDual64> = y.iter().map(|&v| HyperDual64::from_re(v)).collect();
                hd[i].eps1 = 1.0;
                hd[k].eps2 = 1.0;
                let r = f(&hd).eps1eps2;
                let h = if i == 0 {
                    j.hsr[0][k - 1]
                } else {
                    j.hrr[i - 1][k - 1]
                };
                assert_eq!(h.to_bits(), r.to_bits(), "H_{i}{k}");
            }
        }
        assert_eq!(j.hrr[1][0], 0.0);
        assert!(j.hsr[0].iter().chain(&j.hrr[0]).all(|h| *h != 0.0));
    }
}
