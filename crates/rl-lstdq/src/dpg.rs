//! Deterministic policy gradient with compatible features and an LSTD critic (Silver et
//! al., ICML 2014; for MPC policies Gros and Zanon, "Data-driven economic NMPC using
//! reinforcement learning", IEEE TAC 2020).
//!
//! The policy `pi_theta(s)` ([`PolicyApproximator`]) acts with Gaussian exploration,
//! `a = clip(pi(s) + e)`. The critic is compatible with the policy:
//!
//! ```text
//!   Q_w(s, a) = psi(s, a)' w + V_v(s),   psi(s, a) = (d pi / d theta)' (a - pi(s)),
//!   V_v(s) = v' chi(s),
//! ```
//!
//! and `(w, v)` solve the LSTD equations of the batch's transitions `(s, a, L, s+)`
//! (the action at `s+` is `pi(s+)`, so `psi(s+, pi(s+)) = 0`):
//!
//! ```text
//!   phi = [psi(s, a); chi(s)],   phi+ = [0; chi(s+)],
//!   sum phi (phi - gamma phi+)' [w; v] = sum phi L,
//! ```
//!
//! solved after a Jacobi equilibration of the system (each row and column scaled by the
//! root mean square of its feature) with a regularised inverse ([`crate::newton`]):
//! the feature scales of `theta`'s blocks differ by orders of magnitude. With
//! compatible features the policy gradient of the discounted cost is
//!
//! ```text
//!   grad J = E[d pi' grad_a Q] = F w,   F = E[(d pi / d theta)' (d pi / d theta)],
//! ```
//!
//! and `w` itself is the natural gradient `F^-1 grad J` ([`GradientKind::Natural`], the
//! default; [`GradientKind::Vanilla`] steps along `F w`). The step `d = -alpha w` is
//! limited twice: by the policy change it predicts, `sqrt(d' F d) <= max_policy_change`
//! (the root mean square change of the action over the batch's states, to first order,
//! in the action's units: a trust region that treats every block of `theta` on the
//! scale at which it moves the policy), and optionally by its Euclidean norm. It is
//! then projected by the SDP of [`crate::projection`] (`Lambda` PSD, `sigma >= 0`).
//! Parameters the policy does not depend on (`d pi / d theta = 0` on the batch) get no
//! step.
//!
//! Between updates the statistics of earlier batches can be kept with weight
//! `critic_memory` (experience of earlier parameters, discounted); `0` uses each batch
//! alone. `step_size` and the exploration can decay per update (schedules).

use std::io::Write;

use crate::approximator::EvaluationFailure;
use crate::error::{LstdqError, check_finite, check_len};
use crate::exploration::GaussianExploration;
use crate::newton::{Conditioning, Regularisation, newton_step};
use crate::policy::{PolicyApproximator, PolicyEvaluation};
use crate::projection::{
    ProjectionOutcome, ProjectionReport, ProjectionSettings, StepConstraints, project_step,
};

/// The direction of the policy step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GradientKind {
    /// `d = -alpha w`: the natural gradient (invariant to the parameters' scales).
    #[default]
    Natural,
    /// `d = -alpha F w`: the plain gradient of the discounted cost.
    Vanilla,
}

/// Settings of the policy-gradient learner.
#[derive(Debug, Clone, PartialEq)]
pub struct DpgSettings {
    /// Step size `alpha` at the first update.
    pub step_size: f64,
    /// `alpha` is multiplied by this after each update (`1`: constant).
    pub step_size_decay: f64,
    /// Recorded transitions per update.
    pub batch_size: usize,
    /// Standard deviations of the exploration noise (length `m`).
    pub exploration_std: Vec<f64>,
    /// The exploration's standard deviations are multiplied by this after each update.
    pub exploration_decay: f64,
    /// Seed of the exploration noise (ChaCha stream 1).
    pub seed: u64,
    /// Regularisation of the equilibrated critic system.
    pub critic_regularisation: Regularisation,
    /// The ridge on the critic's `w`, relative to the largest diagonal entry of its
    /// block (the damping of the natural gradient, `(F + damping I)^-1 grad J`); the
    /// policy-change trust region is measured in the same damped metric.
    pub damping: f64,
    /// Weight of the earlier batches' statistics at each update, in `[0, 1)`.
    pub critic_memory: f64,
    /// `lambda` of the critic's LSTD(lambda), in `[0, 1]`: `0` bootstraps from the next
    /// state's value features (TD(0)); towards `1` the targets become Monte Carlo
    /// returns, whose bias from a value baseline that misses the true cost-to-go
    /// vanishes, at the price of variance.
    pub trace_decay: f64,
    /// Natural or plain gradient.
    pub gradient: GradientKind,
    /// Shrink the step by the evidence for it: with `T^2 = w' C_w^+ w` (Hotelling's
    /// statistic of the critic's `w`, `C_w` its covariance from the LSTD sandwich
    /// `sigma^2 A^-1 (sum z z') A^-T`, `r` its rank), the step is multiplied by
    /// `max(0, 1 - r / T^2)` (positive-part James-Stein): a gradient the batch cannot
    /// tell from noise gets no step.
    pub shrinkage: bool,
    /// Trust region: `sqrt(d' F d)`, the predicted root mean square change of the action,
    /// at most this (`None`: no limit).
    pub max_policy_change: Option<f64>,
    /// Trust region on the Euclidean norm of the step (`None`: no limit).
    pub max_step_norm: Option<f64>,
    /// Constraints of the step.
    pub constraints: StepConstraints,
    /// Settings of the projection.
    pub projection: ProjectionSettings,
}

impl Default for DpgSettings {
    fn default() -> Self {
        Self {
            step_size: 1.0,
            step_size_decay: 1.0,
            batch_size: 1000,
            exploration_std: Vec::new(),
            exploration_decay: 1.0,
            seed: 0,
            critic_regularisation: Regularisation::PseudoInverse { rel_cutoff: 1e-12 },
            damping: 1e-3,
            critic_memory: 0.0,
            trace_decay: 0.0,
            gradient: GradientKind::Natural,
            shrinkage: false,
            max_policy_change: None,
            max_step_norm: None,
            constraints: StepConstraints::none(),
            projection: ProjectionSettings::default(),
        }
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), LstdqError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(LstdqError::InvalidSetting {
            field,
            reason: format!("{v} is not a positive finite number"),
        })
    }
}

impl DpgSettings {
    /// Checks the settings for a policy with `p` parameters and `m` actions.
    ///
    /// # Errors
    /// [`LstdqError::InvalidSetting`] naming the field, or invalid constraints.
    pub fn validate(&self, p: usize, m: usize) -> Result<(), LstdqError> {
        positive("step_size", self.step_size)?;
        positive("step_size_decay", self.step_size_decay)?;
        positive("exploration_decay", self.exploration_decay)?;
        if !(self.damping >= 0.0 && self.damping.is_finite()) {
            return Err(LstdqError::InvalidSetting {
                field: "damping",
                reason: format!("{} is not a non-negative finite number", self.damping),
            });
        }
        if let Some(r) = self.max_policy_change {
            positive("max_policy_change", r)?;
        }
        if let Some(r) = self.max_step_norm {
            positive("max_step_norm", r)?;
        }
        if self.batch_size == 0 {
            return Err(LstdqError::InvalidSetting {
                field: "batch_size",
                reason: "must be positive".into(),
            });
        }
        if !(0.0..1.0).contains(&self.critic_memory) {
            return Err(LstdqError::InvalidSetting {
                field: "critic_memory",
                reason: format!("{} is not in [0, 1)", self.critic_memory),
            });
        }
        if !(0.0..=1.0).contains(&self.trace_decay) {
            return Err(LstdqError::InvalidSetting {
                field: "trace_decay",
                reason: format!("{} is not in [0, 1]", self.trace_decay),
            });
        }
        if self.exploration_std.len() != m {
            return Err(LstdqError::InvalidSetting {
                field: "exploration_std",
                reason: format!(
                    "has length {}, the action has {m} entries",
                    self.exploration_std.len()
                ),
            });
        }
        self.critic_regularisation.validate()?;
        self.constraints.validate(p)?;
        Ok(())
    }
}

/// What an update did.
#[derive(Debug, Clone, PartialEq)]
pub struct DpgUpdateReport {
    /// Zero-based update number.
    pub update_index: usize,
    /// Transitions of this batch.
    pub transitions_used: usize,
    /// Transitions dropped since the last update.
    pub dropped: usize,
    /// The effective number of transitions behind the statistics (with memory).
    pub effective_transitions: f64,
    /// `theta` before.
    pub theta_before: Vec<f64>,
    /// `theta` after.
    pub theta_after: Vec<f64>,
    /// The critic's `w`: the natural gradient.
    pub natural_gradient: Vec<f64>,
    /// `F w`: the gradient of the discounted cost.
    pub gradient: Vec<f64>,
    /// The critic's baseline weights `v`.
    pub value_weights: Vec<f64>,
    /// The step size of this update.
    pub step_size: f64,
    /// The unconstrained step `-alpha w` (or `-alpha F w`).
    pub raw_step: Vec<f64>,
    /// The factor the trust regions scaled the raw step by (1: none).
    pub trust_region_scale: f64,
    /// Hotelling's `T^2` of `w` and the rank `r` of its covariance (see
    /// [`DpgSettings::shrinkage`]; computed in every update).
    pub evidence: (f64, usize),
    /// The shrinkage factor applied to the step (1 without shrinkage).
    pub shrinkage: f64,
    /// `sqrt(d' F d)` of the limited step (before the projection).
    pub policy_change: f64,
    /// The projection of the limited step.
    pub projection: ProjectionReport,
    /// The root mean square TD error of the fitted critic over the batch.
    pub rms_td_error: f64,
    /// The root mean square of `L - mean L` (what the critic explains part of).
    pub cost_spread: f64,
    /// Conditioning of the equilibrated critic system.
    pub conditioning: Conditioning,
    /// The diagonal of `F` (how strongly each parameter moves the policy).
    pub fisher_diagonal: Vec<f64>,
}

/// The action of the last [`DpgLearner::act`], kept for [`DpgLearner::record`].
#[derive(Debug, Clone)]
struct Pending {
    state: Vec<f64>,
    action: Vec<f64>,
    psi: Vec<f64>,
    chi: Vec<f64>,
    jacobian: Vec<f64>,
}

/// Running sums of a batch (weighted after an update by `critic_memory`).
#[derive(Debug, Clone, PartialEq)]
struct Statistics {
    /// `sum phi (phi - gamma phi+)'`, `d x d`, `d = p + q`.
    a: Vec<f64>,
    /// `sum phi L`.
    b: Vec<f64>,
    /// `sum phi^2` per feature (the equilibration).
    squares: Vec<f64>,
    /// `sum (phi - gamma phi+)(phi - gamma phi+)'`.
    tt: Vec<f64>,
    /// `sum z z'` of the trace (the instruments' second moment, for the covariance of
    /// the critic's solution).
    zz: Vec<f64>,
    /// `sum (phi - gamma phi+) L`.
    tl: Vec<f64>,
    /// `sum L`, `sum L^2`.
    l1: f64,
    l2: f64,
    /// `sum J' J`, `p x p`.
    fisher: Vec<f64>,
    /// The eligibility trace `z_t = gamma lambda z_{t-1} + phi_t` (LSTD(lambda)).
    trace: Vec<f64>,
    /// The (weighted) number of transitions.
    weight: f64,
    /// Transitions of the current batch.
    count: usize,
}

impl Statistics {
    fn new(p: usize, q: usize) -> Self {
        let d = p + q;
        // (d = p + r + q with the noise features)
        Self {
            a: vec![0.0; d * d],
            b: vec![0.0; d],
            squares: vec![0.0; d],
            tt: vec![0.0; d * d],
            zz: vec![0.0; d * d],
            tl: vec![0.0; d],
            l1: 0.0,
            l2: 0.0,
            fisher: vec![0.0; p * p],
            trace: vec![0.0; d],
            weight: 0.0,
            count: 0,
        }
    }

    fn scale(&mut self, f: f64) {
        for v in [
            &mut self.a,
            &mut self.b,
            &mut self.squares,
            &mut self.tt,
            &mut self.zz,
            &mut self.tl,
            &mut self.fisher,
        ] {
            v.iter_mut().for_each(|x| *x *= f);
        }
        self.l1 *= f;
        self.l2 *= f;
        self.weight *= f;
        self.count = 0;
        self.trace.fill(0.0);
    }

    #[allow(clippy::too_many_arguments)]
    fn add(
        &mut self,
        p: usize,
        m: usize,
        gamma: f64,
        pending: &Pending,
        nu: &[f64],
        chi_next: &[f64],
        cost: f64,
        lambda: f64,
    ) {
        let r = nu.len();
        let d = p + r + pending.chi.len();
        let phi: Vec<f64> = pending
            .psi
            .iter()
            .chain(nu)
            .chain(&pending.chi)
            .copied()
            .collect();
        let mut t = phi.clone();
        for (i, c) in chi_next.iter().enumerate() {
            t[p + r + i] -= gamma * c;
        }
        for (z, p) in self.trace.iter_mut().zip(&phi) {
            *z = gamma * lambda * *z + p;
        }
        for i in 0..d {
            let (zi, pi, ti) = (self.trace[i], phi[i], t[i]);
            if zi != 0.0 {
                let row = &mut self.a[i * d..(i + 1) * d];
                for (r, tj) in row.iter_mut().zip(&t) {
                    *r += zi * tj;
                }
                let row = &mut self.zz[i * d..(i + 1) * d];
                for (r, zj) in row.iter_mut().zip(&self.trace) {
                    *r += zi * zj;
                }
            }
            if ti != 0.0 {
                let row = &mut self.tt[i * d..(i + 1) * d];
                for (r, tj) in row.iter_mut().zip(&t) {
                    *r += ti * tj;
                }
            }
            self.b[i] += zi * cost;
            self.squares[i] += pi * pi;
            self.tl[i] += ti * cost;
        }
        self.l1 += cost;
        self.l2 += cost * cost;
        let jac = &pending.jacobian;
        for j in 0..m {
            let row = &jac[j * p..(j + 1) * p];
            for (a, &ra) in row.iter().enumerate() {
                if ra == 0.0 {
                    continue;
                }
                let f = &mut self.fisher[a * p..(a + 1) * p];
                for (fb, rb) in f.iter_mut().zip(row) {
                    *fb += ra * rb;
                }
            }
        }
        self.weight += 1.0;
        self.count += 1;
    }
}

/// The policy-gradient learner around a [`PolicyApproximator`] (see the module
/// documentation).
pub struct DpgLearner<A: PolicyApproximator> {
    approx: A,
    settings: DpgSettings,
    exploration: GaussianExploration,
    stats: Statistics,
    pending: Option<Pending>,
    /// The evaluation at the last `next_state` (state bits, theta bits), reused by the
    /// next `act` at the same state.
    cache: Option<(Vec<f64>, Vec<f64>, PolicyEvaluation)>,
    updates: usize,
    dropped: usize,
    dropped_total: usize,
    step_size: f64,
    exploration_scale: f64,
    log: Option<Box<dyn Write + Send>>,
}

impl<A: PolicyApproximator> std::fmt::Debug for DpgLearner<A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DpgLearner")
            .field("settings", &self.settings)
            .field("batch", &self.stats.count)
            .field("dropped", &self.dropped)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

fn bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// What [`DpgLearner::record`] did with a transition.
#[derive(Debug, Clone, PartialEq)]
pub enum DpgRecordOutcome {
    /// Added to the batch.
    Recorded,
    /// The policy evaluation at the next state failed: the transition is dropped and
    /// counted.
    Dropped(EvaluationFailure),
}

impl<A: PolicyApproximator> DpgLearner<A> {
    /// A learner around `approx`.
    ///
    /// # Errors
    /// Invalid settings or an approximator with non-finite parameters.
    pub fn new(approx: A, settings: DpgSettings) -> Result<Self, LstdqError> {
        let (p, m, q) = (
            approx.num_parameters(),
            approx.action_dim(),
            approx.num_value_features(),
        );
        settings.validate(p, m)?;
        check_finite("parameters", approx.parameters())?;
        let exploration = GaussianExploration::new(
            &settings.exploration_std,
            approx.action_lower_bounds(),
            approx.action_upper_bounds(),
            settings.seed,
        )?;
        let r = approx.num_noise_features();
        Ok(Self {
            stats: Statistics::new(p, r + q),
            step_size: settings.step_size,
            exploration_scale: 1.0,
            approx,
            settings,
            exploration,
            pending: None,
            cache: None,
            updates: 0,
            dropped: 0,
            dropped_total: 0,
            log: None,
        })
    }

    /// Writes a line per update to `w`.
    pub fn set_log(&mut self, w: Box<dyn Write + Send>) {
        self.log = Some(w);
    }

    /// The approximator.
    pub fn approximator(&self) -> &A {
        &self.approx
    }

    /// The approximator, mutably.
    pub fn approximator_mut(&mut self) -> &mut A {
        &mut self.approx
    }

    /// The settings.
    pub fn settings(&self) -> &DpgSettings {
        &self.settings
    }

    /// The current `theta`.
    pub fn theta(&self) -> &[f64] {
        self.approx.parameters()
    }

    /// Transitions recorded since the last update.
    pub fn batch_len(&self) -> usize {
        self.stats.count
    }

    /// Whether the batch holds `batch_size` transitions.
    pub fn batch_is_full(&self) -> bool {
        self.stats.count >= self.settings.batch_size
    }

    /// Updates done.
    pub fn updates_done(&self) -> usize {
        self.updates
    }

    /// Transitions dropped over the whole run.
    pub fn dropped_total(&self) -> usize {
        self.dropped_total
    }

    fn policy(&mut self, state: &[f64]) -> Result<PolicyEvaluation, EvaluationFailure> {
        if let Some((s, t, e)) = &self.cache
            && bits_eq(s, state)
            && bits_eq(t, self.approx.parameters())
        {
            return Ok(e.clone());
        }
        self.approx.evaluate_policy(state)
    }

    fn check_evaluation(&self, e: &PolicyEvaluation) -> Result<Option<&'static str>, LstdqError> {
        let (p, m, q) = (
            self.approx.num_parameters(),
            self.approx.action_dim(),
            self.approx.num_value_features(),
        );
        check_len("policy action", &e.action, m)?;
        check_len("policy jacobian", &e.jacobian, m * p)?;
        check_len("value features", &e.value_features, q)?;
        Ok(if e.action.iter().any(|x| !x.is_finite()) {
            Some("policy action")
        } else if e.jacobian.iter().any(|x| !x.is_finite()) {
            Some("policy jacobian")
        } else if e.value_features.iter().any(|x| !x.is_finite()) {
            Some("value features")
        } else {
            None
        })
    }

    /// Evaluates `pi(s)` and writes the explored action `clip(pi(s) + e)` into
    /// `action`; the action is kept for [`record`](Self::record).
    ///
    /// The noise is drawn on every call, also when the evaluation fails (then `action`
    /// is untouched, nothing is kept, and the caller applies its fallback).
    ///
    /// # Errors
    /// `Err` for bad input or wrong output shapes; `Ok(Err(failure))` for a failed or
    /// non-finite evaluation.
    pub fn act(
        &mut self,
        state: &[f64],
        action: &mut [f64],
    ) -> Result<Result<PolicyEvaluation, EvaluationFailure>, LstdqError> {
        let (n, m, p) = (
            self.approx.state_dim(),
            self.approx.action_dim(),
            self.approx.num_parameters(),
        );
        check_len("state", state, n)?;
        check_finite("state", state)?;
        if action.len() != m {
            return Err(LstdqError::DimensionMismatch {
                what: "action",
                expected: m,
                found: action.len(),
            });
        }
        self.pending = None;
        let mut noise = vec![0.0; m];
        self.exploration.draw(&mut noise)?;
        noise.iter_mut().for_each(|e| *e *= self.exploration_scale);
        let e = match self.policy(state) {
            Ok(e) => e,
            Err(f) => {
                // The trajectory breaks here: no trace across the gap.
                self.stats.trace.fill(0.0);
                return Ok(Err(f));
            }
        };
        if let Some(what) = self.check_evaluation(&e)? {
            self.stats.trace.fill(0.0);
            return Ok(Err(EvaluationFailure::new(format!("{what} is not finite"))));
        }
        self.exploration.apply(&e.action, &noise, action)?;
        let mut psi = vec![0.0; p];
        for j in 0..m {
            let dev = action[j] - e.action[j];
            if dev == 0.0 {
                continue;
            }
            for (ps, jv) in psi.iter_mut().zip(&e.jacobian[j * p..(j + 1) * p]) {
                *ps += jv * dev;
            }
        }
        self.pending = Some(Pending {
            state: state.to_vec(),
            action: action.to_vec(),
            psi,
            chi: e.value_features.clone(),
            jacobian: e.jacobian.clone(),
        });
        Ok(Ok(e))
    }

    /// Records the transition of the last [`act`](Self::act): its cost `L` and the next
    /// state `s+`, at which the policy is evaluated (and cached for the next `act`).
    ///
    /// # Errors
    /// No pending action (the last `act` failed or `record` was already called), bad
    /// input or wrong output shapes.
    pub fn record(
        &mut self,
        cost: f64,
        next_state: &[f64],
    ) -> Result<DpgRecordOutcome, LstdqError> {
        check_len("next state", next_state, self.approx.state_dim())?;
        check_finite("next state", next_state)?;
        if !cost.is_finite() {
            return Err(LstdqError::NonFinite { what: "cost" });
        }
        let Some(pending) = self.pending.take() else {
            return Err(LstdqError::InvalidSetting {
                field: "record",
                reason: "no action of `act` is waiting for its transition".into(),
            });
        };
        let e = match self.approx.evaluate_policy(next_state) {
            Ok(e) => e,
            Err(f) => {
                self.dropped += 1;
                self.dropped_total += 1;
                self.stats.trace.fill(0.0);
                return Ok(DpgRecordOutcome::Dropped(f));
            }
        };
        if let Some(what) = self.check_evaluation(&e)? {
            self.dropped += 1;
            self.dropped_total += 1;
            self.stats.trace.fill(0.0);
            return Ok(DpgRecordOutcome::Dropped(EvaluationFailure::new(format!(
                "{what} is not finite"
            ))));
        }
        let (p, m, g) = (
            self.approx.num_parameters(),
            self.approx.action_dim(),
            self.approx.discount(),
        );
        let mut nu = vec![0.0; self.approx.num_noise_features()];
        self.approx
            .noise_features(&pending.state, &pending.action, next_state, &mut nu);
        if nu.iter().any(|x| !x.is_finite()) {
            self.dropped += 1;
            self.dropped_total += 1;
            self.stats.trace.fill(0.0);
            return Ok(DpgRecordOutcome::Dropped(EvaluationFailure::new(
                "noise features are not finite",
            )));
        }
        let lambda = self.settings.trace_decay;
        self.stats
            .add(p, m, g, &pending, &nu, &e.value_features, cost, lambda);
        self.cache = Some((next_state.to_vec(), self.approx.parameters().to_vec(), e));
        Ok(DpgRecordOutcome::Recorded)
    }

    /// The update: the critic's `(w, v)`, the step, its trust regions and projection,
    /// `theta <- theta + d`; the statistics are kept with weight `critic_memory`.
    ///
    /// # Errors
    /// [`LstdqError::EmptyBatch`], a linear-algebra failure, or parameters the
    /// approximator rejects; `theta` and the statistics are unchanged then.
    pub fn update(&mut self) -> Result<DpgUpdateReport, LstdqError> {
        let st = &self.stats;
        if st.weight <= 0.0 || st.count == 0 {
            return Err(LstdqError::EmptyBatch);
        }
        let p = self.approx.num_parameters();
        let d = st.b.len();
        let n = st.weight;
        let fisher: Vec<f64> = st.fisher.iter().map(|f| f / n).collect();
        let damping = self.settings.damping * (0..p).map(|i| fisher[i * p + i]).fold(0.0, f64::max);
        // Equilibration: the baseline features each by their root mean square, the
        // compatible features all by one scale (the largest root mean square), so that
        // the ridge below acts on them in the metric of the policy's sensitivity.
        let rms: Vec<f64> = st.squares.iter().map(|s| (s / n).sqrt()).collect();
        let psi_scale = rms[..p].iter().copied().fold(0.0, f64::max);
        let scale: Vec<f64> = (0..d)
            .map(|i| {
                let r = if i < p { psi_scale } else { rms[i] };
                if r > 0.0 && r.is_finite() { r } else { 1.0 }
            })
            .collect();
        let mut a_hat = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                a_hat[i * d + j] = st.a[i * d + j] / (n * scale[i] * scale[j]);
            }
        }
        // The ridge on w: `damping` times the largest diagonal entry of the compatible
        // block, in the same units (E[psi psi'] ~ exploration variance times F).
        let psi_max = (0..p).map(|i| a_hat[i * d + i]).fold(0.0, f64::max);
        if self.settings.damping > 0.0 {
            for i in 0..p {
                a_hat[i * d + i] += self.settings.damping * psi_max;
            }
        }
        let b_hat: Vec<f64> = (0..d).map(|i| st.b[i] / (n * scale[i])).collect();
        let solved = newton_step(&a_hat, &b_hat, 1.0, &self.settings.critic_regularisation)?;
        let z: Vec<f64> = solved
            .step
            .iter()
            .zip(&scale)
            .map(|(s, c)| -s / c)
            .collect();
        let r = self.approx.num_noise_features();
        let (w, v) = (z[..p].to_vec(), z[p + r..].to_vec());
        let fw: Vec<f64> = (0..p)
            .map(|i| (0..p).map(|j| fisher[i * p + j] * w[j]).sum())
            .collect();
        // The critic's TD residual: E[(L - t'z)^2] from the second moments.
        let mut quad_t = 0.0;
        for i in 0..d {
            for j in 0..d {
                quad_t += z[i] * st.tt[i * d + j] * z[j];
            }
        }
        let cross: f64 = z.iter().zip(&st.tl).map(|(a, b)| a * b).sum();
        let rms_td = ((st.l2 - 2.0 * cross + quad_t) / n).max(0.0).sqrt();
        let evidence = self.evidence(&a_hat, &scale, rms_td, p)?;
        let shrinkage = if self.settings.shrinkage {
            let (t2, r) = evidence;
            if t2 > 0.0 {
                (1.0 - r as f64 / t2).max(0.0)
            } else {
                0.0
            }
        } else {
            1.0
        };
        let alpha = self.step_size * shrinkage;
        let raw: Vec<f64> = match self.settings.gradient {
            GradientKind::Natural => w.iter().map(|x| -alpha * x).collect(),
            GradientKind::Vanilla => fw.iter().map(|x| -alpha * x).collect(),
        };
        // The policy change in the damped metric F + damping I.
        let quad = |s: &[f64]| -> f64 {
            let mut acc = 0.0;
            for i in 0..p {
                if s[i] == 0.0 {
                    continue;
                }
                acc += damping * s[i] * s[i];
                for j in 0..p {
                    acc += s[i] * fisher[i * p + j] * s[j];
                }
            }
            acc.max(0.0).sqrt()
        };
        let mut factor = 1.0f64;
        if let Some(r) = self.settings.max_policy_change {
            let c = quad(&raw);
            if c > r {
                factor = factor.min(r / c);
            }
        }
        if let Some(r) = self.settings.max_step_norm {
            let e = raw.iter().map(|x| x * x).sum::<f64>().sqrt();
            if e > r {
                factor = factor.min(r / e);
            }
        }
        let limited: Vec<f64> = raw.iter().map(|x| x * factor).collect();
        let policy_change = quad(&limited);
        let theta_before = self.approx.parameters().to_vec();
        let projection = project_step(
            &theta_before,
            &limited,
            &self.settings.constraints,
            &self.settings.projection,
        )?;
        let theta_after: Vec<f64> = theta_before
            .iter()
            .zip(&projection.step_after)
            .map(|(t, s)| t + s)
            .collect();
        check_finite("updated parameters", &theta_after)?;
        let mean_l = st.l1 / n;
        let cost_spread = (st.l2 / n - mean_l * mean_l).max(0.0).sqrt();
        self.approx.set_parameters(&theta_after)?;
        let report = DpgUpdateReport {
            update_index: self.updates,
            transitions_used: st.count,
            dropped: self.dropped,
            effective_transitions: n,
            theta_before,
            theta_after,
            natural_gradient: w,
            gradient: fw,
            value_weights: v,
            step_size: alpha,
            raw_step: raw,
            trust_region_scale: factor,
            evidence,
            shrinkage,
            policy_change,
            projection,
            rms_td_error: rms_td,
            cost_spread,
            conditioning: solved.conditioning,
            fisher_diagonal: (0..p).map(|i| fisher[i * p + i]).collect(),
        };
        let memory = self.settings.critic_memory;
        self.stats.scale(memory);
        self.dropped = 0;
        self.updates += 1;
        self.cache = None;
        self.step_size *= self.settings.step_size_decay;
        self.exploration_scale *= self.settings.exploration_decay;
        self.write_log(&report);
        Ok(report)
    }

    /// Hotelling's `T^2` of the critic's `w` and the rank of its covariance, in the
    /// equilibrated coordinates of the update (`a_hat` the regularised system, `scale`
    /// the features' scales, `sigma` the TD residual's root mean square).
    fn evidence(
        &self,
        a_hat: &[f64],
        scale: &[f64],
        sigma: f64,
        p: usize,
    ) -> Result<(f64, usize), LstdqError> {
        let st = &self.stats;
        let d = scale.len();
        let n = st.weight;
        if p == 0 || sigma.is_nan() || sigma <= 0.0 || n.is_nan() || n <= 0.0 {
            return Ok((0.0, 0));
        }
        let a_inv = crate::dense::pseudo_inverse(crate::dense::view(a_hat, d, d), 1e-12)?;
        // G = (1/n) D^-1 (sum z z') D^-1; C = sigma^2 / n A^-1 G A^-T.
        let g = faer::Mat::from_fn(d, d, |i, j| st.zz[i * d + j] / (n * scale[i] * scale[j]));
        let c = &a_inv * &g * a_inv.transpose();
        let f = sigma * sigma / n;
        let c_w: Vec<f64> = (0..p * p).map(|k| f * c[(k / p, k % p)]).collect();
        // w in the same coordinates: the equilibrated solution's first p entries.
        let w_hat: Vec<f64> = (0..p)
            .map(|i| {
                (0..d)
                    .map(|j| a_inv[(i, j)] * st.b[j] / (n * scale[j]))
                    .sum::<f64>()
            })
            .collect();
        let c_inv = crate::dense::pseudo_inverse(crate::dense::view(&c_w, p, p), 1e-10)?;
        let mut t2 = 0.0;
        for i in 0..p {
            for j in 0..p {
                t2 += w_hat[i] * c_inv[(i, j)] * w_hat[j];
            }
        }
        let sv = crate::dense::sym_eigenvalues(&c_w, p)?;
        let top = sv.iter().copied().fold(0.0f64, f64::max);
        let rank = sv.iter().filter(|&&v| v > 1e-10 * top).count();
        Ok((t2, rank))
    }

    fn write_log(&mut self, r: &DpgUpdateReport) {
        let Some(w) = self.log.as_mut() else { return };
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let _ = writeln!(
            w,
            "update {:4}: {} transitions ({} dropped), rms TD {:.3e} (cost spread {:.3e}), \
             |w| {:.3e}, |F w| {:.3e}, policy change {:.3e}, |d| {:.3e}, {:?}",
            r.update_index,
            r.transitions_used,
            r.dropped,
            r.rms_td_error,
            r.cost_spread,
            norm(&r.natural_gradient),
            norm(&r.gradient),
            r.policy_change,
            norm(&r.projection.step_after),
            r.projection.outcome,
        );
    }

    /// Whether the last update's projection fell back (for reports).
    pub fn fell_back(report: &DpgUpdateReport) -> bool {
        matches!(
            report.projection.outcome,
            ProjectionOutcome::FallbackScaled { .. } | ProjectionOutcome::FallbackNoStep
        )
    }
}
