//! The learner driver: exploration, transition evaluation, the batch update.
//!
//! The application steps the plant; per step `t` it calls [`Learner::act`] (evaluates
//! `V(s_t)`, draws the exploration noise, returns `a_t = clip(pi(s_t) + e_t)`), applies
//! `a_t`, observes `L_t` and `s_{t+1}`, and calls [`Learner::record`]. Recording evaluates
//!
//! ```text
//!   Q(s_t, a_t), grad Q, H(Q)        and        V(s_{t+1}), grad V(s_{t+1}),
//!   delta_t = L_t + gamma V(s_{t+1}) - Q(s_t, a_t),
//! ```
//!
//! and adds the transition to the batch ([`crate::batch::BatchStatistics`]); a failed
//! evaluation (or a non-finite result) drops the transition and counts it. `V(s_{t+1})`
//! is cached (keyed by the state's and `theta`'s bits) so that the next `act` does not
//! solve it again. [`Learner::update`] then computes `F = -alpha A^+ b`
//! ([`crate::newton`]), projects it ([`crate::projection`]), sets
//! `theta <- theta + d` in the approximator, and empties the batch.
//!
//! Transitions can also be evaluated in parallel ([`evaluate_transitions_parallel`],
//! [`Learner::record_parallel`]): each thread evaluates a contiguous chunk with its own
//! clone of the approximator, and the results are added to the batch in the input
//! order, so sequential and parallel runs give the same `theta` bit for bit.

use std::io::Write;

use crate::approximator::{
    EvaluationFailure, HessianKind, QApproximator, QEvaluation, ValueEvaluation,
};
use crate::batch::{BatchStatistics, BatchSums, TransitionTerms, td_error};
use crate::error::{LstdqError, check_finite, check_len};
use crate::exploration::GaussianExploration;
use crate::newton::{Conditioning, Regularisation, newton_step};
use crate::projection::{
    ProjectionOutcome, ProjectionReport, ProjectionSettings, StepConstraints, project_step,
};

/// One transition `(s, a, L, s+)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<'a> {
    /// State `s`.
    pub state: &'a [f64],
    /// Applied action `a`.
    pub action: &'a [f64],
    /// Stage cost `L(s, a)`.
    pub cost: f64,
    /// Next state `s+`.
    pub next_state: &'a [f64],
}

/// A transition with its evaluations.
#[derive(Debug, Clone, PartialEq)]
pub struct EvaluatedTransition {
    /// `L`.
    pub cost: f64,
    /// `Q(s, a)` and its derivatives.
    pub q: QEvaluation,
    /// `V(s+)` and its gradient.
    pub v_next: ValueEvaluation,
    /// `delta = L + gamma V(s+) - Q(s, a)`.
    pub td_error: f64,
}

/// Why a transition was dropped.
#[derive(Debug, Clone, PartialEq)]
pub enum DropReason {
    /// The evaluation of `Q(s, a)` failed.
    QFailed(EvaluationFailure),
    /// The evaluation of `V(s+)` failed.
    VFailed(EvaluationFailure),
    /// An evaluation returned a non-finite number (the quantity is named).
    NonFinite(&'static str),
}

/// What [`Learner::record`] did with a transition.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordOutcome {
    /// Added to the batch, with its TD error.
    Recorded {
        /// `delta`.
        td_error: f64,
    },
    /// Dropped and counted.
    Dropped(DropReason),
}

/// Checks an approximator's output shapes (a wrong shape is a bug of the approximator,
/// hence an error rather than a drop).
fn check_shapes(
    p: usize,
    m: usize,
    q: Option<&QEvaluation>,
    v: &ValueEvaluation,
) -> Result<(), LstdqError> {
    check_len("grad V", &v.gradient, p)?;
    check_len("policy action", &v.action, m)?;
    if let Some(q) = q {
        check_len("grad Q", &q.gradient, p)?;
        check_len("H(Q)", &q.hessian, p * p)?;
    }
    Ok(())
}

fn non_finite_v(v: &ValueEvaluation) -> Option<&'static str> {
    if !v.value.is_finite() {
        Some("V")
    } else if v.gradient.iter().any(|x| !x.is_finite()) {
        Some("grad V")
    } else if v.action.iter().any(|x| !x.is_finite()) {
        Some("policy action")
    } else {
        None
    }
}

fn non_finite_q(q: &QEvaluation) -> Option<&'static str> {
    if !q.value.is_finite() {
        Some("Q")
    } else if q.gradient.iter().any(|x| !x.is_finite()) {
        Some("grad Q")
    } else if q.hessian.iter().any(|x| !x.is_finite()) {
        Some("H(Q)")
    } else {
        None
    }
}

fn check_transition<A: QApproximator + ?Sized>(
    approx: &A,
    t: &Transition<'_>,
) -> Result<(), LstdqError> {
    let (n, m) = (approx.state_dim(), approx.action_dim());
    check_len("state", t.state, n)?;
    check_len("action", t.action, m)?;
    check_len("next state", t.next_state, n)?;
    check_finite("state", t.state)?;
    check_finite("action", t.action)?;
    check_finite("next state", t.next_state)?;
    if !t.cost.is_finite() {
        return Err(LstdqError::NonFinite { what: "cost" });
    }
    Ok(())
}

/// Evaluates one transition: `Q(s, a)` with the requested Hessian, then `V(s+)`.
///
/// # Errors
/// `Err` for bad input (lengths, non-finite) or wrong output shapes; `Ok(Err(reason))`
/// for a failed or non-finite evaluation (the transition is to be dropped).
pub fn evaluate_transition<A: QApproximator + ?Sized>(
    approx: &mut A,
    t: &Transition<'_>,
    hessian: HessianKind,
) -> Result<Result<EvaluatedTransition, DropReason>, LstdqError> {
    check_transition(approx, t)?;
    let q = match approx.evaluate_q(t.state, t.action, hessian) {
        Ok(q) => q,
        Err(f) => return Ok(Err(DropReason::QFailed(f))),
    };
    let v = match approx.evaluate_v(t.next_state) {
        Ok(v) => v,
        Err(f) => return Ok(Err(DropReason::VFailed(f))),
    };
    finish_evaluation(
        approx.num_parameters(),
        approx.action_dim(),
        approx.discount(),
        t.cost,
        q,
        v,
    )
}

fn finish_evaluation(
    p: usize,
    m: usize,
    discount: f64,
    cost: f64,
    q: QEvaluation,
    v: ValueEvaluation,
) -> Result<Result<EvaluatedTransition, DropReason>, LstdqError> {
    check_shapes(p, m, Some(&q), &v)?;
    if let Some(what) = non_finite_q(&q).or_else(|| non_finite_v(&v)) {
        return Ok(Err(DropReason::NonFinite(what)));
    }
    let delta = td_error(cost, discount, v.value, q.value);
    if !delta.is_finite() {
        return Ok(Err(DropReason::NonFinite("TD error")));
    }
    Ok(Ok(EvaluatedTransition {
        cost,
        q,
        v_next: v,
        td_error: delta,
    }))
}

/// Evaluates transitions on `threads` scoped threads, each with its own clone of
/// `approx` and a contiguous chunk of `transitions`; the results are in input order.
///
/// # Errors
/// Bad input (checked for every transition before any evaluation) or wrong output
/// shapes; `threads == 0`.
#[allow(clippy::type_complexity)]
pub fn evaluate_transitions_parallel<A: QApproximator + Clone + Send>(
    approx: &A,
    transitions: &[Transition<'_>],
    hessian: HessianKind,
    threads: usize,
) -> Result<Vec<Result<EvaluatedTransition, DropReason>>, LstdqError> {
    if threads == 0 {
        return Err(LstdqError::InvalidSetting {
            field: "threads",
            reason: "must be positive".into(),
        });
    }
    for t in transitions {
        check_transition(approx, t)?;
    }
    if transitions.is_empty() {
        return Ok(Vec::new());
    }
    let chunk = transitions.len().div_ceil(threads);
    let parts: Vec<Result<Vec<_>, LstdqError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = transitions
            .chunks(chunk)
            .map(|ts| {
                let mut local = approx.clone();
                scope.spawn(move || {
                    ts.iter()
                        .map(|t| evaluate_transition(&mut local, t, hessian))
                        .collect::<Result<Vec<_>, _>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(LstdqError::LinearAlgebra(
                        "an evaluation thread panicked".into(),
                    ))
                })
            })
            .collect()
    });
    let mut out = Vec::with_capacity(transitions.len());
    for part in parts {
        out.extend(part?);
    }
    Ok(out)
}

/// Settings of the learner.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerSettings {
    /// Step size `alpha` of `F = -alpha A^+ b` (1 is the full Newton step; the paper
    /// uses `1e-6` with its scaling of the robot problem).
    pub step_size: f64,
    /// Which Hessian of `Q` to request.
    pub hessian: HessianKind,
    /// Regularisation of `A^-1`.
    pub regularisation: Regularisation,
    /// Constraints of the step.
    pub constraints: StepConstraints,
    /// Settings of the projection.
    pub projection: ProjectionSettings,
    /// Standard deviations of the exploration noise (length `m`; zeros for none).
    pub exploration_std: Vec<f64>,
    /// Seed of the exploration noise.
    pub seed: u64,
    /// Number of recorded transitions per update (advisory: see
    /// [`Learner::batch_is_full`]).
    pub batch_size: usize,
    /// A trust region on the step: when `||F|| > max_step_norm` (Euclidean, all
    /// entries), `F` is scaled onto the sphere of that radius before the projection.
    /// `None`: no limit. It guards against the steps along the barely-determined
    /// directions that the pseudo-inverse of an ill-conditioned `A` amplifies.
    pub max_step_norm: Option<f64>,
    /// Parameters solved exactly at every update (sorted indices): they take the full
    /// Newton step given the step of the others, without `alpha`, trust region or
    /// projection, e.g. the weights of a value baseline ([`crate::WithBaseline`]), which
    /// are linear in `Q` and only place its level. Writing the update's system by
    /// blocks, `r` the rest and `e` these,
    ///
    /// ```text
    ///   (A_rr - A_re A_ee^+ A_er) F_r = -alpha (b_r - A_re A_ee^+ b_e),
    ///   d_e = -A_ee^+ (b_e + A_er d_r),
    /// ```
    ///
    /// with `d_r` the step of the rest after the trust region and the projection.
    /// Empty by default.
    pub exact_parameters: Vec<usize>,
}

impl Default for LearnerSettings {
    fn default() -> Self {
        Self {
            step_size: 1.0,
            hessian: HessianKind::Exact,
            regularisation: Regularisation::default(),
            constraints: StepConstraints::none(),
            projection: ProjectionSettings::default(),
            exploration_std: Vec::new(),
            seed: 0,
            batch_size: 100,
            max_step_norm: None,
            exact_parameters: Vec::new(),
        }
    }
}

impl LearnerSettings {
    /// Checks the settings for an approximator with `p` parameters and `m` actions.
    ///
    /// # Errors
    /// [`LstdqError::InvalidSetting`] naming the field, or invalid constraints.
    pub fn validate(&self, p: usize, m: usize) -> Result<(), LstdqError> {
        if !(self.step_size > 0.0 && self.step_size.is_finite()) {
            return Err(LstdqError::InvalidSetting {
                field: "step_size",
                reason: format!("{} is not a positive finite number", self.step_size),
            });
        }
        if let Some(r) = self.max_step_norm
            && !(r > 0.0 && r.is_finite())
        {
            return Err(LstdqError::InvalidSetting {
                field: "max_step_norm",
                reason: format!("{r} is not a positive finite number"),
            });
        }
        if self.batch_size == 0 {
            return Err(LstdqError::InvalidSetting {
                field: "batch_size",
                reason: "must be positive".into(),
            });
        }
        if self.exact_parameters.windows(2).any(|w| w[0] >= w[1])
            || self.exact_parameters.last().is_some_and(|&i| i >= p)
        {
            return Err(LstdqError::InvalidSetting {
                field: "exact_parameters",
                reason: format!("must be increasing indices below {p}"),
            });
        }
        if self
            .constraints
            .nonnegative
            .iter()
            .chain(
                self.constraints
                    .psd_blocks
                    .iter()
                    .flat_map(|b| b.indices.iter()),
            )
            .any(|i| self.exact_parameters.binary_search(i).is_ok())
        {
            return Err(LstdqError::InvalidSetting {
                field: "exact_parameters",
                reason: "an exactly solved parameter cannot be constrained".into(),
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
        self.regularisation.validate()?;
        self.projection.validate()?;
        self.constraints.validate(p)
    }
}

/// Everything about one update.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateReport {
    /// 0-based index of the update.
    pub update_index: usize,
    /// Transitions in the batch.
    pub transitions_used: usize,
    /// Transitions dropped since the previous update.
    pub dropped: usize,
    /// `theta` before the update.
    pub theta_before: Vec<f64>,
    /// `theta` after the update.
    pub theta_after: Vec<f64>,
    /// `F = -alpha A^+ b`.
    pub newton_step: Vec<f64>,
    /// The factor the trust region applied to `F` (1 when it was inside the region);
    /// the projection's `step_before` is the scaled step.
    pub trust_region_scale: f64,
    /// The projection (step before and after, status).
    pub projection: ProjectionReport,
    /// Mean TD error of the batch.
    pub mean_td_error: f64,
    /// Root-mean-square TD error of the batch.
    pub rms_td_error: f64,
    /// Conditioning of `A`.
    pub conditioning: Conditioning,
}

/// The cached `V(s)` of a [`Learner`]: the last `V` evaluation, keyed by the bits of
/// the state and of `theta` it was evaluated at.
#[derive(Debug, Clone, PartialEq)]
pub struct ValueCache {
    /// The state `s`.
    pub state: Vec<f64>,
    /// `theta` at the evaluation.
    pub theta: Vec<f64>,
    /// `V(s)`, `pi(s)` and `grad V(s)`.
    pub value: ValueEvaluation,
}

/// Everything of a [`Learner`] that carries over from one call to the next, except the
/// approximator's own state (its parameters are `theta`) and the settings: with the
/// same settings and approximator, [`Learner::restore_state`] of a [`Learner::state`]
/// continues the learner bit for bit (a checkpoint).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerState {
    /// Current `theta`.
    pub theta: Vec<f64>,
    /// Updates done ([`Learner::updates_done`]; the next update's index).
    pub updates: usize,
    /// Transitions dropped since the last update.
    pub dropped_in_batch: usize,
    /// Transitions dropped since the start.
    pub dropped_total: usize,
    /// Updates that took a projection fallback.
    pub projection_fallbacks: usize,
    /// The batch being filled (empty right after an update).
    pub batch: BatchSums,
    /// The exploration generator's position ([`GaussianExploration::word_pos`]).
    pub exploration_word_pos: u128,
    /// The cached `V` (none right after an update).
    pub value_cache: Option<ValueCache>,
}

/// The second-order LSTDQ learner around an approximator.
pub struct Learner<A: QApproximator> {
    approx: A,
    settings: LearnerSettings,
    stats: BatchStatistics,
    exploration: GaussianExploration,
    dropped: usize,
    dropped_total: usize,
    fallbacks_total: usize,
    updates: usize,
    v_cache: Option<(Vec<f64>, Vec<f64>, ValueEvaluation)>,
    log: Option<Box<dyn Write + Send>>,
}

impl<A: QApproximator> std::fmt::Debug for Learner<A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Learner")
            .field("settings", &self.settings)
            .field("batch", &self.stats.len())
            .field("dropped", &self.dropped)
            .field("updates", &self.updates)
            .finish_non_exhaustive()
    }
}

impl<A: QApproximator> Learner<A> {
    /// A learner around `approx`.
    ///
    /// # Errors
    /// Invalid settings, an unsupported Hessian kind, a discount outside `(0, 1]`,
    /// non-finite initial parameters, or bad action bounds.
    pub fn new(approx: A, settings: LearnerSettings) -> Result<Self, LstdqError> {
        let (p, m) = (approx.num_parameters(), approx.action_dim());
        settings.validate(p, m)?;
        if !approx.supports_hessian(settings.hessian) {
            return Err(LstdqError::InvalidSetting {
                field: "hessian",
                reason: format!("the approximator does not offer {:?}", settings.hessian),
            });
        }
        let gamma = approx.discount();
        if !(gamma > 0.0 && gamma <= 1.0) {
            return Err(LstdqError::InvalidSetting {
                field: "discount",
                reason: format!("{gamma} is not in (0, 1]"),
            });
        }
        check_len("parameters", approx.parameters(), p)?;
        check_finite("parameters", approx.parameters())?;
        let exploration = GaussianExploration::new(
            &settings.exploration_std,
            approx.action_lower_bounds(),
            approx.action_upper_bounds(),
            settings.seed,
        )?;
        Ok(Self {
            stats: BatchStatistics::new(p, gamma),
            approx,
            settings,
            exploration,
            dropped: 0,
            dropped_total: 0,
            fallbacks_total: 0,
            updates: 0,
            v_cache: None,
            log: None,
        })
    }

    /// Writes one line per update (IPOPT-like columns) to `w`; silent by default.
    pub fn set_log(&mut self, w: Box<dyn Write + Send>) {
        self.log = Some(w);
    }

    /// The approximator.
    pub fn approximator(&self) -> &A {
        &self.approx
    }

    /// The approximator, mutably (e.g. to evaluate a fallback). Changing its parameters
    /// here does not corrupt the cache (it is keyed by `theta`), but mixes parameters
    /// within a batch.
    pub fn approximator_mut(&mut self) -> &mut A {
        &mut self.approx
    }

    /// The approximator, consuming the learner.
    pub fn into_approximator(self) -> A {
        self.approx
    }

    /// The settings.
    pub fn settings(&self) -> &LearnerSettings {
        &self.settings
    }

    /// Current `theta`.
    pub fn theta(&self) -> &[f64] {
        self.approx.parameters()
    }

    /// Transitions in the current batch.
    pub fn batch_len(&self) -> usize {
        self.stats.len()
    }

    /// Whether the batch holds at least `batch_size` transitions.
    pub fn batch_is_full(&self) -> bool {
        self.stats.len() >= self.settings.batch_size
    }

    /// Transitions dropped since the last update.
    pub fn dropped_in_batch(&self) -> usize {
        self.dropped
    }

    /// Transitions dropped since the start.
    pub fn dropped_total(&self) -> usize {
        self.dropped_total
    }

    /// Number of updates whose SDP failed and that took a fallback step (scaled or none).
    pub fn projection_fallbacks(&self) -> usize {
        self.fallbacks_total
    }

    /// Number of updates done.
    pub fn updates_done(&self) -> usize {
        self.updates
    }

    /// The exploration noise generator (e.g. to perturb a fallback action).
    pub fn exploration_mut(&mut self) -> &mut GaussianExploration {
        &mut self.exploration
    }

    /// The learner's state ([`LearnerState`]), e.g. for a checkpoint.
    pub fn state(&self) -> LearnerState {
        LearnerState {
            theta: self.approx.parameters().to_vec(),
            updates: self.updates,
            dropped_in_batch: self.dropped,
            dropped_total: self.dropped_total,
            projection_fallbacks: self.fallbacks_total,
            batch: self.stats.sums(),
            exploration_word_pos: self.exploration.word_pos(),
            value_cache: self.v_cache.as_ref().map(|(s, th, v)| ValueCache {
                state: s.clone(),
                theta: th.clone(),
                value: v.clone(),
            }),
        }
    }

    /// Puts the learner in `state` (a value of [`Learner::state`] of a learner with the
    /// same settings): sets `theta` in the approximator, the counters, the batch, the
    /// exploration generator's position and the `V` cache.
    ///
    /// # Errors
    /// Wrong lengths or non-finite numbers, or a `theta` the approximator rejects; the
    /// learner is unchanged then.
    pub fn restore_state(&mut self, state: &LearnerState) -> Result<(), LstdqError> {
        let (p, n, m) = (
            self.approx.num_parameters(),
            self.approx.state_dim(),
            self.approx.action_dim(),
        );
        check_len("theta", &state.theta, p)?;
        check_finite("theta", &state.theta)?;
        let mut stats = self.stats.clone();
        stats.set_sums(&state.batch)?;
        if let Some(c) = &state.value_cache {
            check_len("cached state", &c.state, n)?;
            check_len("cached theta", &c.theta, p)?;
            check_shapes(p, m, None, &c.value)?;
        }
        self.approx.set_parameters(&state.theta)?;
        self.stats = stats;
        self.updates = state.updates;
        self.dropped = state.dropped_in_batch;
        self.dropped_total = state.dropped_total;
        self.fallbacks_total = state.projection_fallbacks;
        self.exploration.set_word_pos(state.exploration_word_pos);
        self.v_cache = state
            .value_cache
            .as_ref()
            .map(|c| (c.state.clone(), c.theta.clone(), c.value.clone()));
        Ok(())
    }

    fn value(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        if let Some((s, th, v)) = &self.v_cache
            && bits_eq(s, state)
            && bits_eq(th, self.approx.parameters())
        {
            return Ok(v.clone());
        }
        let v = self.approx.evaluate_v(state)?;
        self.v_cache = Some((state.to_vec(), self.approx.parameters().to_vec(), v.clone()));
        Ok(v)
    }

    /// Evaluates `V(s)` and writes the explored action `clip(pi(s) + e)` into `action`.
    ///
    /// The noise `e` is drawn on every call, also when the evaluation fails, so that the
    /// noise sequence does not depend on failures; on failure `action` is untouched and
    /// the caller applies its fallback.
    ///
    /// # Errors
    /// `Err` for bad input; `Ok(Err(failure))` for a failed evaluation.
    pub fn act(
        &mut self,
        state: &[f64],
        action: &mut [f64],
    ) -> Result<Result<ValueEvaluation, EvaluationFailure>, LstdqError> {
        let (n, m) = (self.approx.state_dim(), self.approx.action_dim());
        check_len("state", state, n)?;
        check_finite("state", state)?;
        if action.len() != m {
            return Err(LstdqError::DimensionMismatch {
                what: "action",
                expected: m,
                found: action.len(),
            });
        }
        let mut noise = vec![0.0; m];
        self.exploration.draw(&mut noise)?;
        let v = match self.value(state) {
            Ok(v) => v,
            Err(f) => return Ok(Err(f)),
        };
        check_shapes(self.approx.num_parameters(), m, None, &v)?;
        if let Some(what) = non_finite_v(&v) {
            return Ok(Err(EvaluationFailure::new(format!("{what} is not finite"))));
        }
        self.exploration.apply(&v.action, &noise, action)?;
        Ok(Ok(v))
    }

    /// Evaluates and records one transition (or drops and counts it).
    ///
    /// # Errors
    /// Bad input or wrong output shapes of the approximator; nothing is recorded then.
    pub fn record(&mut self, t: &Transition<'_>) -> Result<RecordOutcome, LstdqError> {
        check_transition(&self.approx, t)?;
        let q = match self
            .approx
            .evaluate_q(t.state, t.action, self.settings.hessian)
        {
            Ok(q) => q,
            Err(f) => return self.record_evaluated(Err(DropReason::QFailed(f))),
        };
        let v = match self.value(t.next_state) {
            Ok(v) => v,
            Err(f) => return self.record_evaluated(Err(DropReason::VFailed(f))),
        };
        let (p, m, g) = (
            self.approx.num_parameters(),
            self.approx.action_dim(),
            self.approx.discount(),
        );
        let e = finish_evaluation(p, m, g, t.cost, q, v)?;
        self.record_evaluated(e)
    }

    /// Records a transition evaluated elsewhere (e.g. by
    /// [`evaluate_transitions_parallel`]) with the current `theta`.
    ///
    /// # Errors
    /// Wrong lengths or non-finite terms; nothing is recorded then.
    pub fn record_evaluated(
        &mut self,
        e: Result<EvaluatedTransition, DropReason>,
    ) -> Result<RecordOutcome, LstdqError> {
        match e {
            Ok(e) => {
                self.stats.add(&TransitionTerms {
                    td_error: e.td_error,
                    grad_q: &e.q.gradient,
                    hess_q: &e.q.hessian,
                    grad_v_next: &e.v_next.gradient,
                })?;
                Ok(RecordOutcome::Recorded {
                    td_error: e.td_error,
                })
            }
            Err(reason) => {
                self.dropped += 1;
                self.dropped_total += 1;
                Ok(RecordOutcome::Dropped(reason))
            }
        }
    }

    /// Evaluates `transitions` on `threads` threads and records them in input order: the
    /// batch is bit for bit the one [`record`](Self::record) would build.
    ///
    /// # Errors
    /// Bad input or wrong output shapes (nothing is recorded then).
    pub fn record_parallel(
        &mut self,
        transitions: &[Transition<'_>],
        threads: usize,
    ) -> Result<Vec<RecordOutcome>, LstdqError>
    where
        A: Clone + Send,
    {
        let evaluated = evaluate_transitions_parallel(
            &self.approx,
            transitions,
            self.settings.hessian,
            threads,
        )?;
        evaluated
            .into_iter()
            .map(|e| self.record_evaluated(e))
            .collect()
    }

    /// The batch update: `F = -alpha A^+ b`, its projection `d`, `theta <- theta + d`.
    /// The batch and the drop count are emptied.
    ///
    /// # Errors
    /// [`LstdqError::EmptyBatch`], a linear-algebra failure, or a parameter vector the
    /// approximator rejects; `theta` and the batch are unchanged then.
    pub fn update(&mut self) -> Result<UpdateReport, LstdqError> {
        let (Some(a), Some(b), Some(mean_td), Some(rms_td)) = (
            self.stats.a(),
            self.stats.b(),
            self.stats.mean_td_error(),
            self.stats.rms_td_error(),
        ) else {
            return Err(LstdqError::EmptyBatch);
        };
        let theta_before = self.approx.parameters().to_vec();
        let p = theta_before.len();
        let exact = &self.settings.exact_parameters;
        let rest: Vec<usize> = (0..p).filter(|i| exact.binary_search(i).is_err()).collect();
        // The exactly solved block: A_ee^+ (empty when there is none).
        let (ne, nr) = (exact.len(), rest.len());
        let a_ref: &[f64] = &a;
        let block = |rows: &[usize], cols: &[usize]| {
            faer::Mat::from_fn(rows.len(), cols.len(), |i, j| a_ref[rows[i] * p + cols[j]])
        };
        let a_ee_inv = crate::dense::pseudo_inverse(block(exact, exact).as_ref(), 1e-12)?;
        let a_re = block(&rest, exact);
        let a_er = block(exact, &rest);
        let b_e = faer::Col::from_fn(ne, |k| b[exact[k]]);
        // The Schur complement and its right-hand side.
        let (s_rr, s_b) = if ne == 0 {
            (a.clone(), b.clone())
        } else {
            let s_rr = block(&rest, &rest) - &a_re * (&a_ee_inv * &a_er);
            let corr_b = &a_re * (&a_ee_inv * &b_e);
            let s_b: Vec<f64> = rest
                .iter()
                .enumerate()
                .map(|(k, &i)| b[i] - corr_b[k])
                .collect();
            (crate::dense::row_major(s_rr.as_ref()), s_b)
        };
        let reduced = newton_step(
            &s_rr,
            &s_b,
            self.settings.step_size,
            &self.settings.regularisation,
        )?;
        let mut full_step = vec![0.0; p];
        for (k, &i) in rest.iter().enumerate() {
            full_step[i] = reduced.step[k];
        }
        let newton = crate::newton::NewtonStep {
            step: full_step,
            conditioning: reduced.conditioning,
        };
        let step_norm = newton.step.iter().map(|f| f * f).sum::<f64>().sqrt();
        let trust_region_scale = match self.settings.max_step_norm {
            Some(r) if step_norm > r => r / step_norm,
            _ => 1.0,
        };
        let limited: Vec<f64> = newton.step.iter().map(|f| f * trust_region_scale).collect();
        let mut projection = project_step(
            &theta_before,
            &limited,
            &self.settings.constraints,
            &self.settings.projection,
        )?;
        if ne > 0 {
            // d_e = -A_ee^+ (b_e + A_er d_r), with the d_r actually taken.
            let d_r = faer::Col::from_fn(nr, |k| projection.step_after[rest[k]]);
            let d_e = &a_ee_inv * (&a_er * &d_r + &b_e);
            for (k, &i) in exact.iter().enumerate() {
                projection.step_after[i] = -d_e[k];
            }
        }
        let theta_after: Vec<f64> = theta_before
            .iter()
            .zip(&projection.step_after)
            .map(|(t, d)| t + d)
            .collect();
        check_finite("updated parameters", &theta_after)?;
        self.approx.set_parameters(&theta_after)?;
        let report = UpdateReport {
            update_index: self.updates,
            transitions_used: self.stats.len(),
            dropped: self.dropped,
            theta_before,
            theta_after,
            newton_step: newton.step,
            trust_region_scale,
            projection,
            mean_td_error: mean_td,
            rms_td_error: rms_td,
            conditioning: newton.conditioning,
        };
        if matches!(
            report.projection.outcome,
            ProjectionOutcome::FallbackScaled { .. } | ProjectionOutcome::FallbackNoStep
        ) {
            self.fallbacks_total += 1;
        }
        self.stats.clear();
        self.dropped = 0;
        self.updates += 1;
        self.v_cache = None;
        self.write_log(&report);
        Ok(report)
    }

    fn write_log(&mut self, r: &UpdateReport) {
        let Some(w) = self.log.as_mut() else { return };
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if r.update_index.is_multiple_of(10) {
            let _ = writeln!(
                w,
                "update     n drop   mean_td    rms_td  sig_min   sig_max   cond      rank used  eig_min    ||F||     ||d||     projection"
            );
        }
        let c = &r.conditioning;
        let _ = writeln!(
            w,
            "{:6} {:5} {:4} {:9.2e} {:9.2e} {:9.2e} {:9.2e} {:9.2e} {:4} {:4} {:9.2e} {:9.2e} {:9.2e} {:?}/{:?}",
            r.update_index,
            r.transitions_used,
            r.dropped,
            r.mean_td_error,
            r.rms_td_error,
            c.sigma_min,
            c.sigma_max,
            c.condition_number,
            c.numerical_rank,
            c.directions_used,
            c.sym_eigen_min,
            norm(&r.newton_step),
            norm(&r.projection.step_after),
            r.projection.outcome,
            r.projection.sdp_status,
        );
    }
}

fn bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}
