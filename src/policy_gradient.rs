//! The policy-gradient learner on the robot: the deterministic policy gradient of
//! `rl_lstdq::dpg` tuning the robust NMPC's `theta` on the real plant.
//!
//! [`RobotPolicy`] makes the robust NMPC a [`PolicyApproximator`] with state
//! `(px, py, psi, k)`: `pi(s) = u_0*` of the policy NLP, `d pi / d theta` the `u_0` rows
//! of `dz*/dtheta` from `rnmpc-sens` (by the adjoint of the solver's final KKT
//! factorisation, `SensitivityWorkspace::rows_into`), and the
//! critic's value features `chi(s) = (V_theta(s), RobotFeatures(s))`: the NLP's own
//! value, a constant, harmonics of the lap's phase and the tracking error to second
//! order ([`crate::features`]). Without the tracking-error terms the critic's baseline
//! misses how the cost-to-go changes when an action moves the robot, and that error
//! correlates with the action: on the shipped scenario it turned the estimated
//! gradient in `dbar_0` negative where the closed loop's is positive (`docs/learning.md`).
//!
//! Its noise features `nu(s, a, s+)` (control variates of the critic) are the
//! disturbance `d` that explains `s+ = f(s, a, d)` under the MPC model (three Newton
//! steps from `d = 0`), `d_i d_j` and `e_i d_j`: the plant's disturbance is independent of
//! the exploration, and these terms absorb most of what it adds to the TD error.
//!
//! A failed solve is retried as in the closed loop (primal-only from the last good
//! solution, then the one-off ladder); a step whose solves all fail runs the fallback
//! input and records no transition; a failure at the next state drops the transition
//! (counted).

use std::time::Instant;

use crate::Scenario;
use crate::scenario::ParameterTies;
use rl_lstdq::{
    DpgLearner, DpgRecordOutcome, DpgSettings, DpgUpdateReport, EvaluationFailure, ParameterError,
    PolicyApproximator, PolicyEvaluation, StateFeatures,
};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_sens::SensitivityOptions;
use wmr_sim::closed_loop::StepRecord;
use wmr_sim::laps::{LapRecorder, LapSummary};

use crate::AppError;
use crate::closed_loop::FallbackPlan;
use crate::features::{RobotFeatures, tie_map, tracking_error};
use crate::learn::robot_constraints;
use crate::mpc::{Evaluation, MpcController, scenario_settings};

/// The noise features of [`RobotPolicy`]: the disturbance `d` that explains the
/// transition under the MPC model (3), its products `d_i d_j` (6), and `e_i d_j` with the
/// tracking error `e` (9).
const NOISE_FEATURES: usize = 18;

/// The sensitivities a policy evaluation needs: the `u_0` rows of `dz*/dtheta`, by the
/// adjoint of the final KKT system (two solves, not one per parameter).
const POLICY_SENSITIVITIES: SensitivityOptions = SensitivityOptions {
    paper_hessian: false,
    primal_dual: false,
    exact_hessian: false,
    rows: true,
};

/// The robust NMPC as a parameterised policy (state `(px, py, psi, k)`).
#[derive(Debug)]
pub struct RobotPolicy {
    controller: MpcController,
    lower: [f64; 2],
    upper: [f64; 2],
    discount: f64,
    features: RobotFeatures,
    reference: wmr_sim::reference::FigureEight,
    model: rnmpc_model::unicycle::DisturbedUnicycle,
    /// Policy evaluations that failed on every rung.
    pub failed_solves: usize,
}

impl RobotPolicy {
    /// The robust NMPC of the scenario at the scenario's `theta`, with `harmonics`
    /// harmonics of the lap's phase in the value features.
    ///
    /// # Errors
    /// [`AppError`] if the scenario does not fit the OCP.
    pub fn new(scenario: &Scenario, harmonics: usize) -> Result<Self, AppError> {
        let controller =
            MpcController::new(scenario, Scheme::Robust, &scenario_settings(scenario))?;
        Ok(Self {
            controller,
            lower: scenario.input_bounds.lower,
            upper: scenario.input_bounds.upper,
            discount: scenario.cost.discount,
            features: RobotFeatures::new(scenario, harmonics),
            reference: scenario.figure_eight(),
            model: scenario.model(),
            failed_solves: 0,
        })
    }

    /// The controller.
    pub fn controller(&self) -> &MpcController {
        &self.controller
    }

    fn solve(&mut self, s: &[f64; 3], k: usize) -> Result<Evaluation, EvaluationFailure> {
        self.controller
            .evaluate_v_with_retries(s, k, Some(POLICY_SENSITIVITIES))
            .map_err(|e| EvaluationFailure::new(e.to_string()))
    }
}

impl PolicyApproximator for RobotPolicy {
    fn num_parameters(&self) -> usize {
        self.controller.theta().len()
    }

    fn state_dim(&self) -> usize {
        4
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn num_value_features(&self) -> usize {
        1 + self.features.num_features()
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

    fn num_noise_features(&self) -> usize {
        NOISE_FEATURES
    }

    fn noise_features(&self, state: &[f64], action: &[f64], next_state: &[f64], out: &mut [f64]) {
        use rnmpc_model::Dynamics;
        let (x, u) = ([state[0], state[1], state[2]], [action[0], action[1]]);
        let mut d = [0.0f64; 3];
        let (mut f, mut jx, mut ju, mut jd) = ([0.0; 3], [0.0; 9], [0.0; 6], [0.0; 9]);
        for _ in 0..3 {
            self.model
                .jacobians(&x, &u, &d, &mut f, &mut jx, &mut ju, &mut jd);
            let r = [
                next_state[0] - f[0],
                next_state[1] - f[1],
                next_state[2] - f[2],
            ];
            let Some(step) = solve3(&jd, &r) else {
                d = [0.0; 3];
                break;
            };
            for i in 0..3 {
                d[i] += step[i];
            }
        }
        let k = state[3].max(0.0).round() as usize;
        let e = tracking_error(&self.reference, &x, k);
        let mut o = 0;
        for i in 0..3 {
            out[o] = d[i];
            o += 1;
        }
        for i in 0..3 {
            for j in i..3 {
                out[o] = d[i] * d[j];
                o += 1;
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                out[o] = e[i] * d[j];
                o += 1;
            }
        }
    }

    fn evaluate_policy(&mut self, state: &[f64]) -> Result<PolicyEvaluation, EvaluationFailure> {
        let s = [state[0], state[1], state[2]];
        let k = state[3].max(0.0).round() as usize;
        let e = self.solve(&s, k)?;
        let sens = match (&e.policy_sensitivities, e.status.is_success()) {
            (Some(sens), true) => sens,
            _ => {
                self.failed_solves += 1;
                return Err(EvaluationFailure::new(match &e.sensitivity_error {
                    Some(why) if e.status.is_success() => format!("pi: sensitivities: {why}"),
                    _ => format!("pi: {:?}", e.status),
                }));
            }
        };
        let jacobian = sens.dx_dtheta.clone();
        let mut value_features = vec![0.0; self.num_value_features()];
        value_features[0] = e.value;
        self.features.features(state, &mut value_features[1..]);
        Ok(PolicyEvaluation {
            action: e.u0.to_vec(),
            jacobian,
            value_features,
        })
    }
}

/// What a policy-gradient run does, on a scenario already loaded.
#[derive(Debug, Clone)]
pub struct DpgConfig {
    /// Transitions (plant steps).
    pub transitions: usize,
    /// The learner's settings (constraints are set from the OCP's layout).
    pub settings: DpgSettings,
    /// The groups of `theta` learned as one parameter.
    pub ties: ParameterTies,
    /// Harmonics of the lap's phase in the critic's value features.
    pub harmonics: usize,
    /// The initial theta (canonical order); the scenario's when `None`.
    pub theta: Option<Vec<f64>>,
}

impl DpgConfig {
    /// The scenario's `learning.dpg` settings, with its `learning.transitions` (the
    /// seed, constraints and bounds are set by [`run_dpg`]).
    pub fn from_scenario(scenario: &Scenario) -> Self {
        let g = &scenario.learning.dpg;
        Self {
            transitions: scenario.learning.transitions,
            settings: DpgSettings {
                step_size: g.step_size,
                step_size_decay: g.step_size_decay,
                batch_size: g.batch_size,
                exploration_std: g.exploration_std.to_vec(),
                exploration_decay: g.exploration_decay,
                damping: g.damping,
                max_policy_change: g.max_policy_change,
                trace_decay: g.trace_decay,
                critic_memory: g.critic_memory,
                shrinkage: g.shrinkage,
                ..DpgSettings::default()
            },
            ties: g.ties,
            harmonics: g.harmonics,
            theta: None,
        }
    }
}

/// Everything a policy-gradient run produced.
#[derive(Debug, Clone)]
pub struct DpgRun {
    /// Every plant step.
    pub steps: Vec<StepRecord>,
    /// Completed laps.
    pub laps: Vec<LapSummary>,
    /// Wall time of each step [s].
    pub step_times: Vec<f64>,
    /// Whether each step's policy solve succeeded.
    pub policy_ok: Vec<bool>,
    /// The update reports.
    pub updates: Vec<DpgUpdateReport>,
    /// Transitions dropped.
    pub dropped: usize,
    /// Steps whose policy solve failed.
    pub policy_failures: usize,
    /// Policy NLP solves, retries included.
    pub policy_solves: usize,
    /// Policy solves that failed.
    pub policy_failed_solves: usize,
    /// The final theta.
    pub theta: Vec<f64>,
}

/// Runs the policy-gradient learner on `scenario` (plant stream 0 and exploration stream
/// 1 of `scenario.seeds.base`), calling `on_update` after each update and
/// `progress(k)` after each step.
///
/// # Errors
/// [`AppError`] for a bad scenario or settings, or an error of `on_update`.
pub fn run_dpg(
    scenario: &Scenario,
    config: &DpgConfig,
    on_update: &mut dyn FnMut(&DpgUpdateReport) -> Result<(), AppError>,
    progress: &mut dyn FnMut(usize),
) -> Result<DpgRun, AppError> {
    let approx = RobotPolicy::new(scenario, config.harmonics)?;
    let layout = approx.controller().ocp().layout().theta;
    let tie = tie_map(&layout, config.ties);
    let approx =
        rl_lstdq::TiedParameters::new_policy(approx, tie).map_err(|e| AppError::Argument {
            argument: "parameter ties".into(),
            reason: e.to_string(),
        })?;
    let mut settings = config.settings.clone();
    settings.constraints = approx
        .reduce_constraints(&robot_constraints(&layout))
        .map_err(|e| AppError::Argument {
            argument: "parameter ties".into(),
            reason: e.to_string(),
        })?;
    settings.seed = scenario.seeds.base;
    let learner_error = |e: rl_lstdq::LstdqError| AppError::Argument {
        argument: "policy-gradient learner".into(),
        reason: e.to_string(),
    };
    let mut learner = DpgLearner::new(approx, settings).map_err(learner_error)?;
    if let Some(theta) = &config.theta {
        let reduced = least_squares_reduction(learner.approximator(), theta);
        learner
            .approximator_mut()
            .set_parameters(&reduced)
            .map_err(|e| AppError::Argument {
                argument: "initial theta".into(),
                reason: format!("{e} (with the ties, theta is taken as the group means)"),
            })?;
    }
    let reference = scenario.figure_eight();
    let baseline = scenario.baseline_cost();
    let mut plant = scenario.plant();
    let mut laps = LapRecorder::new(scenario.reference.lap_steps);
    let mut x = scenario.initial_state;
    let mut plan = FallbackPlan::default();
    let steps = config.transitions;
    let mut run = DpgRun {
        steps: Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(steps)),
        laps: Vec::new(),
        step_times: Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(steps)),
        policy_ok: Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(steps)),
        updates: Vec::new(),
        dropped: 0,
        policy_failures: 0,
        policy_solves: 0,
        policy_failed_solves: 0,
        theta: Vec::new(),
    };
    for k in 0..steps {
        let clock = Instant::now();
        let s = [x[0], x[1], x[2], k as f64];
        let mut a = [0.0; 2];
        let ok = learner.act(&s, &mut a).map_err(learner_error)?.is_ok();
        if ok {
            plan.keep(learner.approximator().inner().controller());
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
            if let DpgRecordOutcome::Dropped(_) =
                learner.record(cost, &sn).map_err(learner_error)?
            {
                // counted by the learner
            }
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
            on_update(&report)?;
            run.updates.push(report);
        }
        run.step_times.push(clock.elapsed().as_secs_f64());
        progress(k);
    }
    run.laps = laps.laps().to_vec();
    run.dropped = learner.dropped_total();
    let controller = learner.approximator().inner().controller();
    run.policy_solves = controller.policy_counts().total();
    run.policy_failed_solves = controller.policy_counts().failed;
    run.theta = learner.approximator().inner().parameters().to_vec();
    Ok(run)
}

/// `A^-1 b` for a row-major 3x3 `A` (Cramer), `None` when `A` is nearly singular.
fn solve3(a: &[f64; 9], b: &[f64; 3]) -> Option<[f64; 3]> {
    let det = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
        + a[2] * (a[3] * a[7] - a[4] * a[6]);
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if det.is_nan() || det.abs() <= 1e-9 * scale.powi(3) {
        return None;
    }
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let mut m = *a;
        for r in 0..3 {
            m[r * 3 + c] = b[r];
        }
        *o = (m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
            + m[2] * (m[3] * m[7] - m[4] * m[6]))
            / det;
    }
    Some(out)
}

/// The learner's approximator: the robot's policy seen through the parameter ties.
pub type RobotLearnerPolicy = rl_lstdq::TiedParameters<RobotPolicy>;

/// The group means of a canonical `theta` under the learner's ties.
fn least_squares_reduction(q: &RobotLearnerPolicy, theta: &[f64]) -> Vec<f64> {
    let tie = q.tie();
    let r = q.parameters().len();
    let (mut sum, mut count) = (vec![0.0; r], vec![0usize; r]);
    for (&j, &v) in tie.iter().zip(theta) {
        sum[j] += v;
        count[j] += 1;
    }
    sum.iter()
        .zip(&count)
        .map(|(s, &c)| s / c.max(1) as f64)
        .collect()
}

/// A report with its parameter vectors and steps in the canonical order (`theta = T
/// phi`); the gradients stay per reduced parameter, expanded to each member.
fn canonical_report(
    q: &RobotLearnerPolicy,
    mut r: DpgUpdateReport,
) -> Result<DpgUpdateReport, AppError> {
    let expand = |v: &[f64]| {
        q.expand(v).map_err(|e| AppError::Argument {
            argument: "policy-gradient learner".into(),
            reason: e.to_string(),
        })
    };
    r.theta_before = expand(&r.theta_before)?;
    r.theta_after = expand(&r.theta_after)?;
    r.raw_step = expand(&r.raw_step)?;
    r.natural_gradient = expand(&r.natural_gradient)?;
    r.gradient = expand(&r.gradient)?;
    r.fisher_diagonal = expand(&r.fisher_diagonal)?;
    r.projection.step_before = expand(&r.projection.step_before)?;
    r.projection.step_after = expand(&r.projection.step_after)?;
    Ok(r)
}

/// A policy-gradient update in the columns of `learning.csv`
/// ([`crate::learn::learning_csv_row`]): the critic's conditioning stands for that of
/// `A`, its root mean square TD error for the TD error's (the mean is not computed:
/// NaN), the raw step `-alpha w` for the Newton step.
pub fn as_update_report(r: &DpgUpdateReport) -> rl_lstdq::UpdateReport {
    rl_lstdq::UpdateReport {
        update_index: r.update_index,
        transitions_used: r.transitions_used,
        dropped: r.dropped,
        theta_before: r.theta_before.clone(),
        theta_after: r.theta_after.clone(),
        newton_step: r.raw_step.clone(),
        trust_region_scale: r.trust_region_scale,
        projection: r.projection.clone(),
        mean_td_error: f64::NAN,
        rms_td_error: r.rms_td_error,
        conditioning: r.conditioning.clone(),
    }
}

/// `rl-rnmpc learn --method dpg`: runs the policy-gradient learner and writes, under
/// `options.out`, `theta_NNN.ron` after each update, `learning.csv` (the columns of the
/// LSTDQ run, [`as_update_report`]) and `laps.csv`.
///
/// # Errors
/// [`AppError`] for a bad scenario, theta file, option or output folder; options of the
/// LSTDQ learner only (`--hessian`, `--max-step`, `--symmetric-m`, `--resume`) are
/// refused with a message.
pub fn learn_dpg(
    options: &crate::learn::LearnOptions,
) -> Result<crate::learn::LearnSummary, AppError> {
    let refuse = |argument: &str, why: &str| {
        Err(AppError::Argument {
            argument: argument.into(),
            reason: format!("does not apply to the policy-gradient learner: {why}"),
        })
    };
    if options.hessian.is_some() {
        return refuse("--hessian", "it uses no Hessian of Q");
    }
    if options.max_step_norm.is_some() {
        return refuse(
            "--max-step",
            "its trust region is `learning.dpg.max_policy_change`",
        );
    }
    if options.symmetric_m {
        return refuse("--symmetric-m", "set `learning.dpg.ties.symmetric_m`");
    }
    if options.resume.is_some() {
        return refuse(
            "--resume",
            "its runs have no checkpoint; start again from a theta_NNN.ron with --theta",
        );
    }
    let mut scenario = crate::load_scenario(options.scenario.as_deref())?;
    if let Some(seed) = options.seed {
        scenario.seeds.base = seed;
    }
    let mut config = DpgConfig::from_scenario(&scenario);
    if let Some(t) = options.transitions {
        config.transitions = t;
    }
    if let Some(a) = options.step_size {
        if !(a > 0.0 && a.is_finite()) {
            return Err(AppError::Argument {
                argument: "--alpha".into(),
                reason: format!("{a} is not a positive finite number"),
            });
        }
        config.settings.step_size = a;
    }
    if let Some(path) = &options.theta {
        config.theta = Some(crate::solve::read_theta(path, scenario.horizon)?);
    }
    crate::closed_loop_cli::check_steps("--transitions", config.transitions)?;
    if config.transitions < config.settings.batch_size {
        return Err(AppError::Argument {
            argument: "--transitions".into(),
            reason: format!(
                "{} transitions make no update (a batch of the policy gradient is {})",
                config.transitions, config.settings.batch_size
            ),
        });
    }
    crate::learn::check_first_update(
        options.first_update,
        config.transitions / config.settings.batch_size,
    )?;
    std::fs::create_dir_all(&options.out).map_err(|source| AppError::Write {
        path: options.out.display().to_string(),
        source,
    })?;
    let layout = crate::mpc::build_ocp(&scenario, rnmpc_ocp::ocp::Scheme::Robust)?
        .layout()
        .theta;
    let mut csv = crate::learn::learning_csv_header(&layout);
    let horizon = scenario.horizon;
    let first = options.first_update;
    let run = run_dpg(
        &scenario,
        &config,
        &mut |report| {
            let number = first + report.update_index;
            crate::learn::write(
                &options.out.join(format!("theta_{number:03}.ron")),
                &crate::learn::theta_ron(horizon, &report.theta_after)?,
            )?;
            csv.push_str(&crate::learn::learning_csv_row(
                number,
                &as_update_report(report),
            ));
            crate::learn::write(&options.out.join("learning.csv"), &csv)?;
            if options.progress {
                use std::io::Write as _;
                let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
                let mut err = std::io::stderr().lock();
                let _ = writeln!(
                    err,
                    "[learn dpg] update {number}: {} transitions ({} dropped), critic rms TD \
                     {:.4e}, |w| {:.3e}, policy change {:.3e}, |d| {:.3e}",
                    report.transitions_used,
                    report.dropped,
                    report.rms_td_error,
                    norm(&report.natural_gradient),
                    report.policy_change,
                    norm(&report.projection.step_after),
                );
            }
            Ok(())
        },
        &mut |_| {},
    )?;
    crate::learn::write(
        &options.out.join("laps.csv"),
        &crate::learn::laps_csv(&run.laps),
    )?;
    Ok(crate::learn::LearnSummary {
        lap_costs: run.laps.iter().map(|l| l.cost).collect(),
        updates: run.updates.iter().map(as_update_report).collect(),
        dropped: run.dropped,
        policy_failures: run.policy_failures,
        theta: run.theta,
    })
}
