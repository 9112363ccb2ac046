//! The closed-loop learner: second-order LSTDQ (`rl-lstdq`) tuning the robust NMPC's
//! `theta` on the real plant, as the paper's section 3 and the spec's section 5 describe.
//!
//! [`RobotQ`] makes the robust NMPC a [`QApproximator`]: its state is
//! `(px, py, psi, k)` (the plant's state and the reference index, since the reference
//! moves), `V(s)` and `pi(s)` come from the policy NLP, `Q(s, a)` from the NLP with `u_0`
//! fixed, gradients and Hessians (exact through `dz*/dtheta`, or the paper's
//! `d2L/dtheta2`) from `rnmpc-sens`. A failed warm solve is retried primal-only from the
//! last good solution (as in the closed loop), then by
//! [`MpcController::evaluate_one_off`] (cold, then warm solves along the reference); a
//! solve that fails on every rung is an
//! [`EvaluationFailure`]: the learner drops the transition and counts it, and the plant
//! runs on a fallback action (the previous plan's next input, or the reference input
//! clipped).
//!
//! Every `batch_size` recorded transitions the learner updates `theta`
//! (`F = -alpha A^+ b`, pseudo-inverse with a relative cut-off, then the SDP projection
//! that keeps `Lambda` PSD and `sigma >= 0`); after each update [`learn`] writes
//! `theta_NNN.ron` (structured, readable by `rl-rnmpc solve --theta`), a full checkpoint
//! `checkpoint_NNN.ron` ([`crate::checkpoint`]; [`run_learning_resumable`] continues its
//! run) and a row of `learning.csv`; `laps.csv` holds the closed-loop cost of every lap.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::Scenario;
use crate::scenario::{LearningMethod, ThetaSpec, ValueBaseline};
use rl_lstdq::{
    EvaluationFailure, HessianKind, Learner, LearnerSettings, ParameterError, ProjectionOutcome,
    PsdBlock, QApproximator, QEvaluation, StateFeatures, StepConstraints, TiedParameters,
    Transition, UpdateReport, ValueEvaluation, WithBaseline, symmetric_block_tie,
};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::ocp::ThetaLayout;
use rnmpc_sens::SensitivityOptions;
use wmr_sim::closed_loop::StepRecord;
use wmr_sim::laps::{LapRecorder, LapSummary};

use crate::AppError;
use crate::checkpoint::{
    CHECKPOINT_FORMAT, CheckpointConfig, LapsCheckpoint, LearnerCheckpoint, LearningCheckpoint,
    WorkspaceCheckpoint, scenario_hash,
};
use crate::closed_loop::FallbackPlan;
use crate::features::{DEFAULT_HARMONICS, RobotFeatures};
use crate::mpc::{Evaluation, MpcController, Start, scenario_settings};

/// The robust NMPC as a parameterised Q-function (state `(px, py, psi, k)`).
#[derive(Debug)]
pub struct RobotQ {
    controller: MpcController,
    lower: [f64; 2],
    upper: [f64; 2],
    discount: f64,
    /// `V` and `Q` solves that failed even after a cold retry.
    pub failed_solves: usize,
}

impl RobotQ {
    /// The robust NMPC of the scenario, at the scenario's `theta`.
    ///
    /// # Errors
    /// [`AppError`] if the scenario does not fit the OCP.
    pub fn new(scenario: &Scenario) -> Result<Self, AppError> {
        let controller =
            MpcController::new(scenario, Scheme::Robust, &scenario_settings(scenario))?;
        Ok(Self {
            controller,
            lower: scenario.input_bounds.lower,
            upper: scenario.input_bounds.upper,
            discount: scenario.cost.discount,
            failed_solves: 0,
        })
    }

    /// The controller (for its counters and OCP).
    pub fn controller(&self) -> &MpcController {
        &self.controller
    }

    fn split(state: &[f64]) -> ([f64; 3], usize) {
        (
            [state[0], state[1], state[2]],
            state[3].max(0.0).round() as usize,
        )
    }

    fn failure(e: &Evaluation, what: &str) -> EvaluationFailure {
        match &e.sensitivity_error {
            Some(s) if e.status.is_success() => {
                EvaluationFailure::new(format!("{what}: sensitivities: {s}"))
            }
            _ => EvaluationFailure::new(format!("{what}: {:?}", e.status)),
        }
    }
}

impl QApproximator for RobotQ {
    fn num_parameters(&self) -> usize {
        self.controller.theta().len()
    }

    fn state_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn parameters(&self) -> &[f64] {
        self.controller.theta()
    }

    fn set_parameters(&mut self, theta: &[f64]) -> Result<(), ParameterError> {
        self.controller
            .set_theta(theta)
            .map_err(|e| ParameterError::Rejected(e.to_string()))?;
        Ok(())
    }

    fn discount(&self) -> f64 {
        self.discount
    }

    fn action_lower_bounds(&self) -> &[f64] {
        &self.lower
    }

    fn action_upper_bounds(&self) -> &[f64] {
        &self.upper
    }

    fn supports_hessian(&self, _kind: HessianKind) -> bool {
        true
    }

    fn evaluate_v(&mut self, state: &[f64]) -> Result<ValueEvaluation, EvaluationFailure> {
        let (s, k) = Self::split(state);
        let e = self
            .controller
            .evaluate_v_with_retries(&s, k, Some(SensitivityOptions::GRADIENT))
            .map_err(|e| EvaluationFailure::new(e.to_string()))?;
        match e.sensitivities {
            Some(sens) if e.status.is_success() => Ok(ValueEvaluation {
                value: e.value,
                action: e.u0.to_vec(),
                gradient: sens.gradient,
            }),
            _ => {
                self.failed_solves += 1;
                Err(Self::failure(&e, "V"))
            }
        }
    }

    fn evaluate_q(
        &mut self,
        state: &[f64],
        action: &[f64],
        kind: HessianKind,
    ) -> Result<QEvaluation, EvaluationFailure> {
        let (s, k) = Self::split(state);
        let a = [action[0], action[1]];
        let opts = Some(match kind {
            HessianKind::Exact => SensitivityOptions::HESSIAN,
            HessianKind::Approximate => SensitivityOptions {
                paper_hessian: true,
                ..SensitivityOptions::GRADIENT
            },
        });
        let mut e = self
            .controller
            .evaluate_q(&s, k, &a, Start::Warm, opts)
            .map_err(|e| EvaluationFailure::new(e.to_string()))?;
        if !e.status.is_success() {
            e = self
                .controller
                .evaluate_q(&s, k, &a, Start::WarmPrimal, opts)
                .map_err(|e| EvaluationFailure::new(e.to_string()))?;
        }
        if !e.status.is_success() {
            // A fresh V solve at (s, k) by the one-off ladder, then Q warm from it (and
            // cold if that fails too).
            e = self
                .controller
                .evaluate_one_off(&s, k, Some(&a), opts)
                .map_err(|e| EvaluationFailure::new(e.to_string()))?;
        }
        match e.sensitivities {
            Some(sens) if e.status.is_success() => Ok(QEvaluation {
                value: e.value,
                gradient: sens.gradient,
                hessian: match kind {
                    HessianKind::Exact => sens.exact_hessian,
                    HessianKind::Approximate => sens.paper_hessian,
                },
            }),
            _ => {
                self.failed_solves += 1;
                Err(Self::failure(&e, "Q"))
            }
        }
    }
}

/// Options of a learning run.
#[derive(Debug, Clone)]
pub struct LearnOptions {
    /// Scenario file.
    pub scenario: Option<PathBuf>,
    /// The learner (default: the scenario's `learning.method`).
    pub method: Option<LearningMethod>,
    /// Transitions (default: the scenario's).
    pub transitions: Option<usize>,
    /// Hessian override.
    pub hessian: Option<HessianKind>,
    /// Seed override (plant stream 0, exploration stream 1).
    pub seed: Option<u64>,
    /// Step size override.
    pub step_size: Option<f64>,
    /// Trust-region override.
    pub max_step_norm: Option<f64>,
    /// Learn `M` as a symmetric matrix ([`LearningConfig::symmetric_m`]); with `resume`,
    /// false means the checkpoint's choice.
    pub symmetric_m: bool,
    /// Start a new run from this theta (e.g. a `theta_NNN.ron`) instead of the scenario's.
    pub theta: Option<PathBuf>,
    /// Number of the first update (to continue a checkpoint's numbering when starting
    /// from its theta with `theta`).
    pub first_update: usize,
    /// Continue the run of this checkpoint (`checkpoint_NNN.ron`, with the run's
    /// `learning.csv` beside it); excludes `theta` and `first_update`.
    pub resume: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Progress lines on stderr.
    pub progress: bool,
}

/// The summary of a learning run.
#[derive(Debug, Clone)]
pub struct LearnSummary {
    /// The update reports.
    pub updates: Vec<UpdateReport>,
    /// Lap costs `J`.
    pub lap_costs: Vec<f64>,
    /// Transitions dropped by the learner (failed `V` or `Q`).
    pub dropped: usize,
    /// Steps whose policy solve failed (the plant ran on a fallback action).
    pub policy_failures: usize,
    /// The final theta.
    pub theta: Vec<f64>,
}

/// The step constraints of the robot: `Lambda` (packed at `lambda`) PSD, `sigma >= 0`.
pub fn robot_constraints(layout: &rnmpc_ocp::ocp::ThetaLayout) -> StepConstraints {
    StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(layout.nd, layout.lambda())],
        nonnegative: (1..=layout.horizon).map(|k| layout.sigma(k)).collect(),
    }
}

/// Writes `text` to `path` atomically: into a temporary file beside it, then renamed
/// over it, so that a run killed at any moment leaves the old file or the new one, never
/// a truncated one.
pub(crate) fn write(path: &Path, text: &str) -> Result<(), AppError> {
    let err = |source| AppError::Write {
        path: path.display().to_string(),
        source,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, text).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// What a learning run does, on a scenario already loaded (and overridden).
#[derive(Debug, Clone)]
pub struct LearningConfig {
    /// The Hessian of `Q` the update uses.
    pub hessian: HessianKind,
    /// Transitions (plant steps) to run.
    pub transitions: usize,
    /// The step size `alpha`.
    pub step_size: f64,
    /// The initial theta (canonical order); the scenario's when `None`.
    pub theta: Option<Vec<f64>>,
    /// The trust region of the step (`None`: no limit).
    pub max_step_norm: Option<f64>,
    /// Learn `M` as a symmetric matrix: `M_ab` and `M_ba` are one parameter
    /// ([`rl_lstdq::TiedParameters`]; 72 parameters for the robot instead of 75). Only
    /// the symmetric part of `M` enters the cost `tr(l_xx M Sigma)`, so the three
    /// antisymmetric directions are null directions of `A`. Outputs stay in the
    /// canonical order (with `M` symmetric).
    pub symmetric_m: bool,
    /// Learn with a value baseline ([`rl_lstdq::WithBaseline`] with
    /// [`RobotFeatures`]): `Q_theta + c' chi(s)`, `c` solved exactly at each update, so
    /// that the TD fit places the level of the cost-to-go in `c`, not in `theta`.
    pub value_baseline: ValueBaseline,
}

impl LearningConfig {
    /// The scenario's own learning settings.
    pub fn from_scenario(scenario: &Scenario) -> Self {
        Self {
            hessian: scenario.learning.hessian,
            transitions: scenario.learning.transitions,
            step_size: scenario.learning.step_size,
            theta: None,
            max_step_norm: scenario.learning.max_step_norm,
            symmetric_m: false,
            value_baseline: scenario.learning.value_baseline,
        }
    }
}

/// Everything a learning run produced.
#[derive(Debug, Clone)]
pub struct LearningRun {
    /// Every plant step (state, applied input, disturbance, cost).
    pub steps: Vec<StepRecord>,
    /// Completed laps.
    pub laps: Vec<LapSummary>,
    /// Wall time of each step's evaluations (policy, `Q`, sensitivities) [s].
    pub step_times: Vec<f64>,
    /// Whether each step's policy solve succeeded (otherwise a fallback input ran).
    pub policy_ok: Vec<bool>,
    /// The update reports, in order.
    pub updates: Vec<UpdateReport>,
    /// Transitions dropped by the learner (failed `V` or `Q`).
    pub dropped: usize,
    /// Steps whose policy solve failed (the plant ran on a fallback action).
    pub policy_failures: usize,
    /// Policy (`V`) NLP solves, retries included.
    pub policy_solves: usize,
    /// Policy solves that failed.
    pub policy_failed_solves: usize,
    /// `Q` NLP solves, retries included.
    pub q_solves: usize,
    /// `Q` solves that failed.
    pub q_failed_solves: usize,
    /// The final theta.
    pub theta: Vec<f64>,
}

/// Runs the closed-loop learner on `scenario` (plant stream 0 and exploration stream 1
/// of `scenario.seeds.base`). `on_update` sees every update report as it happens (the
/// CLI checkpoints there); `progress(k)` is called after each step `k`.
///
/// # Errors
/// [`AppError`] for a bad scenario or theta, or an error returned by `on_update`; failed
/// solves are not errors (they are dropped and counted).
pub fn run_learning(
    scenario: &Scenario,
    config: &LearningConfig,
    on_update: &mut dyn FnMut(&UpdateReport) -> Result<(), AppError>,
    progress: &mut dyn FnMut(usize),
) -> Result<LearningRun, AppError> {
    run_learning_resumable(
        scenario,
        config,
        None,
        &mut |report, _| on_update(report),
        progress,
    )
}

/// The state of a run, for [`LearningCheckpoint`].
struct Loop<'a> {
    learner: &'a Learner<RobotLearnerQ>,
    laps: &'a LapRecorder,
    plan: &'a FallbackPlan,
    plant: &'a wmr_sim::plant::Plant,
    x: [f64; 3],
    step: usize,
    policy_failures: usize,
}

fn checkpoint_of(
    scenario: &Scenario,
    config: &LearningConfig,
    first_update: usize,
    l: &Loop<'_>,
) -> Result<LearningCheckpoint, AppError> {
    let controller = robot(l.learner.approximator()).controller();
    Ok(LearningCheckpoint {
        format: CHECKPOINT_FORMAT,
        scenario_hash: scenario_hash(scenario),
        config: CheckpointConfig::of(scenario, config),
        first_update,
        step: l.step,
        plant_state: l.x,
        plant_word_pos: crate::checkpoint::plant_word_pos(l.plant.noise_word_pos())?,
        learner: LearnerCheckpoint::from_state(&l.learner.state())?,
        laps: LapsCheckpoint {
            lap_steps: l.laps.lap_steps(),
            steps_in_current_lap: l.laps.steps_in_current_lap(),
            current: *l.laps.current_lap(),
            finished: l.laps.laps().to_vec(),
        },
        fallback_plan: l.plan.inputs(),
        policy_failures: l.policy_failures,
        failed_solves: robot(l.learner.approximator()).failed_solves,
        policy: WorkspaceCheckpoint::from_memory(&controller.warm_memory(false)),
        action_value: WorkspaceCheckpoint::from_memory(&controller.warm_memory(true)),
    })
}

/// [`run_learning`], optionally continuing the run a checkpoint was taken of, and with
/// the checkpoint of each update handed to `on_update`.
///
/// With `resume`, the run starts at the checkpoint's step with its plant state, stream
/// positions, learner, laps, fallback plan and warm starts, and is the continuation of
/// the run the checkpoint was taken of: the same steps, updates and `theta` as if it had
/// not been interrupted (`tests/resume.rs`; `docs/learning.md`, "Checkpoints and
/// resume"). The returned run then holds the steps and updates from the checkpoint on,
/// all the laps, and totals (drops, failures, solve counts) over the whole run.
/// `config.theta` is ignored then (the checkpoint's `theta` continues).
///
/// Each update's checkpoint is built after the update (its `first_update` is the
/// resumed checkpoint's, 0 for a fresh run).
///
/// # Errors
/// As [`run_learning`]; [`AppError::Resume`] naming the field when `resume` does not
/// belong to a run of `config` on `scenario`.
pub fn run_learning_resumable(
    scenario: &Scenario,
    config: &LearningConfig,
    resume: Option<&LearningCheckpoint>,
    on_update: &mut dyn FnMut(&UpdateReport, &LearningCheckpoint) -> Result<(), AppError>,
    progress: &mut dyn FnMut(usize),
) -> Result<LearningRun, AppError> {
    if let Some(c) = resume {
        c.check_compatible(scenario, config)?;
    }
    let mut approx = RobotQ::new(scenario)?;
    if let (Some(theta), None) = (&config.theta, resume) {
        approx
            .set_parameters(theta)
            .map_err(|e| AppError::Argument {
                argument: "initial theta".into(),
                reason: e.to_string(),
            })?;
    }
    let layout = approx.controller().ocp().layout().theta;
    let tie = if config.symmetric_m {
        symmetric_block_tie(layout.len(), layout.m(), layout.nx)
    } else {
        (0..layout.len()).collect()
    };
    let approx = TiedParameters::new(approx, tie).map_err(|e| AppError::Argument {
        argument: "initial theta".into(),
        reason: e.to_string(),
    })?;
    let features = BaselineFeatures(match config.value_baseline {
        ValueBaseline::None => None,
        ValueBaseline::Offset => Some(RobotFeatures::offset(scenario)),
        ValueBaseline::Features => Some(RobotFeatures::new(scenario, DEFAULT_HARMONICS)),
    });
    let approx = WithBaseline::new(approx, features);
    let constraints = approx
        .inner()
        .reduce_constraints(&robot_constraints(&layout))
        .map_err(|e| AppError::Argument {
            argument: "learning settings".into(),
            reason: e.to_string(),
        })?;
    let settings = LearnerSettings {
        step_size: config.step_size,
        hessian: config.hessian,
        constraints,
        exploration_std: scenario.learning.exploration_std.to_vec(),
        seed: scenario.seeds.base,
        batch_size: scenario.learning.batch_size,
        max_step_norm: config.max_step_norm,
        exact_parameters: approx.baseline_indices().collect(),
        ..LearnerSettings::default()
    };
    let mut learner = Learner::new(approx, settings).map_err(|e| AppError::Argument {
        argument: "learning settings".into(),
        reason: e.to_string(),
    })?;
    let steps = config.transitions;
    let reference = scenario.figure_eight();
    let baseline = scenario.baseline_cost();
    let mut plant = scenario.plant();
    let mut laps = LapRecorder::new(scenario.reference.lap_steps);
    let mut x = scenario.initial_state;
    let mut plan = FallbackPlan::default();
    let mut first_step = 0;
    let mut first_update = 0;
    let mut policy_failures = 0;
    if let Some(c) = resume {
        restore(
            c,
            scenario.horizon,
            &mut learner,
            &mut plant,
            &mut laps,
            &mut plan,
        )?;
        x = c.plant_state;
        first_step = c.step;
        first_update = c.first_update;
        policy_failures = c.policy_failures;
    }
    let remaining = steps - first_step;
    let mut run = LearningRun {
        steps: Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(remaining)),
        laps: Vec::new(),
        step_times: Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(remaining)),
        policy_ok: Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(remaining)),
        updates: Vec::new(),
        dropped: 0,
        policy_failures,
        policy_solves: 0,
        policy_failed_solves: 0,
        q_solves: 0,
        q_failed_solves: 0,
        theta: Vec::new(),
    };
    let learner_error = |e: rl_lstdq::LstdqError| AppError::Argument {
        argument: "learner".into(),
        reason: e.to_string(),
    };
    for k in first_step..steps {
        let clock = Instant::now();
        let s = [x[0], x[1], x[2], k as f64];
        let mut a = [0.0; 2];
        let acted = learner.act(&s, &mut a).map_err(learner_error)?;
        let ok = acted.is_ok();
        if ok {
            plan.keep(robot(learner.approximator()).controller());
        } else {
            run.policy_failures += 1;
            a = plan.next(scenario, reference.input(k)).0;
        }
        let cost = baseline.eval(&x, &a, &reference.state(k), &reference.input(k));
        let h = baseline.constraint_values(&x);
        laps.record(cost, &h);
        let (next, disturbance) = plant.step(&x, &a);
        if ok {
            let sn = [next[0], next[1], next[2], (k + 1) as f64];
            learner
                .record(&Transition {
                    state: &s,
                    action: &a,
                    cost,
                    next_state: &sn,
                })
                .map_err(learner_error)?;
        }
        run.steps.push(StepRecord {
            step: k,
            state: x,
            input: a,
            disturbance,
            cost,
            worst_constraint: h.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        });
        run.policy_ok.push(ok);
        x = next;
        if learner.batch_is_full() {
            let report = learner.update().map_err(learner_error)?;
            let report = canonical_report(learner.approximator(), report)?;
            let checkpoint = checkpoint_of(
                scenario,
                config,
                first_update,
                &Loop {
                    learner: &learner,
                    laps: &laps,
                    plan: &plan,
                    plant: &plant,
                    x,
                    step: k + 1,
                    policy_failures: run.policy_failures,
                },
            )?;
            on_update(&report, &checkpoint)?;
            run.updates.push(report);
        }
        run.step_times.push(clock.elapsed().as_secs_f64());
        progress(k);
    }
    run.laps = laps.laps().to_vec();
    run.dropped = learner.dropped_total();
    let controller = robot(learner.approximator()).controller();
    run.policy_solves = controller.policy_counts().total();
    run.policy_failed_solves = controller.policy_counts().failed;
    run.q_solves = controller.q_counts().total();
    run.q_failed_solves = controller.q_counts().failed;
    run.theta = robot(learner.approximator()).parameters().to_vec();
    Ok(run)
}

/// The learner's approximator: the robot's `Q` seen through the parameter ties of
/// [`LearningConfig::symmetric_m`] (no tie otherwise), with the value baseline of
/// [`LearningConfig::value_baseline`] (none otherwise).
pub type RobotLearnerQ = WithBaseline<TiedParameters<RobotQ>, BaselineFeatures>;

/// The robot's `Q` inside the learner's approximator.
fn robot(q: &RobotLearnerQ) -> &RobotQ {
    q.inner().inner()
}

/// The value baseline's features: [`RobotFeatures`], or none.
#[derive(Debug, Clone)]
pub struct BaselineFeatures(Option<RobotFeatures>);

impl StateFeatures for BaselineFeatures {
    fn num_features(&self) -> usize {
        self.0.as_ref().map_or(0, StateFeatures::num_features)
    }

    fn features(&self, state: &[f64], out: &mut [f64]) {
        if let Some(f) = &self.0 {
            f.features(state, out);
        }
    }
}

/// An update report with its parameter vectors and steps in the canonical order
/// (`theta = T phi`, `d_theta = T d_phi`; the identity without ties).
fn canonical_report(q: &RobotLearnerQ, mut r: UpdateReport) -> Result<UpdateReport, AppError> {
    let expand = |v: &[f64]| {
        q.inner()
            .expand(q.split(v))
            .map_err(|e| AppError::Argument {
                argument: "learner".into(),
                reason: e.to_string(),
            })
    };
    r.theta_before = expand(&r.theta_before)?;
    r.theta_after = expand(&r.theta_after)?;
    r.newton_step = expand(&r.newton_step)?;
    r.projection.step_before = expand(&r.projection.step_before)?;
    r.projection.step_after = expand(&r.projection.step_after)?;
    Ok(r)
}

/// Puts the checkpoint's state into a freshly built run.
fn restore(
    c: &LearningCheckpoint,
    horizon: usize,
    learner: &mut Learner<RobotLearnerQ>,
    plant: &mut wmr_sim::plant::Plant,
    laps: &mut LapRecorder,
    plan: &mut FallbackPlan,
) -> Result<(), AppError> {
    let resume = |field: &str, reason: String| AppError::Resume {
        field: field.into(),
        reason,
    };
    let p = learner.approximator().num_parameters();
    // The one check of a theta (as for a scenario's or a theta file's), on the
    // checkpoint's parameters in the canonical order, before they reach the learner.
    if c.learner.theta.len() == p {
        let q = learner.approximator();
        let theta = q
            .inner()
            .expand(q.split(&c.learner.theta))
            .map_err(|e| resume("learner.theta", e.to_string()))?;
        ThetaSpec::from_canonical(horizon, &theta)
            .and_then(|t| t.validate(horizon))
            .map_err(|e| resume("learner.theta", e.to_string()))?;
    }
    learner
        .restore_state(&c.learner.to_state(p))
        .map_err(|e| resume("learner", e.to_string()))?;
    let q = learner.approximator_mut().inner_mut().inner_mut();
    q.failed_solves = c.failed_solves;
    q.controller
        .restore_warm_memory(false, &c.policy.to_memory())
        .map_err(|e| resume("policy", e))?;
    q.controller
        .restore_warm_memory(true, &c.action_value.to_memory())
        .map_err(|e| resume("action_value", e))?;
    plant.set_noise_word_pos(u128::from(c.plant_word_pos));
    *laps = LapRecorder::resume(
        c.laps.lap_steps,
        c.laps.finished.clone(),
        c.laps.current,
        c.laps.steps_in_current_lap,
    )
    .ok_or_else(|| {
        resume(
            "laps",
            "the finished laps, the lap in progress and its step count do not fit together".into(),
        )
    })?;
    *plan = FallbackPlan::from_inputs(&c.fallback_plan);
    if c.plant_state.iter().any(|v| !v.is_finite()) {
        return Err(resume("plant_state", "not finite".into()));
    }
    Ok(())
}

/// The header of `learning.csv` (one row per update; theta in the canonical order).
pub fn learning_csv_header(layout: &ThetaLayout) -> String {
    let mut csv = String::from(
        "update,transitions,dropped,mean_td,rms_td,sigma_min,sigma_max,condition,rank,\
         step_norm,trust_region_scale,projected_norm,projection",
    );
    for i in 0..layout.len() {
        let _ = write!(csv, ",{}", layout.name(i));
    }
    csv.push('\n');
    csv
}

/// One row of `learning.csv`, numbered `number`.
pub fn learning_csv_row(number: usize, report: &UpdateReport) -> String {
    let c = &report.conditioning;
    let mut row = format!(
        "{number},{},{},{},{},{},{},{},{},{},{},{},{}",
        report.transitions_used,
        report.dropped,
        report.mean_td_error,
        report.rms_td_error,
        c.sigma_min,
        c.sigma_max,
        c.condition_number,
        c.numerical_rank,
        norm(&report.newton_step),
        report.trust_region_scale,
        norm(&report.projection.step_after),
        projection_name(&report.projection.outcome),
    );
    for v in &report.theta_after {
        let _ = write!(row, ",{v}");
    }
    row.push('\n');
    row
}

/// A one-word name of a projection's outcome.
pub fn projection_name(outcome: &ProjectionOutcome) -> &'static str {
    match outcome {
        ProjectionOutcome::AlreadyFeasible => "feasible",
        ProjectionOutcome::Projected => "projected",
        ProjectionOutcome::FallbackScaled { .. } => "fallback-scaled",
        ProjectionOutcome::FallbackNoStep => "fallback-none",
    }
}

/// `theta` (canonical order) as the structured RON the learner writes.
///
/// # Errors
/// [`AppError`] when `theta` does not have the horizon's length.
pub fn theta_ron(horizon: usize, theta: &[f64]) -> Result<String, AppError> {
    let spec = ThetaSpec::from_canonical(horizon, theta)?;
    ron::ser::to_string_pretty(&spec, ron::ser::PrettyConfig::default()).map_err(|e| {
        AppError::Argument {
            argument: "theta".into(),
            reason: e.to_string(),
        }
    })
}

/// The rows of `learning.csv` in the folder of a checkpoint: those of updates
/// `first..first + updates` (header included), checked against `header` and the update
/// count, and the complete rows after them in order (of newer checkpoints of the same
/// run, which a resume into the same folder keeps until it rewrites them).
fn checkpoint_rows(
    checkpoint: &Path,
    header: &str,
    first: usize,
    updates: usize,
) -> Result<(String, Vec<(usize, String)>), AppError> {
    let dir = checkpoint.parent().unwrap_or(Path::new("."));
    let path = dir.join("learning.csv");
    let bad = |reason: String| AppError::Checkpoint {
        path: path.display().to_string(),
        reason,
    };
    let text = std::fs::read_to_string(&path).map_err(|source| AppError::Read {
        path: format!(
            "{} (the rows of the updates before the checkpoint)",
            path.display()
        ),
        source,
    })?;
    let mut lines = text.split_inclusive('\n');
    if lines.next() != Some(header) {
        return Err(bad("its header is not this scenario's".into()));
    }
    let end = first + updates;
    let mut csv = String::from(header);
    let mut later = Vec::new();
    let mut expected = first;
    for line in lines {
        let number: Option<usize> = line.split(',').next().and_then(|n| n.parse().ok());
        match number {
            Some(n) if n < end => {
                if n != expected || !line.ends_with('\n') {
                    return Err(bad(format!("row {n} is out of order or incomplete")));
                }
                csv.push_str(line);
                expected += 1;
            }
            // A later row out of order or cut short ends what is kept.
            Some(n) if n == expected && line.ends_with('\n') => {
                later.push((n, line.to_string()));
                expected += 1;
            }
            Some(_) => break,
            None => return Err(bad(format!("a row does not start with a number: {line:?}"))),
        }
    }
    if expected < end {
        return Err(bad(format!(
            "it has rows {first}..{expected}, the checkpoint follows update {}",
            end - 1
        )));
    }
    Ok((csv, later))
}

/// Checks that a checkpoint named `checkpoint_NNN.ron` holds update `NNN` (a file
/// renamed to something else is taken as it is).
fn check_file_number(path: &Path, c: &LearningCheckpoint) -> Result<(), AppError> {
    let number = path
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.strip_prefix("checkpoint_"))
        .and_then(|n| n.parse::<usize>().ok());
    let holds = c
        .first_update
        .checked_add(c.learner.updates)
        .and_then(|n| n.checked_sub(1));
    match number {
        Some(n) if Some(n) != holds => Err(AppError::Resume {
            field: "learner.updates".into(),
            reason: format!(
                "the file is named for update {n}, but holds first_update {} and {} updates",
                c.first_update, c.learner.updates
            ),
        }),
        _ => Ok(()),
    }
}

/// Checks that every update's number, `first + index` for `updates` updates, fits: the
/// file names and `learning.csv` rows must not wrap to an earlier update's.
///
/// # Errors
/// [`AppError::Argument`] naming `--first-update`.
pub(crate) fn check_first_update(first: usize, updates: usize) -> Result<(), AppError> {
    match first.checked_add(updates) {
        Some(_) => Ok(()),
        None => Err(AppError::Argument {
            argument: "--first-update".into(),
            reason: format!("{first} leaves no room for the run's {updates} updates"),
        }),
    }
}

/// Whether `a` and `b` name the same existing folder.
fn same_folder(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Runs the closed-loop learner and writes its outputs under `options.out`: after each
/// update `theta_NNN.ron`, `checkpoint_NNN.ron` and `learning.csv`, and `laps.csv` at
/// the end. With `options.resume` it continues the run of a checkpoint (settings not
/// given default to the checkpoint's; given ones must match it).
///
/// # Errors
/// [`AppError`] for a bad scenario, theta file, checkpoint or output folder; failed
/// solves are not errors (they are dropped and counted).
pub fn learn(options: &LearnOptions) -> Result<LearnSummary, AppError> {
    let method = match options.method {
        Some(m) => m,
        None => {
            crate::load_scenario(options.scenario.as_deref())?
                .learning
                .method
        }
    };
    if method == LearningMethod::Dpg {
        return crate::policy_gradient::learn_dpg(options);
    }
    let resume = match &options.resume {
        Some(path) => {
            if options.theta.is_some() {
                return Err(AppError::Argument {
                    argument: "--resume".into(),
                    reason: "cannot be combined with --theta: the checkpoint's theta \
                             continues (use --theta to start a new run from a theta)"
                        .into(),
                });
            }
            if options.first_update != 0 {
                return Err(AppError::Argument {
                    argument: "--resume".into(),
                    reason: "cannot be combined with --first-update: the checkpoint \
                             continues its own numbering"
                        .into(),
                });
            }
            Some(LearningCheckpoint::read(path)?)
        }
        None => None,
    };
    let of_checkpoint = resume.as_ref().map(|c| &c.config);
    let mut scenario = crate::load_scenario(options.scenario.as_deref())?;
    if let Some(seed) = options.seed.or(of_checkpoint.map(|c| c.seed)) {
        scenario.seeds.base = seed;
    }
    let mut config = LearningConfig::from_scenario(&scenario);
    if let Some(h) = options.hessian.or(of_checkpoint.map(|c| c.hessian)) {
        config.hessian = h;
    }
    if let Some(t) = options.transitions.or(of_checkpoint.map(|c| c.transitions)) {
        config.transitions = t;
    }
    if let Some(a) = options.step_size.or(of_checkpoint.map(|c| c.step_size)) {
        config.step_size = a;
    }
    config.symmetric_m = options.symmetric_m || of_checkpoint.is_some_and(|c| c.symmetric_m);
    match (options.max_step_norm, of_checkpoint) {
        (Some(r), _) => config.max_step_norm = Some(r),
        (None, Some(c)) => config.max_step_norm = c.max_step_norm,
        (None, None) => {}
    }
    if let Some(path) = &options.theta {
        let theta = crate::solve::read_theta(path, scenario.horizon)?;
        config.theta = Some(theta);
    }
    if let Some(c) = &resume {
        c.check_compatible(&scenario, &config)?;
    }
    crate::closed_loop_cli::check_steps("--transitions", config.transitions)?;
    if config.transitions < scenario.learning.batch_size {
        return Err(AppError::Argument {
            argument: "--transitions".into(),
            reason: format!(
                "{} transitions make no update (a batch is {})",
                config.transitions, scenario.learning.batch_size
            ),
        });
    }
    check_first_update(
        options.first_update,
        config.transitions / scenario.learning.batch_size,
    )?;
    std::fs::create_dir_all(&options.out).map_err(|source| AppError::Write {
        path: options.out.display().to_string(),
        source,
    })?;
    let layout = crate::mpc::build_ocp(&scenario, Scheme::Robust)?
        .layout()
        .theta;
    let header = learning_csv_header(&layout);
    // `csv` holds the rows up to the last update; `later` the rows of newer checkpoints
    // of the resumed run in its own folder: they stay in `learning.csv` until the resumed
    // run rewrites them (with the same values), so that a resume that stops early never
    // leaves a newer checkpoint without its rows.
    let (first_update, mut csv, later) = match (&resume, &options.resume) {
        (Some(c), Some(path)) => {
            check_file_number(path, c)?;
            let (csv, later) = checkpoint_rows(path, &header, c.first_update, c.learner.updates)?;
            let dir = path.parent().unwrap_or(Path::new("."));
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            if same_folder(dir, &options.out) {
                (c.first_update, csv, later)
            } else {
                // A new folder gets the earlier rows, also when no update follows.
                write(&options.out.join("learning.csv"), &csv)?;
                (c.first_update, csv, Vec::new())
            }
        }
        _ => (options.first_update, header, Vec::new()),
    };
    let horizon = scenario.horizon;
    let mut on_update =
        |report: &UpdateReport, checkpoint: &LearningCheckpoint| -> Result<(), AppError> {
            let number = first_update + report.update_index;
            write(
                &options.out.join(format!("theta_{number:03}.ron")),
                &theta_ron(horizon, &report.theta_after)?,
            )?;
            // The rows before the checkpoint: a checkpoint never exists without the
            // learning.csv rows its resume needs.
            csv.push_str(&learning_csv_row(number, report));
            let mut file = csv.clone();
            for (_, row) in later.iter().filter(|(n, _)| *n > number) {
                file.push_str(row);
            }
            write(&options.out.join("learning.csv"), &file)?;
            let mut checkpoint = checkpoint.clone();
            checkpoint.first_update = first_update;
            checkpoint.write(&options.out.join(format!("checkpoint_{number:03}.ron")))?;
            if options.progress {
                let c = &report.conditioning;
                // A closed stderr (`2>&1 | head`) must not stop the run.
                let _ = writeln!(
                    std::io::stderr(),
                    "[learn] update {number}: {} transitions ({} dropped), mean TD {:.4e}, \
                 cond {:.2e} (rank {}), |F| {:.3e} -> {:.3e}",
                    report.transitions_used,
                    report.dropped,
                    report.mean_td_error,
                    c.condition_number,
                    c.numerical_rank,
                    norm(&report.projection.step_before),
                    norm(&report.projection.step_after),
                );
                let _ = std::io::stderr().flush();
            }
            Ok(())
        };
    if resume.is_some() && options.progress {
        let _ = writeln!(
            std::io::stderr(),
            "[learn] resuming at step {} after update {}",
            resume.as_ref().map_or(0, |c| c.step),
            first_update + resume.as_ref().map_or(0, |c| c.learner.updates) - 1
        );
    }
    let run = run_learning_resumable(
        &scenario,
        &config,
        resume.as_ref(),
        &mut on_update,
        &mut |_| {},
    )?;
    write(&options.out.join("laps.csv"), &laps_csv(&run.laps))?;
    Ok(LearnSummary {
        lap_costs: run.laps.iter().map(|l| l.cost).collect(),
        updates: run.updates,
        dropped: run.dropped,
        policy_failures: run.policy_failures,
        theta: run.theta,
    })
}

/// `lap,cost,violation_steps,max_violation,min_clearance` rows.
pub fn laps_csv(laps: &[LapSummary]) -> String {
    let mut s = String::from("lap,cost,violation_steps,max_violation,min_clearance\n");
    for l in laps {
        let _ = writeln!(
            s,
            "{},{},{},{},{}",
            l.lap, l.cost, l.violation_steps, l.max_violation, l.min_clearance
        );
    }
    s
}
