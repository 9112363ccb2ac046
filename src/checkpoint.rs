//! Checkpoints of a learning run: everything the continuation of
//! [`crate::learn::run_learning`] depends on after an update, as RON.
//!
//! A [`LearningCheckpoint`] holds the step index, the plant's state and the positions of
//! the two ChaCha20 streams (plant stream 0, exploration stream 1), the learner's state
//! ([`rl_lstdq::LearnerState`]: `theta`, counters, the batch sums, the `V` cache), the
//! lap in progress and the finished laps, the fallback plan, the controller's warm-start
//! memory ([`crate::mpc::WorkspaceMemory`] of the `V` and the `Q` NLP, the solver
//! workspaces' memory of earlier solves included), the run's
//! counters, and what it must be resumed with: the learning settings (transitions, step
//! size, Hessian, seed, trust region) and a hash of the scenario. RON writes every `f64`
//! with Rust's shortest round-trip formatting (`inf`, `-inf` and `NaN` included), so a
//! checkpoint read back is the checkpoint written, bit for bit (`tests/resume.rs`).

use std::path::Path;

use crate::Scenario;
use crate::scenario::{ThetaSpec, hessian_name};
use rl_lstdq::HessianKind;
use rl_lstdq::batch::BatchSums;
use rl_lstdq::{LearnerState, ValueCache, ValueEvaluation};
use rnmpc_ocp::nlp::{HessianDegeneracy, Solution, SolverMemory, Statistics, Status, WarmStart};
use serde::{Deserialize, Serialize};
use wmr_sim::laps::LapSummary;

use crate::AppError;
use crate::learn::LearningConfig;
use crate::mpc::{StatusCounts, WorkspaceMemory};

/// The most solves of one NLP a learning step can make (a warm solve, its retries, the
/// one-off ladder of up to 10 reference steps and its continuation), with room to spare:
/// the bound of a checkpoint's solve counters.
pub const MAX_SOLVES_PER_STEP: usize = 1000;

/// The most interior-point iterations of one solve (restoration included), with room to
/// spare: the bound of a checkpoint's iteration counters.
pub const MAX_ITERATIONS_PER_SOLVE: usize = 100_000;

/// The version of the checkpoint format written by this build.
pub const CHECKPOINT_FORMAT: u32 = 1;

/// A checkpoint of a learning run, taken right after an update.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningCheckpoint {
    /// [`CHECKPOINT_FORMAT`] of the build that wrote it.
    pub format: u32,
    /// [`scenario_hash`] of the scenario of the run.
    pub scenario_hash: u64,
    /// The settings of the run.
    pub config: CheckpointConfig,
    /// The number of update 0 in the file names and `learning.csv` (the CLI's
    /// `--first-update` of the run that wrote it).
    pub first_update: usize,
    /// Plant steps done: the next step's index `k`.
    pub step: usize,
    /// The plant's state `s_k`.
    pub plant_state: [f64; 3],
    /// The position of the plant's disturbance stream (ChaCha20 words).
    pub plant_word_pos: u64,
    /// The learner.
    pub learner: LearnerCheckpoint,
    /// The lap bookkeeping.
    pub laps: LapsCheckpoint,
    /// The fallback plan: inputs left of the last successful policy solution.
    pub fallback_plan: Vec<[f64; 2]>,
    /// Steps whose policy solve failed so far.
    pub policy_failures: usize,
    /// `V` and `Q` evaluations that failed on every rung so far.
    pub failed_solves: usize,
    /// Warm-start memory of the `V` NLP.
    pub policy: WorkspaceCheckpoint,
    /// Warm-start memory of the `Q` NLP.
    pub action_value: WorkspaceCheckpoint,
}

/// The learning settings a run must be resumed with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Transitions of the whole run.
    pub transitions: usize,
    /// The step size `alpha`.
    pub step_size: f64,
    /// The Hessian of `Q`.
    #[serde(with = "crate::scenario::hessian_spelling")]
    pub hessian: HessianKind,
    /// The seed (plant stream 0, exploration stream 1).
    pub seed: u64,
    /// The trust region.
    pub max_step_norm: Option<f64>,
    /// Whether `M` was learned as a symmetric matrix (72 parameters; older checkpoints,
    /// without the field, were not).
    #[serde(default)]
    pub symmetric_m: bool,
}

/// [`rl_lstdq::LearnerState`] as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerCheckpoint {
    /// The learner's current parameters: `theta` in the canonical order, or with
    /// `symmetric_m` the reduced vector (`M`'s upper triangle in place of `M`).
    pub theta: Vec<f64>,
    /// Updates done.
    pub updates: usize,
    /// Transitions dropped since the last update.
    pub dropped_in_batch: usize,
    /// Transitions dropped since the start.
    pub dropped_total: usize,
    /// Updates that took a projection fallback.
    pub projection_fallbacks: usize,
    /// Transitions in the batch being filled.
    pub batch_count: usize,
    /// The batch's sum of the `A` terms (row-major; empty when the batch is).
    pub batch_a_sum: Vec<f64>,
    /// The batch's sum of the `b` terms (empty when the batch is).
    pub batch_b_sum: Vec<f64>,
    /// The batch's sum of TD errors.
    pub batch_td_sum: f64,
    /// The batch's sum of squared TD errors.
    pub batch_td_sq_sum: f64,
    /// The position of the exploration stream (ChaCha20 words).
    pub exploration_word_pos: u64,
    /// The cached `V(s)`: `(state, theta, value, action, gradient)`.
    pub value_cache: Option<CachedValue>,
}

/// [`rl_lstdq::ValueCache`] as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CachedValue {
    /// The state.
    pub state: Vec<f64>,
    /// `theta` at the evaluation.
    pub theta: Vec<f64>,
    /// `V(s)`.
    pub value: f64,
    /// `pi(s)`.
    pub action: Vec<f64>,
    /// `grad V(s)`.
    pub gradient: Vec<f64>,
}

/// The lap bookkeeping as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LapsCheckpoint {
    /// Steps per lap.
    pub lap_steps: usize,
    /// Steps recorded in the lap in progress.
    pub steps_in_current_lap: usize,
    /// The lap in progress (its `max_violation` and `min_clearance` are `-inf` and
    /// `inf` before its first step).
    pub current: LapSummary,
    /// The finished laps.
    pub finished: Vec<LapSummary>,
}

/// [`WorkspaceMemory`] as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceCheckpoint {
    /// The warm-start buffer.
    pub warm: PrimalDual,
    /// Reference index of the last successful solve.
    pub last_success: Option<usize>,
    /// The last successful solution.
    pub last_good: Option<GoodSolution>,
    /// Solves that ended `Solved`.
    pub solved: usize,
    /// Solves that ended `SolvedToAcceptableLevel`.
    pub acceptable: usize,
    /// Solves that failed.
    pub failed: usize,
    /// Iterations over all solves.
    pub iterations: usize,
    /// The solver workspace's memory of earlier solves.
    pub solver: SolverCheckpoint,
}

/// [`SolverMemory`] as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverCheckpoint {
    /// The main iteration's structural-degeneracy verdict.
    pub degeneracy: Degeneracy,
    /// Its count of matrices singular at `delta_w = 0` so far.
    pub singular_matrices: usize,
    /// The restoration iteration's verdict.
    pub restoration_degeneracy: Degeneracy,
    /// Its count.
    pub restoration_singular_matrices: usize,
    /// The main iteration's verdict on the constraint block (`jac_degenerate`).
    pub jacobian_degeneracy: Degeneracy,
    /// Its count.
    pub jacobian_singular_matrices: usize,
    /// The restoration iteration's constraint-block verdict.
    pub restoration_jacobian_degeneracy: Degeneracy,
    /// Its count.
    pub restoration_jacobian_singular_matrices: usize,
    /// The Ruiz iterate the next final KKT system's equilibration starts from.
    pub equilibration: Vec<f64>,
}

/// [`HessianDegeneracy`] as stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Degeneracy {
    /// Not decided yet.
    NotYetDetermined,
    /// Not degenerate.
    NotDegenerate,
    /// Degenerate.
    Degenerate,
}

impl From<HessianDegeneracy> for Degeneracy {
    fn from(d: HessianDegeneracy) -> Self {
        match d {
            HessianDegeneracy::NotYetDetermined => Self::NotYetDetermined,
            HessianDegeneracy::NotDegenerate => Self::NotDegenerate,
            HessianDegeneracy::Degenerate => Self::Degenerate,
        }
    }
}

impl From<Degeneracy> for HessianDegeneracy {
    fn from(d: Degeneracy) -> Self {
        match d {
            Degeneracy::NotYetDetermined => Self::NotYetDetermined,
            Degeneracy::NotDegenerate => Self::NotDegenerate,
            Degeneracy::Degenerate => Self::Degenerate,
        }
    }
}

/// A primal-dual point (an NLP's `x`, `lambda`, `z_l`, `z_u`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrimalDual {
    /// Primal point.
    pub x: Vec<f64>,
    /// Constraint multipliers.
    pub lambda: Vec<f64>,
    /// Lower bound multipliers.
    pub z_l: Vec<f64>,
    /// Upper bound multipliers.
    pub z_u: Vec<f64>,
}

/// A successful [`Solution`] as stored (its statistics, timings included, are not).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoodSolution {
    /// `SolvedToAcceptableLevel` rather than `Solved`.
    pub acceptable: bool,
    /// The point.
    pub point: PrimalDual,
    /// `g(x)`.
    pub g: Vec<f64>,
    /// `f(x)`.
    pub objective: f64,
    /// Final barrier parameter.
    pub mu: f64,
    /// Final constraint violation.
    pub constr_viol: f64,
    /// Final dual infeasibility.
    pub dual_inf: f64,
}

fn invalid(field: &str, reason: impl Into<String>) -> AppError {
    AppError::Resume {
        field: field.to_string(),
        reason: reason.into(),
    }
}

fn word_pos(field: &str, w: u128) -> Result<u64, AppError> {
    u64::try_from(w).map_err(|_| invalid(field, format!("{w} does not fit in 64 bits")))
}

impl PrimalDual {
    fn from_warm(w: &WarmStart) -> Self {
        Self {
            x: w.x.clone(),
            lambda: w.lambda.clone(),
            z_l: w.z_l.clone(),
            z_u: w.z_u.clone(),
        }
    }

    fn to_warm(&self) -> WarmStart {
        WarmStart {
            x: self.x.clone(),
            lambda: self.lambda.clone(),
            z_l: self.z_l.clone(),
            z_u: self.z_u.clone(),
        }
    }
}

impl WorkspaceCheckpoint {
    /// The stored form of a workspace's memory.
    pub fn from_memory(m: &WorkspaceMemory) -> Self {
        Self {
            warm: PrimalDual::from_warm(&m.warm),
            last_success: m.last_success,
            last_good: m.last_good.as_ref().map(|s| GoodSolution {
                acceptable: s.status == Status::SolvedToAcceptableLevel,
                point: PrimalDual {
                    x: s.x.clone(),
                    lambda: s.lambda.clone(),
                    z_l: s.z_l.clone(),
                    z_u: s.z_u.clone(),
                },
                g: s.g.clone(),
                objective: s.objective,
                mu: s.mu,
                constr_viol: s.constr_viol,
                dual_inf: s.dual_inf,
            }),
            solved: m.counts.solved,
            acceptable: m.counts.acceptable,
            failed: m.counts.failed,
            iterations: m.counts.iterations,
            solver: SolverCheckpoint {
                degeneracy: m.solver.degeneracy.into(),
                singular_matrices: m.solver.singular_matrices,
                restoration_degeneracy: m.solver.restoration_degeneracy.into(),
                restoration_singular_matrices: m.solver.restoration_singular_matrices,
                jacobian_degeneracy: m.solver.jacobian_degeneracy.into(),
                jacobian_singular_matrices: m.solver.jacobian_singular_matrices,
                restoration_jacobian_degeneracy: m.solver.restoration_jacobian_degeneracy.into(),
                restoration_jacobian_singular_matrices: m
                    .solver
                    .restoration_jacobian_singular_matrices,
                equilibration: m.equilibration.clone(),
            },
        }
    }

    /// The workspace's memory.
    pub fn to_memory(&self) -> WorkspaceMemory {
        WorkspaceMemory {
            warm: self.warm.to_warm(),
            last_success: self.last_success,
            last_good: self.last_good.as_ref().map(|g| Solution {
                status: if g.acceptable {
                    Status::SolvedToAcceptableLevel
                } else {
                    Status::Solved
                },
                x: g.point.x.clone(),
                objective: g.objective,
                g: g.g.clone(),
                lambda: g.point.lambda.clone(),
                z_l: g.point.z_l.clone(),
                z_u: g.point.z_u.clone(),
                mu: g.mu,
                constr_viol: g.constr_viol,
                dual_inf: g.dual_inf,
                statistics: Statistics::default(),
            }),
            counts: StatusCounts {
                solved: self.solved,
                acceptable: self.acceptable,
                failed: self.failed,
                iterations: self.iterations,
            },
            solver: SolverMemory {
                degeneracy: self.solver.degeneracy.into(),
                singular_matrices: self.solver.singular_matrices,
                restoration_degeneracy: self.solver.restoration_degeneracy.into(),
                restoration_singular_matrices: self.solver.restoration_singular_matrices,
                jacobian_degeneracy: self.solver.jacobian_degeneracy.into(),
                jacobian_singular_matrices: self.solver.jacobian_singular_matrices,
                restoration_jacobian_degeneracy: self.solver.restoration_jacobian_degeneracy.into(),
                restoration_jacobian_singular_matrices: self
                    .solver
                    .restoration_jacobian_singular_matrices,
            },
            equilibration: self.solver.equilibration.clone(),
        }
    }
}

impl LearnerCheckpoint {
    /// The stored form of a learner's state.
    ///
    /// # Errors
    /// [`AppError::Resume`] if the exploration stream is beyond `2^64` words.
    pub fn from_state(s: &LearnerState) -> Result<Self, AppError> {
        // An empty batch's sums are zeros: stored as empty vectors.
        let empty = s.batch.count == 0
            && s.batch
                .a_sum
                .iter()
                .chain(&s.batch.b_sum)
                .all(|v| v.to_bits() == 0);
        Ok(Self {
            theta: s.theta.clone(),
            updates: s.updates,
            dropped_in_batch: s.dropped_in_batch,
            dropped_total: s.dropped_total,
            projection_fallbacks: s.projection_fallbacks,
            batch_count: s.batch.count,
            batch_a_sum: if empty {
                Vec::new()
            } else {
                s.batch.a_sum.clone()
            },
            batch_b_sum: if empty {
                Vec::new()
            } else {
                s.batch.b_sum.clone()
            },
            batch_td_sum: s.batch.td_sum,
            batch_td_sq_sum: s.batch.td_sq_sum,
            exploration_word_pos: word_pos("learner.exploration_word_pos", s.exploration_word_pos)?,
            value_cache: s.value_cache.as_ref().map(|c| CachedValue {
                state: c.state.clone(),
                theta: c.theta.clone(),
                value: c.value.value,
                action: c.value.action.clone(),
                gradient: c.value.gradient.clone(),
            }),
        })
    }

    /// The learner's state, for `p` parameters.
    pub fn to_state(&self, p: usize) -> LearnerState {
        let (a_sum, b_sum) = if self.batch_a_sum.is_empty() && self.batch_b_sum.is_empty() {
            (vec![0.0; p * p], vec![0.0; p])
        } else {
            (self.batch_a_sum.clone(), self.batch_b_sum.clone())
        };
        LearnerState {
            theta: self.theta.clone(),
            updates: self.updates,
            dropped_in_batch: self.dropped_in_batch,
            dropped_total: self.dropped_total,
            projection_fallbacks: self.projection_fallbacks,
            batch: BatchSums {
                count: self.batch_count,
                a_sum,
                b_sum,
                td_sum: self.batch_td_sum,
                td_sq_sum: self.batch_td_sq_sum,
            },
            exploration_word_pos: u128::from(self.exploration_word_pos),
            value_cache: self.value_cache.as_ref().map(|c| ValueCache {
                state: c.state.clone(),
                theta: c.theta.clone(),
                value: ValueEvaluation {
                    value: c.value,
                    action: c.action.clone(),
                    gradient: c.gradient.clone(),
                },
            }),
        }
    }
}

/// FNV-1a (64 bits) of `bytes`.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// A hash of everything in `scenario` that acts on a learning run after its start: the
/// FNV-1a of its RON without the fields that do not (`name`, `laps`, the initial
/// `theta`) or that a run overrides and a checkpoint compares one by one (the seed, and
/// the learning's transitions, step size, Hessian and trust region).
pub fn scenario_hash(scenario: &Scenario) -> u64 {
    let mut s = scenario.clone();
    s.name.clear();
    s.laps = 0;
    s.theta = ThetaSpec {
        m: [0.0; 9],
        dbar: Vec::new(),
        lambda: [0.0; 6],
        sigma: Vec::new(),
    };
    s.seeds.base = 0;
    s.learning.transitions = 0;
    s.learning.step_size = 0.0;
    s.learning.paper_step_size = 0.0;
    s.learning.hessian = HessianKind::Exact;
    s.learning.max_step_norm = None;
    // The evaluation and the other learner's settings do not act on an LSTDQ run.
    s.evaluation = crate::scenario::EvaluationSpec::default();
    s.learning.method = crate::scenario::LearningMethod::Lstdq;
    s.learning.dpg = crate::scenario::DpgSpec::default();
    let text = ron::to_string(&s).unwrap_or_default();
    fnv1a(text.as_bytes())
}

impl CheckpointConfig {
    /// The settings of a run of `config` on `scenario`.
    pub fn of(scenario: &Scenario, config: &LearningConfig) -> Self {
        Self {
            transitions: config.transitions,
            step_size: config.step_size,
            hessian: config.hessian,
            seed: scenario.seeds.base,
            max_step_norm: config.max_step_norm,
            symmetric_m: config.symmetric_m,
        }
    }
}

impl LearningCheckpoint {
    /// Checks that the checkpoint belongs to a run of `config` on `scenario`.
    ///
    /// # Errors
    /// [`AppError::Resume`] naming the first field that differs.
    pub fn check_compatible(
        &self,
        scenario: &Scenario,
        config: &LearningConfig,
    ) -> Result<(), AppError> {
        if self.format != CHECKPOINT_FORMAT {
            return Err(invalid(
                "format",
                format!(
                    "the checkpoint has format {}, this build reads {CHECKPOINT_FORMAT}",
                    self.format
                ),
            ));
        }
        let mine = CheckpointConfig::of(scenario, config);
        let c = &self.config;
        let differs = |field: &str, theirs: String, ours: String| {
            Err(invalid(
                field,
                format!("the checkpoint's run used {theirs}, this run {ours}"),
            ))
        };
        if c.seed != mine.seed {
            return differs("seed", c.seed.to_string(), mine.seed.to_string());
        }
        if c.transitions != mine.transitions {
            return differs(
                "transitions",
                c.transitions.to_string(),
                mine.transitions.to_string(),
            );
        }
        if c.step_size.to_bits() != mine.step_size.to_bits() {
            return differs(
                "step_size",
                format!("{:?}", c.step_size),
                format!("{:?}", mine.step_size),
            );
        }
        if c.hessian != mine.hessian {
            return differs(
                "hessian",
                hessian_name(c.hessian).to_string(),
                hessian_name(mine.hessian).to_string(),
            );
        }
        if c.max_step_norm.map(f64::to_bits) != mine.max_step_norm.map(f64::to_bits) {
            return differs(
                "max_step_norm",
                format!("{:?}", c.max_step_norm),
                format!("{:?}", mine.max_step_norm),
            );
        }
        if c.symmetric_m != mine.symmetric_m {
            return differs(
                "symmetric_m",
                c.symmetric_m.to_string(),
                mine.symmetric_m.to_string(),
            );
        }
        let hash = scenario_hash(scenario);
        if self.scenario_hash != hash {
            return Err(invalid(
                "scenario_hash",
                format!(
                    "the scenario differs from the checkpoint's run (hash {:#018x}, this \
                     scenario {hash:#018x}): same file, same batch size, noise, costs, \
                     obstacles, ...?",
                    self.scenario_hash
                ),
            ));
        }
        if self.step > c.transitions {
            return Err(invalid(
                "step",
                format!(
                    "{} is beyond the run's {} transitions",
                    self.step, c.transitions
                ),
            ));
        }
        if self.laps.lap_steps != scenario.reference.lap_steps.max(1) {
            return Err(invalid(
                "laps.lap_steps",
                format!(
                    "{} steps per lap, the scenario has {}",
                    self.laps.lap_steps, scenario.reference.lap_steps
                ),
            ));
        }
        self.check_consistent(scenario)
    }

    /// Checks the checkpoint's parts against each other: it is taken right after an
    /// update, so the batch is empty and every step so far is a recorded transition of
    /// one of the `updates` full batches, a dropped transition or a step whose policy
    /// solve failed; the laps account for every step; the counters do not exceed what
    /// they count; the stored values are finite where a run can only write finite ones.
    /// A hand-edited or damaged checkpoint is refused here instead of resuming into a
    /// run that overwrites the files of earlier updates.
    ///
    /// # Errors
    /// [`AppError::Resume`] naming the first field that does not fit.
    pub fn check_consistent(&self, scenario: &Scenario) -> Result<(), AppError> {
        let l = &self.learner;
        let batch = scenario.learning.batch_size;
        if l.updates == 0 {
            return Err(invalid(
                "learner.updates",
                "is 0, but a checkpoint is written after an update",
            ));
        }
        if l.batch_count != 0
            || l.dropped_in_batch != 0
            || !l.batch_a_sum.is_empty()
            || !l.batch_b_sum.is_empty()
            || l.batch_td_sum.to_bits() != 0
            || l.batch_td_sq_sum.to_bits() != 0
        {
            return Err(invalid(
                "learner.batch_count",
                "the batch of a checkpoint is empty (it is written right after an update)",
            ));
        }
        let accounted = l
            .updates
            .checked_mul(batch)
            .and_then(|n| n.checked_add(l.dropped_total))
            .and_then(|n| n.checked_add(self.policy_failures));
        if accounted != Some(self.step) {
            return Err(invalid(
                "step",
                format!(
                    "{} does not fit {} updates of {batch} transitions, {} dropped transitions \
                     and {} failed policy solves",
                    self.step, l.updates, l.dropped_total, self.policy_failures
                ),
            ));
        }
        if l.projection_fallbacks > l.updates {
            return Err(invalid(
                "learner.projection_fallbacks",
                format!(
                    "{} exceeds the {} updates",
                    l.projection_fallbacks, l.updates
                ),
            ));
        }
        if l.theta.iter().any(|v| !v.is_finite()) {
            return Err(invalid("learner.theta", "has a non-finite entry"));
        }
        let laps = &self.laps;
        let lap_steps = laps.lap_steps;
        let finished_steps = laps.finished.len().checked_mul(lap_steps);
        if laps.steps_in_current_lap >= lap_steps
            || finished_steps.and_then(|n| n.checked_add(laps.steps_in_current_lap))
                != Some(self.step)
        {
            return Err(invalid(
                "laps.steps_in_current_lap",
                format!(
                    "{} finished laps of {lap_steps} steps and {} steps of the lap in \
                     progress are not the checkpoint's {} steps",
                    laps.finished.len(),
                    laps.steps_in_current_lap,
                    self.step
                ),
            ));
        }
        for (i, lap) in laps.finished.iter().chain([&laps.current]).enumerate() {
            let name = if i < laps.finished.len() {
                format!("laps.finished[{i}]")
            } else {
                "laps.current".to_string()
            };
            if lap.lap != i {
                return Err(invalid(
                    &format!("{name}.lap"),
                    format!("is {}, the laps are numbered from 0 in order", lap.lap),
                ));
            }
            if !(lap.cost.is_finite() && lap.cost >= 0.0) || lap.violation_steps > lap_steps {
                return Err(invalid(
                    &name,
                    "a lap's cost is finite and non-negative, its violating steps at most \
                     the lap's",
                ));
            }
        }
        // A step makes a handful of solves of each NLP (retries and the one-off ladder
        // included), each of at most a few thousand iterations: counters beyond these
        // bounds are damage, not a run's history.
        for (name, w) in [
            ("policy", &self.policy),
            ("action_value", &self.action_value),
        ] {
            let solves = w
                .solved
                .checked_add(w.acceptable)
                .and_then(|n| n.checked_add(w.failed));
            let most = self
                .step
                .saturating_add(1)
                .saturating_mul(MAX_SOLVES_PER_STEP);
            if solves.is_none_or(|n| n > most) {
                return Err(invalid(
                    &format!("{name}.solved"),
                    format!(
                        "{} + {} + {} solves in {} steps (at most {MAX_SOLVES_PER_STEP} a step)",
                        w.solved, w.acceptable, w.failed, self.step
                    ),
                ));
            }
            if w.iterations > most.saturating_mul(MAX_ITERATIONS_PER_SOLVE) {
                return Err(invalid(
                    &format!("{name}.iterations"),
                    format!(
                        "{} iterations in {} steps (at most {MAX_ITERATIONS_PER_SOLVE} a solve)",
                        w.iterations, self.step
                    ),
                ));
            }
        }
        if self.failed_solves > self.step.saturating_add(1).saturating_mul(4) {
            return Err(invalid(
                "failed_solves",
                format!(
                    "{} failed evaluations in {} steps (at most 4 a step)",
                    self.failed_solves, self.step
                ),
            ));
        }
        if self.fallback_plan.len() > scenario.horizon
            || self.fallback_plan.iter().flatten().any(|v| !v.is_finite())
        {
            return Err(invalid(
                "fallback_plan",
                format!(
                    "holds at most the horizon's {} finite inputs",
                    scenario.horizon
                ),
            ));
        }
        Ok(())
    }

    /// The checkpoint as RON (pretty, arrays on one line).
    ///
    /// # Errors
    /// [`AppError::Argument`] if serialisation fails.
    pub fn to_ron(&self) -> Result<String, AppError> {
        let pretty = ron::ser::PrettyConfig::default().compact_arrays(true);
        ron::ser::to_string_pretty(self, pretty).map_err(|e| AppError::Argument {
            argument: "checkpoint".into(),
            reason: e.to_string(),
        })
    }

    /// A checkpoint from RON.
    ///
    /// # Errors
    /// [`AppError::Checkpoint`] with the parser's message and position, and the path of
    /// the field there (e.g. `policy.warm.x`), when the text is not a checkpoint, e.g. a
    /// truncated file.
    pub fn from_ron(text: &str, path: &Path) -> Result<Self, AppError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        ron::from_str(text).map_err(|e| {
            let field = field_at(text, e.span.start.line, e.span.start.col);
            AppError::Checkpoint {
                path: path.display().to_string(),
                reason: if field.is_empty() {
                    e.to_string()
                } else {
                    format!("{e} (in `{field}`)")
                },
            }
        })
    }

    /// Writes the checkpoint to `path` (through a temporary file renamed over it, so
    /// that an interrupted write leaves no truncated checkpoint).
    ///
    /// # Errors
    /// [`AppError::Write`].
    pub fn write(&self, path: &Path) -> Result<(), AppError> {
        let text = self.to_ron()?;
        let tmp = path.with_extension("ron.tmp");
        let err = |source| AppError::Write {
            path: path.display().to_string(),
            source,
        };
        std::fs::write(&tmp, text).map_err(err)?;
        std::fs::rename(&tmp, path).map_err(err)
    }

    /// Reads a checkpoint written by [`LearningCheckpoint::write`].
    ///
    /// # Errors
    /// [`AppError::Read`], or [`AppError::Checkpoint`] for a malformed file.
    pub fn read(path: &Path) -> Result<Self, AppError> {
        let text = std::fs::read_to_string(path).map_err(|source| AppError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_ron(&text, path)
    }
}

/// The path of the field open at `line:col` (1-based) of a RON text, e.g.
/// `policy.warm.x` (empty outside every field).
fn field_at(text: &str, line: usize, col: usize) -> String {
    let mut offset = 0;
    for (i, l) in text.split_inclusive('\n').enumerate() {
        if i + 1 == line {
            offset += l
                .char_indices()
                .nth(col.saturating_sub(1))
                .map_or(l.len(), |(b, _)| b);
            break;
        }
        offset += l.len();
    }
    // The field name at each nesting depth, and the identifier just read.
    let mut stack: Vec<Option<&str>> = vec![None];
    let (mut start, mut ident) = (None, None);
    for (i, c) in text[..offset.min(text.len())].char_indices() {
        if c.is_ascii_alphanumeric() || c == '_' {
            start.get_or_insert(i);
            continue;
        }
        if let Some(b) = start.take() {
            ident = Some(&text[b..i]);
        }
        match c {
            ':' => {
                if let (Some(name), Some(top)) = (ident.take(), stack.last_mut()) {
                    *top = Some(name);
                }
            }
            '(' | '[' => {
                stack.push(None);
                ident = None;
            }
            ')' | ']' => {
                if stack.len() > 1 {
                    stack.pop();
                }
                ident = None;
            }
            c if c.is_whitespace() => {}
            _ => ident = None,
        }
    }
    stack.into_iter().flatten().collect::<Vec<_>>().join(".")
}

/// The plant's word position as stored.
pub(crate) fn plant_word_pos(w: u128) -> Result<u64, AppError> {
    word_pos("plant_word_pos", w)
}
