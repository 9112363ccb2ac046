//! The study's configuration: every number of the reproduction, in one RON file.
//!
//! `scenarios/wmr_paper.ron` holds the defaults of the project's spec (plant, reference,
//! obstacles, costs, robust-MPC options, the initial `theta`, learning settings, seeds,
//! the held-out evaluation). This module holds the file's top-level [`Scenario`] and the
//! sections that are the MPC's, the learners' and the evaluation's ([`RobustSpec`],
//! [`ThetaSpec`], [`LearningSpec`], [`DpgSpec`], [`EvaluationSpec`]); the plant-side
//! sections are `wmr_sim::scenario`'s. A choice of the file is stored as the type of the
//! crate that acts on it: the margin as [`rnmpc_ocp::ocp::Margin`], the feedback as
//! [`rnmpc_ocp::ocp::FeedbackGain`], the learner's Hessian as [`rl_lstdq::HessianKind`]
//! (spelt `Exact` / `Paper` in the file).
//!
//! [`Scenario::from_ron_str`] parses (reporting line and column of a malformed file) and
//! [`Scenario::validate`] rejects inconsistent values with the name of the field.
//!
//! `theta` is stored structured ([`ThetaSpec`]); [`ThetaSpec::to_canonical`] flattens it
//! in the canonical order of [`rnmpc_ocp::ocp::ThetaLayout`]
//! `[M (3x3 row-major) | dbar_0..dbar_{N-1} | Lambda upper triangle | sigma_1..sigma_N]`.

use std::path::Path;

use rl_lstdq::HessianKind;
use rnmpc_model::linalg::symmetric_eigenvalues;
use rnmpc_model::obstacles::EllipticObstacles;
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_ocp::nlp::LinearSolverKind;
use rnmpc_ocp::ocp::{FeedbackGain, Margin, ThetaLayout};
use serde::{Deserialize, Serialize};
use wmr_sim::closed_loop::Track;
use wmr_sim::cost::BaselineCost;
use wmr_sim::noise::NoiseLevels;
use wmr_sim::plant::Plant;
use wmr_sim::reference::FigureEight;
pub use wmr_sim::scenario::{
    CostSpec, InputBounds, MAX_MAGNITUDE, MAX_WEIGHT, MIN_LAP_STEPS, MIN_OBSTACLE_RADIUS,
    NoiseSpec, ObstacleSpec, ReferenceSpec, SAMPLING_TIME_RANGE, Seeds,
};
use wmr_sim::scenario::{InvalidField, at_most, length, non_negative, positive};

/// What can go wrong loading a scenario.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario file `{path}`: {source}")]
    Io {
        /// The path.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The text is not a valid scenario (syntax, unknown or missing field, wrong type).
    #[error("{origin}:{line}:{column}: {message}")]
    Parse {
        /// File name or `<string>`.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// RON's description (names the field where one is involved).
        message: String,
    },
    /// A value is out of its domain.
    #[error("invalid scenario: `{field}` {reason}")]
    Invalid {
        /// Dotted path of the field, e.g. `obstacles[1].radii[0]`.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

impl From<InvalidField> for ScenarioError {
    fn from(e: InvalidField) -> Self {
        ScenarioError::Invalid {
            field: e.field,
            reason: e.reason,
        }
    }
}

/// Options of the approximate robust NMPC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustSpec {
    /// Margin function (`Paper`: `m(sigma) = sqrt(2 sigma)`; `Radius`: `m(sigma) = sigma`).
    pub margin: Margin,
    /// `eps` of the smoothed root `sqrt(b' Sigma b + eps)`, positive.
    pub sqrt_eps: f64,
    /// Feedback gain of the covariance propagation, spelt `Lqr` (the time-varying LQR on
    /// the scenario's tracking weights, `cost.state_weights`, `cost.input_weights` and
    /// `cost.terminal_weights`, which [`Scenario::from_ron_str`] fills in),
    /// `Constant((..6))` (one `2 x 3` gain, row-major) or `Zero` in the file.
    #[serde(with = "feedback_spelling")]
    pub feedback: FeedbackGain,
}

/// The file's spelling of [`RobustSpec::feedback`]: `Lqr`, `Constant((..6))`, `Zero`.
mod feedback_spelling {
    use rnmpc_ocp::ocp::FeedbackGain;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(rename = "Feedback")]
    enum Spelling {
        Lqr,
        Constant([f64; 6]),
        Zero,
    }

    pub(super) fn serialize<S: Serializer>(
        gain: &FeedbackGain,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        match gain {
            FeedbackGain::Lqr { .. } => Spelling::Lqr,
            FeedbackGain::Constant(k) => {
                Spelling::Constant(k.as_slice().try_into().map_err(|_| {
                    serde::ser::Error::custom(format!(
                        "a constant feedback gain has 6 entries, not {}",
                        k.len()
                    ))
                })?)
            }
            FeedbackGain::Zero => Spelling::Zero,
        }
        .serialize(serializer)
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<FeedbackGain, D::Error> {
        Ok(match Spelling::deserialize(deserializer)? {
            // The weights are the scenario's cost weights, filled in after the parse.
            Spelling::Lqr => FeedbackGain::Lqr {
                state_weights: Vec::new(),
                input_weights: Vec::new(),
                terminal_weights: Vec::new(),
            },
            Spelling::Constant(k) => FeedbackGain::Constant(k.to_vec()),
            Spelling::Zero => FeedbackGain::Zero,
        })
    }
}

/// The scenario file's name of a learner's Hessian: `Exact`, or `Paper` for
/// [`HessianKind::Approximate`].
pub fn hessian_name(kind: HessianKind) -> &'static str {
    match kind {
        HessianKind::Exact => "Exact",
        HessianKind::Approximate => "Paper",
    }
}

/// The file's spelling of a learner's Hessian ([`rl_lstdq::HessianKind`]): `Exact`, or
/// `Paper` for [`HessianKind::Approximate`] (the paper's `d2 L / d theta2` at the
/// primal-dual solution).
pub(crate) mod hessian_spelling {
    use rl_lstdq::HessianKind;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(rename = "HessianChoice")]
    enum Spelling {
        Exact,
        Paper,
    }

    pub(crate) fn serialize<S: Serializer>(
        kind: &HessianKind,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        match kind {
            HessianKind::Exact => Spelling::Exact,
            HessianKind::Approximate => Spelling::Paper,
        }
        .serialize(serializer)
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
        deserializer: D,
    ) -> Result<HessianKind, D::Error> {
        Ok(match Spelling::deserialize(deserializer)? {
            Spelling::Exact => HessianKind::Exact,
            Spelling::Paper => HessianKind::Approximate,
        })
    }
}

/// How learned parameters are judged: frozen, without exploration, on plant seeds that
/// no learning run uses, against the unlearned robust NMPC on the same disturbances
/// (`docs/evaluation.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluationSpec {
    /// The first evaluation seed: the seeds are `first_seed, first_seed + 1, ...`.
    pub first_seed: u64,
    /// The number of evaluation seeds `K` (at least 2, for an interval).
    pub seeds: usize,
    /// Laps of every evaluation closed loop (default: the scenario's `laps`).
    #[serde(default)]
    pub laps: Option<usize>,
    /// The yardstick: the robust NMPC with every `sigma_k` set to each of these values.
    pub sweep_sigma: Vec<f64>,
    /// The yardstick: the robust NMPC with `Lambda` scaled by each of these factors.
    pub sweep_lambda_scale: Vec<f64>,
}

impl Default for EvaluationSpec {
    /// Seeds 1 to 5; uniform `sigma` in `{0.5, 1, 1.5, 2, 3.5}`; `Lambda` scaled by
    /// `{0.25, 0.5, 2}`.
    fn default() -> Self {
        Self {
            first_seed: 1,
            seeds: 5,
            laps: None,
            sweep_sigma: vec![0.5, 1.0, 1.5, 2.0, 3.5],
            sweep_lambda_scale: vec![0.25, 0.5, 2.0],
        }
    }
}

/// States of the robot (`px, py, psi`): `M` is `3 x 3`.
const ROBOT_STATES: usize = 3;

/// Disturbances of the robot's model: `dbar_k` has 3 entries, `Lambda` is `3 x 3`.
const ROBOT_DISTURBANCES: usize = 3;

/// The RL parameters `theta = {M, dbar, Lambda, sigma}` in structured form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThetaSpec {
    /// `M` of `phi = Tr(d2l/dx2 M Sigma)`, 3x3 row-major.
    pub m: [f64; 9],
    /// `dbar_0..dbar_{N-1}`, one disturbance mean per stage.
    pub dbar: Vec<[f64; 3]>,
    /// `Lambda`, upper triangle `(11, 12, 13, 22, 23, 33)`; must be PSD.
    pub lambda: [f64; 6],
    /// `sigma_1..sigma_N`, non-negative.
    pub sigma: Vec<f64>,
}

impl ThetaSpec {
    /// The canonical layout of the robot's theta for horizon `horizon` (3 states,
    /// 3 disturbances).
    pub fn layout(horizon: usize) -> ThetaLayout {
        ThetaLayout {
            nx: ROBOT_STATES,
            nd: ROBOT_DISTURBANCES,
            horizon,
        }
    }

    /// Length of the canonical vector for horizon `n`: `9 + 3 n + 6 + n`
    /// ([`ThetaLayout::len`]).
    pub fn canonical_len(horizon: usize) -> usize {
        Self::layout(horizon).len()
    }

    /// The canonical flat vector: `M`, the `dbar_k`, `Lambda`, the `sigma_k`, one after
    /// the other (the order of [`ThetaLayout`]; of its length when `dbar` and `sigma`
    /// have one entry per stage, which [`ThetaSpec::validate`] checks).
    pub fn to_canonical(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(9 + 3 * self.dbar.len() + 6 + self.sigma.len());
        v.extend_from_slice(&self.m);
        for d in &self.dbar {
            v.extend_from_slice(d);
        }
        v.extend_from_slice(&self.lambda);
        v.extend_from_slice(&self.sigma);
        v
    }

    /// Rebuilds the structured form from a canonical vector for horizon `horizon`.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] if the length is not `canonical_len(horizon)`.
    pub fn from_canonical(horizon: usize, v: &[f64]) -> Result<Self, ScenarioError> {
        if v.len() != Self::canonical_len(horizon) {
            return Err(invalid(
                "theta",
                format!(
                    "has {} entries; horizon {horizon} needs {}",
                    v.len(),
                    Self::canonical_len(horizon)
                ),
            ));
        }
        let layout = Self::layout(horizon);
        let mut m = [0.0; 9];
        m.copy_from_slice(&v[layout.m()..layout.m() + 9]);
        let dbar = (0..horizon)
            .map(|k| {
                let d = &v[layout.dbar(k)..layout.dbar(k) + 3];
                [d[0], d[1], d[2]]
            })
            .collect();
        let mut lambda = [0.0; 6];
        lambda.copy_from_slice(&v[layout.lambda()..layout.lambda() + 6]);
        let sigma = (1..=horizon).map(|k| v[layout.sigma(k)]).collect();
        Ok(Self {
            m,
            dbar,
            lambda,
            sigma,
        })
    }

    /// Checks every entry's domain for horizon `horizon`: finite and at most
    /// [`MAX_MAGNITUDE`] in magnitude, `dbar` and `sigma` of
    /// the horizon's length, `Lambda` positive semidefinite (smallest eigenvalue at least
    /// `-1e-12` times the largest magnitude), `sigma >= 0`. The one check of a theta,
    /// wherever it enters (scenario, theta file, checkpoint).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the first offending entry (`theta.sigma[3]`).
    pub fn validate(&self, horizon: usize) -> Result<(), ScenarioError> {
        at_most("theta.m", &self.m, MAX_MAGNITUDE)?;
        length("theta.dbar", self.dbar.len(), horizon, "the horizon")?;
        for (k, d) in self.dbar.iter().enumerate() {
            at_most(&format!("theta.dbar[{k}]"), d, MAX_MAGNITUDE)?;
        }
        at_most("theta.lambda", &self.lambda, MAX_MAGNITUDE)?;
        let eig = symmetric_eigenvalues(3, &self.lambda_matrix())
            .ok_or_else(|| invalid("theta.lambda", "must be finite"))?;
        let scale = eig.iter().fold(1.0_f64, |a, e| a.max(e.abs()));
        if eig[0] < -1e-12 * scale {
            return Err(invalid(
                "theta.lambda",
                format!(
                    "must be positive semidefinite; its smallest eigenvalue is {:e}",
                    eig[0]
                ),
            ));
        }
        length("theta.sigma", self.sigma.len(), horizon, "the horizon")?;
        non_negative("theta.sigma", &self.sigma)?;
        at_most("theta.sigma", &self.sigma, MAX_MAGNITUDE)?;
        Ok(())
    }

    /// `Lambda` as a full row-major 3x3 matrix.
    pub fn lambda_matrix(&self) -> [f64; 9] {
        let l = &self.lambda;
        [l[0], l[1], l[2], l[1], l[3], l[4], l[2], l[4], l[5]]
    }
}

/// The learner of `rl-rnmpc learn` and of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum LearningMethod {
    /// Second-order LSTD Q-learning (the paper's method).
    #[default]
    Lstdq,
    /// The deterministic policy gradient with compatible features and an LSTD critic.
    Dpg,
}

impl LearningMethod {
    /// Both, in the order of reports.
    pub const ALL: [LearningMethod; 2] = [LearningMethod::Lstdq, LearningMethod::Dpg];

    /// `lstdq` or `dpg`.
    pub fn name(self) -> &'static str {
        match self {
            LearningMethod::Lstdq => "lstdq",
            LearningMethod::Dpg => "dpg",
        }
    }
}

/// The value baseline of the LSTDQ learner (`learning.value_baseline`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ValueBaseline {
    /// None: `Q_theta` alone (the paper's).
    #[default]
    None,
    /// A constant: the level of the cost-to-go.
    Offset,
    /// A constant, harmonics of the lap's phase and the tracking error to second order.
    Features,
}

/// Groups of `theta` that a learner treats as one parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterTies {
    /// `M_ab = M_ba` (only `M`'s symmetric part enters the cost).
    #[serde(default)]
    pub symmetric_m: bool,
    /// One `dbar` for every stage.
    #[serde(default)]
    pub shared_dbar: bool,
    /// One `sigma` for every stage.
    #[serde(default)]
    pub shared_sigma: bool,
}

/// The policy-gradient learner's settings (`learning.method: Dpg`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DpgSpec {
    /// Transitions per update.
    pub batch_size: usize,
    /// Step size `alpha` of the natural-gradient step `-alpha w` at the first update.
    pub step_size: f64,
    /// `alpha` is multiplied by this after every update.
    pub step_size_decay: f64,
    /// Standard deviations of the Gaussian exploration on `(v, omega)`.
    pub exploration_std: [f64; 2],
    /// The exploration is multiplied by this after every update.
    pub exploration_decay: f64,
    /// The ridge on the critic's `w`, relative to its largest diagonal entry (the
    /// damping of the natural gradient).
    pub damping: f64,
    /// Trust region: the root mean square change of the action that a step predicts,
    /// in the damped metric (`None`: no limit).
    pub max_policy_change: Option<f64>,
    /// `lambda` of the critic's LSTD(lambda), in `[0, 1]`.
    pub trace_decay: f64,
    /// Weight of earlier batches in the critic, in `[0, 1)`.
    pub critic_memory: f64,
    /// Harmonics of the lap's phase in the critic's value features.
    pub harmonics: usize,
    /// Groups of `theta` learned as one parameter.
    pub ties: ParameterTies,
    /// Shrink each step by the evidence for it (Hotelling's statistic of the critic's
    /// `w`, positive-part James-Stein; `rl_lstdq::DpgSettings::shrinkage`).
    #[serde(default)]
    pub shrinkage: bool,
}

impl Default for DpgSpec {
    /// The settings of `docs/learning.md`: batches of 2000, twice the spec's
    /// exploration, damping `1e-2`, a policy change of at most `0.01` per update,
    /// `lambda = 0.5`, `M` symmetric and one `dbar` for all stages.
    fn default() -> Self {
        Self {
            batch_size: 2000,
            step_size: 1.0,
            step_size_decay: 1.0,
            exploration_std: [0.1, 0.2],
            exploration_decay: 1.0,
            damping: 1e-2,
            max_policy_change: Some(0.01),
            trace_decay: 0.5,
            critic_memory: 0.0,
            harmonics: 8,
            ties: ParameterTies {
                symmetric_m: true,
                shared_dbar: true,
                shared_sigma: false,
            },
            shrinkage: false,
        }
    }
}

/// Learning settings: second-order LSTDQ (the paper's) and the policy gradient.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearningSpec {
    /// The learner (default `Lstdq`).
    #[serde(default)]
    pub method: LearningMethod,
    /// Transitions in a run (the paper: 8000 = 25 laps).
    pub transitions: usize,
    /// Transitions per update (the paper: 100).
    pub batch_size: usize,
    /// Step size `alpha` of `F = -alpha A^-1 b`.
    pub step_size: f64,
    /// The paper's `alpha`, kept for reference.
    pub paper_step_size: f64,
    /// Standard deviations of the Gaussian exploration on `(v, omega)`.
    pub exploration_std: [f64; 2],
    /// Hessian of `Q` used in `A` (`Exact`, or `Paper` for
    /// [`HessianKind::Approximate`]: the paper's `d2 L / d theta2`).
    #[serde(with = "hessian_spelling")]
    pub hessian: HessianKind,
    /// Trust region of the update: the step `F` is scaled down to this Euclidean norm
    /// when it is longer (`None`, the default when the field is absent: no limit).
    #[serde(default)]
    pub max_step_norm: Option<f64>,
    /// LSTDQ with a value baseline `c' chi(s)` added to `Q` and `V` (weights solved
    /// exactly at every update, `rl_lstdq::WithBaseline`): default `None`, the paper's.
    #[serde(default)]
    pub value_baseline: ValueBaseline,
    /// The policy-gradient learner (default: [`DpgSpec::default`]).
    #[serde(default)]
    pub dpg: DpgSpec,
}

/// The whole study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free-form name.
    pub name: String,
    /// Sampling time `Ts` [s], positive.
    pub sampling_time: f64,
    /// MPC horizon `N`, positive.
    pub horizon: usize,
    /// Laps of a closed-loop run.
    pub laps: usize,
    /// Initial state `(px, py, psi)`.
    pub initial_state: [f64; 3],
    /// The reference path.
    pub reference: ReferenceSpec,
    /// The obstacles.
    pub obstacles: Vec<ObstacleSpec>,
    /// Hard input bounds (not tightened).
    pub input_bounds: InputBounds,
    /// Costs.
    pub cost: CostSpec,
    /// Robust MPC options.
    pub robust: RobustSpec,
    /// Plant noise.
    pub noise: NoiseSpec,
    /// Initial RL parameters.
    pub theta: ThetaSpec,
    /// Learning settings.
    pub learning: LearningSpec,
    /// Seeds.
    pub seeds: Seeds,
    /// The held-out evaluation of learned parameters (default: [`EvaluationSpec::default`]).
    #[serde(default)]
    pub evaluation: EvaluationSpec,
    /// How the controllers' NLPs are solved (default: [`SolverSpec::default`]).
    #[serde(default)]
    pub solver: SolverSpec,
}

/// How every controller of the scenario solves its NLP, on top of
/// [`crate::mpc::closed_loop_settings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// The backend of the Newton matrix (default `Sparse`, with which every published
    /// number was computed; `Riccati` takes about 22 % fewer instructions per iteration
    /// on the robust OCP, `docs/solver.md`, "Linear solvers").
    #[serde(default)]
    pub linear_solver: LinearSolverKind,
}

/// The longest MPC horizon (stages).
pub const MAX_HORIZON: usize = 1000;

/// The most held-out seeds of an evaluation (each is a closed loop per candidate).
pub const MAX_EVALUATION_SEEDS: usize = 10_000;

/// The most phase harmonics of the policy gradient's value features.
pub const MAX_HARMONICS: usize = 64;

impl Scenario {
    /// The shipped scenario's text (`scenarios/wmr_paper.ron`), compiled in.
    pub const PAPER_RON: &'static str = include_str!("../crates/wmr-sim/scenarios/wmr_paper.ron");

    /// The shipped scenario, parsed and validated.
    ///
    /// # Errors
    /// Only if the shipped file is broken (a test guards against that).
    pub fn paper() -> Result<Self, ScenarioError> {
        Self::from_ron_str(Self::PAPER_RON, "scenarios/wmr_paper.ron")
    }

    /// Parses and validates a scenario; `origin` names the text in error messages.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] with line and column, or [`ScenarioError::Invalid`].
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        // Editors may start a UTF-8 file with a byte-order mark (line ends, LF or CRLF,
        // are whitespace to the parser).
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut scenario: Scenario = ron::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_string(),
            line: e.span.start.line,
            column: e.span.start.col,
            message: e.code.to_string(),
        })?;
        if let FeedbackGain::Lqr { .. } = scenario.robust.feedback {
            scenario.robust.feedback = scenario.lqr_feedback();
        }
        scenario.validate()?;
        Ok(scenario)
    }

    /// Reads, parses and validates a scenario file.
    ///
    /// # Errors
    /// [`ScenarioError::Io`], [`ScenarioError::Parse`] or [`ScenarioError::Invalid`].
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_ron_str(&text, &path.display().to_string())
    }

    /// The time-varying LQR feedback on the scenario's tracking weights (what `Lqr` in
    /// the file stands for).
    pub fn lqr_feedback(&self) -> FeedbackGain {
        FeedbackGain::Lqr {
            state_weights: self.cost.state_weights.to_vec(),
            input_weights: self.cost.input_weights.to_vec(),
            terminal_weights: self.cost.terminal_weights.to_vec(),
        }
    }

    /// The scenario as pretty RON.
    pub fn to_ron_string(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .expect("a scenario always serialises")
    }

    /// Checks every value's domain.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] naming the first offending field.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        wmr_sim::scenario::validate_sampling_time(self.sampling_time)?;
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(invalid(
                "horizon",
                format!("must be between 1 and {MAX_HORIZON}, got {}", self.horizon),
            ));
        }
        if self.laps == 0 {
            return Err(invalid("laps", "must be at least 1"));
        }
        at_most("initial_state", &self.initial_state, MAX_MAGNITUDE)?;

        let r = &self.reference;
        r.validate()?;
        let max = wmr_sim::closed_loop::MAX_RUN_STEPS;
        if self.laps.checked_mul(r.lap_steps).is_none_or(|n| n > max) {
            return Err(invalid(
                "laps",
                format!(
                    "{} laps of {} steps exceed the {max} steps a run may have",
                    self.laps, r.lap_steps
                ),
            ));
        }
        if self.learning.transitions > max {
            return Err(invalid(
                "learning.transitions",
                format!(
                    "{} exceeds the {max} steps a run may have",
                    self.learning.transitions
                ),
            ));
        }

        wmr_sim::scenario::validate_obstacles(&self.obstacles)?;
        self.input_bounds.validate()?;
        self.cost.validate(self.obstacles.len())?;

        positive("robust.sqrt_eps", &[self.robust.sqrt_eps])?;
        at_most("robust.sqrt_eps", &[self.robust.sqrt_eps], MAX_MAGNITUDE)?;
        match &self.robust.feedback {
            FeedbackGain::Constant(k) => {
                length("robust.feedback.Constant", k.len(), 6, "a 2 x 3 gain")?;
                at_most("robust.feedback.Constant", k, MAX_MAGNITUDE)?;
            }
            lqr @ FeedbackGain::Lqr { .. } => {
                if *lqr != self.lqr_feedback() {
                    return Err(invalid(
                        "robust.feedback",
                        "an LQR feedback is on the scenario's tracking weights \
                         (`cost.state_weights`, `cost.input_weights`, \
                         `cost.terminal_weights`; `Scenario::lqr_feedback`)",
                    ));
                }
            }
            FeedbackGain::Zero => {}
        }

        self.noise.validate()?;

        self.theta.validate(self.horizon)?;

        let l = &self.learning;
        if l.batch_size == 0 {
            return Err(invalid("learning.batch_size", "must be at least 1"));
        }
        positive("learning.step_size", &[l.step_size])?;
        positive("learning.paper_step_size", &[l.paper_step_size])?;
        at_most("learning.step_size", &[l.step_size], MAX_MAGNITUDE)?;
        at_most(
            "learning.paper_step_size",
            &[l.paper_step_size],
            MAX_MAGNITUDE,
        )?;
        if let Some(r) = l.max_step_norm {
            positive("learning.max_step_norm", &[r])?;
            at_most("learning.max_step_norm", &[r], MAX_MAGNITUDE)?;
        }
        non_negative("learning.exploration_std", &l.exploration_std)?;
        at_most(
            "learning.exploration_std",
            &l.exploration_std,
            MAX_MAGNITUDE,
        )?;
        let g = &l.dpg;
        if g.batch_size == 0 {
            return Err(invalid("learning.dpg.batch_size", "must be at least 1"));
        }
        positive("learning.dpg.step_size", &[g.step_size])?;
        at_most("learning.dpg.step_size", &[g.step_size], MAX_MAGNITUDE)?;
        positive("learning.dpg.step_size_decay", &[g.step_size_decay])?;
        at_most(
            "learning.dpg.step_size_decay",
            &[g.step_size_decay],
            MAX_MAGNITUDE,
        )?;
        non_negative("learning.dpg.exploration_std", &g.exploration_std)?;
        at_most(
            "learning.dpg.exploration_std",
            &g.exploration_std,
            MAX_MAGNITUDE,
        )?;
        positive("learning.dpg.exploration_decay", &[g.exploration_decay])?;
        at_most(
            "learning.dpg.exploration_decay",
            &[g.exploration_decay],
            MAX_MAGNITUDE,
        )?;
        non_negative("learning.dpg.damping", &[g.damping])?;
        at_most("learning.dpg.damping", &[g.damping], MAX_WEIGHT)?;
        if let Some(r) = g.max_policy_change {
            positive("learning.dpg.max_policy_change", &[r])?;
            at_most("learning.dpg.max_policy_change", &[r], MAX_MAGNITUDE)?;
        }
        non_negative("learning.dpg.trace_decay", &[g.trace_decay])?;
        if g.trace_decay > 1.0 {
            return Err(invalid(
                "learning.dpg.trace_decay",
                format!("must be in [0, 1], got {}", g.trace_decay),
            ));
        }
        let most = MAX_HARMONICS.min((r.lap_steps - 1) / 2);
        if g.harmonics > most {
            return Err(invalid(
                "learning.dpg.harmonics",
                format!(
                    "must be at most {most} (at most {MAX_HARMONICS}, and below half the \
                     lap's {} samples), got {}",
                    r.lap_steps, g.harmonics
                ),
            ));
        }
        non_negative("learning.dpg.critic_memory", &[g.critic_memory])?;
        if g.critic_memory >= 1.0 {
            return Err(invalid(
                "learning.dpg.critic_memory",
                format!("must be in [0, 1), got {}", g.critic_memory),
            ));
        }

        let e = &self.evaluation;
        if e.seeds < 2 {
            return Err(invalid(
                "evaluation.seeds",
                format!(
                    "must be at least 2 (a confidence interval needs two pairs), got {}",
                    e.seeds
                ),
            ));
        }
        if e.first_seed.checked_add(e.seeds as u64 - 1).is_none() {
            return Err(invalid(
                "evaluation.first_seed",
                "leaves no room for the seeds after it (u64 overflow)",
            ));
        }
        if e.seeds > MAX_EVALUATION_SEEDS {
            return Err(invalid(
                "evaluation.seeds",
                format!("must be at most {MAX_EVALUATION_SEEDS}, got {}", e.seeds),
            ));
        }
        if e.laps == Some(0) {
            return Err(invalid("evaluation.laps", "must be at least 1"));
        }
        if let Some(laps) = e.laps
            && laps.checked_mul(r.lap_steps).is_none_or(|n| n > max)
        {
            return Err(invalid(
                "evaluation.laps",
                format!(
                    "{laps} laps of {} steps exceed the {max} steps a run may have",
                    r.lap_steps
                ),
            ));
        }
        non_negative("evaluation.sweep_sigma", &e.sweep_sigma)?;
        at_most("evaluation.sweep_sigma", &e.sweep_sigma, MAX_MAGNITUDE)?;
        non_negative("evaluation.sweep_lambda_scale", &e.sweep_lambda_scale)?;
        at_most(
            "evaluation.sweep_lambda_scale",
            &e.sweep_lambda_scale,
            MAX_MAGNITUDE,
        )?;
        Ok(())
    }

    /// The evaluation seeds `first_seed, .., first_seed + seeds - 1`.
    pub fn evaluation_seeds(&self) -> Vec<u64> {
        let e = &self.evaluation;
        (0..e.seeds as u64)
            .map(|i| e.first_seed.wrapping_add(i))
            .collect()
    }

    /// The reference path.
    pub fn figure_eight(&self) -> FigureEight {
        self.reference.figure_eight(self.sampling_time)
    }

    /// The MPC model `f(x, u, d)`.
    pub fn model(&self) -> DisturbedUnicycle {
        DisturbedUnicycle::new(self.sampling_time)
    }

    /// The obstacle constraints.
    pub fn obstacles(&self) -> EllipticObstacles {
        wmr_sim::scenario::obstacles(&self.obstacles)
    }

    /// The stage cost `l`.
    pub fn tracking_cost(&self) -> QuadraticTracking {
        self.cost.tracking_cost()
    }

    /// The terminal cost `T`.
    pub fn terminal_cost(&self) -> QuadraticTerminal {
        self.cost.terminal_cost()
    }

    /// The RL baseline cost `L`.
    pub fn baseline_cost(&self) -> BaselineCost {
        self.cost.baseline_cost(self.obstacles())
    }

    /// The plant's noise levels.
    pub fn noise_levels(&self) -> NoiseLevels {
        self.noise.levels()
    }

    /// The real plant, seeded by `seeds.base`.
    pub fn plant(&self) -> Plant {
        Plant::new(self.sampling_time, self.noise_levels(), self.seeds.base)
    }

    /// What a closed loop of the scenario runs on: [`Scenario::plant`], the reference,
    /// the baseline cost and the initial state (`wmr_sim::closed_loop::run`).
    pub fn track(&self) -> Track {
        Track {
            plant: self.plant(),
            reference: self.figure_eight(),
            cost: self.baseline_cost(),
            initial_state: self.initial_state,
        }
    }

    /// Steps of a closed-loop run: `laps * lap_steps` (saturating; [`Scenario::validate`]
    /// keeps it at most [`wmr_sim::closed_loop::MAX_RUN_STEPS`]).
    pub fn total_steps(&self) -> usize {
        self.laps.saturating_mul(self.reference.lap_steps)
    }
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    wmr_sim::scenario::invalid(field, reason).into()
}
