//! The scalar type models are written over.
//!
//! `f64` for plain evaluation; `num_dual::Dual64` for first derivatives,
//! `num_dual::HyperDual64` for second derivatives, and any nesting of them
//! (`Dual<HyperDual64>`, ...) for higher ones. Write models with the arithmetic of
//! [`num_dual::DualNum`] (`sin`, `cos`, `sqrt`, `exp`, operators with `f64` on the
//! right-hand side), and convert constants with [`Scalar::cst`].

use num_dual::DualNum;

/// A real scalar or a (nested) dual number over `f64`.
pub trait Scalar: DualNum<Primitive = f64> + Copy {
    /// A constant of this type (all derivative parts zero).
    #[inline]
    fn cst(value: f64) -> Self {
        Self::from(value)
    }

    /// The real (value) part, all derivative parts dropped.
    #[inline]
    fn value(&self) -> f64 {
        self.re()
    }
}

impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}
