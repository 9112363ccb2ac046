//! Tied parameters: learning in a reduced parameter vector `phi` whose entries stand for
//! groups of the approximator's parameters.
//!
//! A tie map `t` (length `p`, values in `0..r`, every value used) says that parameter
//! `i` of the wrapped approximator is `theta_i = phi_{t(i)}`, i.e. `theta = T phi` with
//! `T_ij = 1` if `t(i) = j`, else 0. By the chain rule
//!
//! ```text
//!   grad_phi Q  = T' grad_theta Q,        (grad_phi Q)_j   = sum_{i: t(i) = j} (grad_theta Q)_i,
//!   H_phi(Q)    = T' H_theta(Q) T,        (H_phi)_{jl}     = sum_{t(i) = j, t(k) = l} (H_theta)_{ik},
//! ```
//!
//! and the same for `V`. The use in this project: a symmetric weight matrix `M`, whose
//! entries `M_ab` and `M_ba` are one parameter, since only the symmetric part of `M`
//! enters a quadratic form `tr(H M Sigma)` with symmetric `H` and `Sigma` (the
//! antisymmetric directions are exact null directions of the LSTDQ matrix `A`).
//!
//! [`TiedParameters::new`] starts from the least-squares reduction of the wrapped
//! approximator's current `theta`: `phi_j` is the mean of its group (`phi = (T'T)^-1 T'
//! theta`), and the wrapped approximator is set to `T phi`. Step constraints carry over
//! ([`TiedParameters::reduce_constraints`]) when every constrained parameter is a group
//! of its own.

use crate::approximator::{
    EvaluationFailure, HessianKind, QApproximator, QEvaluation, ValueEvaluation, check_parameters,
};
use crate::error::ParameterError;
use crate::policy::{PolicyApproximator, PolicyEvaluation};
use crate::projection::{PsdBlock, StepConstraints};

/// An approximator seen through a tie map (module docs).
#[derive(Debug, Clone)]
pub struct TiedParameters<A> {
    inner: A,
    /// `tie[i]`: the reduced parameter of the wrapped parameter `i`.
    tie: Vec<usize>,
    /// For each reduced parameter, the first wrapped parameter of its group.
    first: Vec<usize>,
    /// `phi`.
    reduced: Vec<f64>,
    /// `T phi` (scratch, length `p`).
    full: Vec<f64>,
    /// `tie[i] = i` for all `i`: the derivatives pass through unchanged.
    identity: bool,
}

impl<A: QApproximator> TiedParameters<A> {
    /// Wraps `inner` with the tie map `tie` (module docs), starting from the group means
    /// of its current parameters.
    ///
    /// # Errors
    /// [`ParameterError::WrongLength`] if `tie` does not have one entry per parameter of
    /// `inner`, [`ParameterError::Rejected`] if a reduced index is unused or `inner`
    /// rejects the group means.
    pub fn new(mut inner: A, tie: Vec<usize>) -> Result<Self, ParameterError> {
        let current = inner.parameters().to_vec();
        Self::build(tie, &current, |full| inner.set_parameters(full)).map(|t| t.with(inner))
    }
}

/// The tie map's data of a [`TiedParameters`] before its approximator is attached.
struct TieParts {
    tie: Vec<usize>,
    first: Vec<usize>,
    reduced: Vec<f64>,
    full: Vec<f64>,
    identity: bool,
}

impl TieParts {
    fn with<A>(self, inner: A) -> TiedParameters<A> {
        TiedParameters {
            inner,
            tie: self.tie,
            first: self.first,
            reduced: self.reduced,
            full: self.full,
            identity: self.identity,
        }
    }
}

impl<A> TiedParameters<A> {
    /// The group means of `current` under `tie`, set into the wrapped approximator by
    /// `set`.
    fn build(
        tie: Vec<usize>,
        current: &[f64],
        set: impl FnOnce(&[f64]) -> Result<(), ParameterError>,
    ) -> Result<TieParts, ParameterError> {
        let p = current.len();
        if tie.len() != p {
            return Err(ParameterError::WrongLength {
                expected: p,
                found: tie.len(),
            });
        }
        let r = tie.iter().map(|&j| j + 1).max().unwrap_or(0);
        let mut first = vec![usize::MAX; r];
        let mut count = vec![0usize; r];
        let mut sum = vec![0.0; r];
        for (i, (&j, &v)) in tie.iter().zip(current).enumerate() {
            if first[j] == usize::MAX {
                first[j] = i;
            }
            count[j] += 1;
            sum[j] += v;
        }
        if let Some(j) = count.iter().position(|&c| c == 0) {
            return Err(ParameterError::Rejected(format!(
                "tie map: reduced parameter {j} stands for no parameter"
            )));
        }
        let reduced: Vec<f64> = sum.iter().zip(&count).map(|(s, &c)| s / c as f64).collect();
        let full: Vec<f64> = tie.iter().map(|&j| reduced[j]).collect();
        set(&full)?;
        let identity = tie.iter().enumerate().all(|(i, &j)| i == j);
        Ok(TieParts {
            tie,
            first,
            reduced,
            full,
            identity,
        })
    }
}

impl<A: PolicyApproximator> TiedParameters<A> {
    /// Wraps the policy `inner` with the tie map `tie`, as [`TiedParameters::new`] does
    /// a Q-function approximator.
    ///
    /// # Errors
    /// As [`TiedParameters::new`].
    pub fn new_policy(mut inner: A, tie: Vec<usize>) -> Result<Self, ParameterError> {
        let current = inner.parameters().to_vec();
        Self::build(tie, &current, |full| inner.set_parameters(full)).map(|t| t.with(inner))
    }
}

impl<A: QApproximator> TiedParameters<A> {
    /// No tie: `phi = theta`.
    ///
    /// # Errors
    /// As [`TiedParameters::new`] (only if `inner` rejects its own parameters).
    pub fn identity(inner: A) -> Result<Self, ParameterError> {
        let p = inner.num_parameters();
        Self::new(inner, (0..p).collect())
    }
}

impl<A> TiedParameters<A> {
    /// The wrapped approximator.
    pub fn inner(&self) -> &A {
        &self.inner
    }

    /// The wrapped approximator, mutable (changing its parameters directly desynchronises
    /// `phi`: use [`QApproximator::set_parameters`] instead).
    pub fn inner_mut(&mut self) -> &mut A {
        &mut self.inner
    }

    /// The tie map.
    pub fn tie(&self) -> &[usize] {
        &self.tie
    }

    /// `theta = T phi` for a reduced vector (or `T d` for a reduced step).
    ///
    /// # Errors
    /// [`ParameterError::WrongLength`] for a vector of the wrong length.
    pub fn expand(&self, phi: &[f64]) -> Result<Vec<f64>, ParameterError> {
        if phi.len() != self.reduced.len() {
            return Err(ParameterError::WrongLength {
                expected: self.reduced.len(),
                found: phi.len(),
            });
        }
        Ok(self.tie.iter().map(|&j| phi[j]).collect())
    }

    /// Step constraints on the wrapped parameters, as constraints on `phi`. A group
    /// whose members are all non-negative-constrained is one non-negative reduced
    /// parameter.
    ///
    /// # Errors
    /// [`ParameterError::Rejected`] if a constrained parameter shares its group with
    /// another parameter that is not constrained the same way (its constraint would bind
    /// the whole group), or an index is out of range.
    pub fn reduce_constraints(
        &self,
        constraints: &StepConstraints,
    ) -> Result<StepConstraints, ParameterError> {
        let mut count = vec![0usize; self.reduced.len()];
        for &j in &self.tie {
            count[j] += 1;
        }
        let map = |i: usize| -> Result<usize, ParameterError> {
            let j = *self.tie.get(i).ok_or_else(|| {
                ParameterError::Rejected(format!("constraint on parameter {i}: out of range"))
            })?;
            if count[j] != 1 {
                return Err(ParameterError::Rejected(format!(
                    "constraint on parameter {i}, which is tied to others"
                )));
            }
            Ok(j)
        };
        let psd_blocks = constraints
            .psd_blocks
            .iter()
            .map(|b| {
                Ok(PsdBlock {
                    size: b.size,
                    indices: b
                        .indices
                        .iter()
                        .map(|&i| map(i))
                        .collect::<Result<_, _>>()?,
                })
            })
            .collect::<Result<_, ParameterError>>()?;
        let mut nonnegative_members = vec![0usize; self.reduced.len()];
        for &i in &constraints.nonnegative {
            let j = *self.tie.get(i).ok_or_else(|| {
                ParameterError::Rejected(format!("constraint on parameter {i}: out of range"))
            })?;
            nonnegative_members[j] += 1;
        }
        let mut nonnegative = Vec::new();
        for &i in &constraints.nonnegative {
            let j = self.tie[i];
            if nonnegative_members[j] != count[j] {
                return Err(ParameterError::Rejected(format!(
                    "non-negativity of parameter {i}, which is tied to unconstrained ones"
                )));
            }
            if !nonnegative.contains(&j) {
                nonnegative.push(j);
            }
        }
        Ok(StepConstraints {
            psd_blocks,
            nonnegative,
        })
    }

    /// `T' g` of a wrapped gradient. Each sum starts from its group's first member, so
    /// an untied parameter is copied exactly (no `0 + v`, which would turn `-0.0` into
    /// `0.0`): under the identity tie the learner's arithmetic is bit for bit the
    /// unwrapped one.
    fn reduce_gradient(&self, g: &[f64]) -> Vec<f64> {
        let mut out: Vec<f64> = self.first.iter().map(|&i| g[i]).collect();
        for (i, (&j, &v)) in self.tie.iter().zip(g).enumerate() {
            if i != self.first[j] {
                out[j] += v;
            }
        }
        out
    }

    /// `T' H T` of a wrapped row-major Hessian (empty stays empty), each sum started from
    /// its first member as in [`TiedParameters::reduce_gradient`].
    fn reduce_hessian(&self, h: &[f64]) -> Vec<f64> {
        let (p, r) = (self.tie.len(), self.reduced.len());
        if h.is_empty() {
            return Vec::new();
        }
        let mut out = vec![0.0; r * r];
        for (j, &fj) in self.first.iter().enumerate() {
            for (l, &fl) in self.first.iter().enumerate() {
                out[j * r + l] = h[fj * p + fl];
            }
        }
        for i in 0..p {
            let (j, head_i) = (self.tie[i], self.first[self.tie[i]] == i);
            let row = &mut out[j * r..(j + 1) * r];
            for (k, (&l, &v)) in self.tie.iter().zip(&h[i * p..(i + 1) * p]).enumerate() {
                if !(head_i && self.first[l] == k) {
                    row[l] += v;
                }
            }
        }
        out
    }
}

impl<A: PolicyApproximator> PolicyApproximator for TiedParameters<A> {
    fn num_parameters(&self) -> usize {
        self.reduced.len()
    }

    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }

    fn num_value_features(&self) -> usize {
        self.inner.num_value_features()
    }

    fn parameters(&self) -> &[f64] {
        &self.reduced
    }

    fn set_parameters(&mut self, phi: &[f64]) -> Result<(), ParameterError> {
        check_parameters(phi, self.reduced.len())?;
        for (t, &j) in self.full.iter_mut().zip(&self.tie) {
            *t = phi[j];
        }
        self.inner.set_parameters(&self.full)?;
        self.reduced.copy_from_slice(phi);
        Ok(())
    }

    fn discount(&self) -> f64 {
        self.inner.discount()
    }

    fn action_lower_bounds(&self) -> &[f64] {
        self.inner.action_lower_bounds()
    }

    fn action_upper_bounds(&self) -> &[f64] {
        self.inner.action_upper_bounds()
    }

    fn evaluate_policy(&mut self, state: &[f64]) -> Result<PolicyEvaluation, EvaluationFailure> {
        let mut e = self.inner.evaluate_policy(state)?;
        if !self.identity {
            let p = self.tie.len();
            let m = e.action.len();
            let mut j = Vec::with_capacity(m * self.reduced.len());
            for row in 0..m.min(e.jacobian.len() / p.max(1)) {
                j.extend(self.reduce_gradient(&e.jacobian[row * p..(row + 1) * p]));
            }
            e.jacobian = j;
        }
        Ok(e)
    }

    fn num_noise_features(&self) -> usize {
        self.inner.num_noise_features()
    }

    fn noise_features(&self, state: &[f64], action: &[f64], next_state: &[f64], out: &mut [f64]) {
        self.inner.noise_features(state, action, next_state, out);
    }
}

impl<A: QApproximator> QApproximator for TiedParameters<A> {
    fn num_parameters(&self) -> usize {
        self.reduced.len()
    }

    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }

    fn parameters(&self) -> &[f64] {
        &self.reduced
    }

    fn set_parameters(&mut self, phi: &[f64]) -> Result<(), ParameterError> {
        check_parameters(phi, self.reduced.len())?;
        for (t, &j) in self.full.iter_mut().zip(&self.tie) {
            *t = phi[j];
        }
        self.inner.set_parameters(&self.full)?;
        self.reduced.copy_from_slice(phi);
        Ok(())
    }

    fn discount(&self) -> f64 {
        self.inner.discount()
    }

    fn action_lower_bounds(&self) -> &[f64] {
        self.inner.action_lower_bounds()
    }

    fn action_upper_bounds(&self) -> &[f64] {
        self.inner.action_upper_bounds()
    }

    fn supports_hessian(&self, kind: HessianKind) -> bool {
        self.inner.supports_hessian(kind)
    }

    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        let mut e = self.inner.evaluate_v(state)?;
        if !self.identity {
            e.gradient = self.reduce_gradient(&e.gradient);
        }
        Ok(e)
    }

    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        hessian: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure> {
        let mut e = self.inner.evaluate_q(state, action, hessian)?;
        if !self.identity {
            e.gradient = self.reduce_gradient(&e.gradient);
            e.hessian = self.reduce_hessian(&e.hessian);
        }
        Ok(e)
    }
}

impl<A> TiedParameters<A> {
    /// The first wrapped parameter of each group (e.g. to name a reduced parameter).
    pub fn representatives(&self) -> &[usize] {
        &self.first
    }
}

/// The tie map of a symmetric `n x n` matrix stored row-major at `theta[first..first +
/// n^2]` inside `p` parameters: `M_ab` and `M_ba` share one reduced parameter, every
/// other parameter is its own. Reduced parameters keep the order of their first member,
/// so the matrix's `n (n + 1) / 2` come first in place and the rest follow shifted.
pub fn symmetric_block_tie(p: usize, first: usize, n: usize) -> Vec<usize> {
    let mut tie = vec![usize::MAX; p];
    let mut next = 0;
    for i in 0..p {
        if tie[i] != usize::MAX {
            continue;
        }
        tie[i] = next;
        if i >= first && i < first + n * n {
            let (a, b) = ((i - first) / n, (i - first) % n);
            if a < b {
                tie[first + b * n + a] = next;
            }
        }
        next += 1;
    }
    tie
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symmetric_tie_of_a_3x3_block() {
        // [x | M (3x3) | y]
        let t = symmetric_block_tie(11, 1, 3);
        assert_eq!(t, vec![0, 1, 2, 3, 2, 4, 5, 3, 5, 6, 7]);
    }
}
