//! Closed-loop runs of the NMPC schemes on the real plant.
//!
//! At step `k` the controller solves `V(s_k)` at reference index `k`, warm-started from
//! the shifted solution of step `k - 1`. A failed solve is handled, never fatal: it is
//! retried from the same shifted primal point with the cold settings, then from a cold
//! start (the reference window), and if that fails as well, the
//! plant receives the previous plan's next input (the shifted plan), or the reference
//! input clipped to the bounds when there is no plan. Every attempt's status is counted.

use crate::Scenario;
use rnmpc_ocp::nlp::Settings;
use rnmpc_ocp::ocp::Scheme;
use wmr_sim::closed_loop::{ClosedLoopRun, run};

use crate::mpc::{MpcController, MpcError, Start, StatusCounts};

/// How each step's input was obtained.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FallbackCounts {
    /// Steps solved warm.
    pub warm: usize,
    /// Steps solved by a retry after a failed warm solve (primal-only warm start from
    /// the last good solution, then cold), or cold by design (the first step).
    pub cold: usize,
    /// Steps that applied the previous plan's next input.
    pub previous_plan: usize,
    /// Steps that applied the clipped reference input.
    pub reference_input: usize,
}

/// A closed-loop run of one scheme.
#[derive(Debug, Clone)]
pub struct SchemeRun {
    /// The scheme.
    pub scheme: Scheme,
    /// The plant's trajectory and laps.
    pub run: ClosedLoopRun,
    /// Statuses of every `V` solve (warm and cold attempts).
    pub statuses: StatusCounts,
    /// How the applied inputs were obtained.
    pub fallbacks: FallbackCounts,
    /// Wall time of each step's solves [s].
    pub solve_times: Vec<f64>,
    /// Iterations of each step's successful solve (0 for a fallback step).
    pub iterations: Vec<usize>,
    /// The predictions kept at the requested steps (see [`run_scheme_observed`]).
    pub predictions: Vec<Prediction>,
}

/// The input of a step whose solves all failed: the next input of the last successful
/// plan (shifted once per step), or the reference input clipped to the bounds when no
/// plan is left. Shared by the closed loop and the learner.
#[derive(Debug, Default)]
pub(crate) struct FallbackPlan {
    inputs: std::collections::VecDeque<[f64; 2]>,
}

impl FallbackPlan {
    /// Keeps `u_1..u_{N-1}` of the controller's last successful policy solution.
    pub(crate) fn keep(&mut self, controller: &MpcController) {
        let sol = controller.last_policy_solution();
        let l = controller.ocp().layout();
        self.inputs = (1..l.horizon)
            .map(|j| {
                let u = l.input(&sol.x, j);
                [u[0], u[1]]
            })
            .collect();
    }

    /// The inputs left in the plan, next first (e.g. for a checkpoint).
    pub(crate) fn inputs(&self) -> Vec<[f64; 2]> {
        self.inputs.iter().copied().collect()
    }

    /// A plan holding `inputs`, next first (a value of [`FallbackPlan::inputs`]).
    pub(crate) fn from_inputs(inputs: &[[f64; 2]]) -> Self {
        Self {
            inputs: inputs.iter().copied().collect(),
        }
    }

    /// The fallback input (`reference_input`: the reference input of this step), and
    /// whether it came from the plan.
    pub(crate) fn next(
        &mut self,
        scenario: &Scenario,
        reference_input: [f64; 2],
    ) -> ([f64; 2], bool) {
        match self.inputs.pop_front() {
            Some(u) => (u, true),
            None => {
                let (lo, hi) = (scenario.input_bounds.lower, scenario.input_bounds.upper);
                let r = reference_input;
                ([r[0].clamp(lo[0], hi[0]), r[1].clamp(lo[1], hi[1])], false)
            }
        }
    }
}

/// A predicted trajectory with its uncertainty ellipses, kept for plots.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The closed-loop step at which it was computed.
    pub step: usize,
    /// `xbar_0..xbar_N`.
    pub states: Vec<[f64; 3]>,
    /// The `(px, py)` block of `Sigma_1..Sigma_N` as `[s_xx, s_xy, s_yy]` (empty for the
    /// nominal scheme).
    pub position_covariance: Vec<[f64; 3]>,
    /// The squared Mahalanobis radius `r_k^2` of stage `k = 1..N`'s margin (`2 sigma_k`
    /// or `sigma_k^2`): the tightened rows keep the ellipse
    /// `dp' Sigma_pp^-1 dp <= r_k^2` (in its worst direction) clear of the obstacles.
    pub squared_radius: Vec<f64>,
}

impl Prediction {
    fn from_solution(step: usize, controller: &MpcController) -> Self {
        use rnmpc_model::covariance::packed_index;
        let ocp = controller.ocp();
        let l = ocp.layout();
        let x = &controller.last_policy_solution().x;
        let states = (0..=l.horizon)
            .map(|k| {
                let s = l.state(x, k);
                [s[0], s[1], s[2]]
            })
            .collect();
        let (mut position_covariance, mut squared_radius) = (Vec::new(), Vec::new());
        if l.robust() {
            let margin = ocp.config().margin;
            let theta = controller.theta();
            for k in 1..=l.horizon {
                let p = l.sigma(x, k);
                position_covariance.push([
                    p[packed_index(l.nx, 0, 0)],
                    p[packed_index(l.nx, 0, 1)],
                    p[packed_index(l.nx, 1, 1)],
                ]);
                squared_radius.push(margin.squared_radius(theta[l.theta.sigma(k)]));
            }
        }
        Self {
            step,
            states,
            position_covariance,
            squared_radius,
        }
    }
}

/// Runs `steps` steps of `scheme` from the scenario's initial state.
///
/// # Errors
/// [`MpcError`] for options or data that do not fit (never for a failed solve).
pub fn run_scheme(
    scenario: &Scenario,
    scheme: Scheme,
    settings: &Settings,
    steps: usize,
) -> Result<SchemeRun, MpcError> {
    run_scheme_observed(scenario, scheme, settings, steps, &[], &mut |_| {})
}

/// [`run_scheme`], keeping the predictions of the steps in `keep_predictions` (those
/// whose solve succeeded) and calling `progress(k)` after each step `k`.
///
/// # Errors
/// [`MpcError`] for options or data that do not fit (never for a failed solve).
pub fn run_scheme_observed(
    scenario: &Scenario,
    scheme: Scheme,
    settings: &Settings,
    steps: usize,
    keep_predictions: &[usize],
    progress: &mut dyn FnMut(usize),
) -> Result<SchemeRun, MpcError> {
    let mut predictions = Vec::new();
    let mut controller = MpcController::new(scenario, scheme, settings)?;
    let reference = scenario.figure_eight();
    let mut fallbacks = FallbackCounts::default();
    let mut solve_times = Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(steps));
    let mut iterations = Vec::with_capacity(wmr_sim::closed_loop::initial_capacity(steps));
    let mut plan = FallbackPlan::default();
    let mut error: Option<MpcError> = None;
    let out = run(&scenario.track(), steps, |k, s| {
        if error.is_some() {
            return reference.input(k);
        }
        let mut time = 0.0;
        let mut input = None;
        for (attempt, start) in [Start::Warm, Start::WarmPrimal, Start::Cold]
            .into_iter()
            .enumerate()
        {
            match controller.evaluate_v(s, k, start, None) {
                Ok(e) => {
                    time += e.solve_time;
                    if e.status.is_success() {
                        if attempt == 0 && k > 0 {
                            fallbacks.warm += 1;
                        } else {
                            fallbacks.cold += 1;
                        }
                        iterations.push(e.iterations);
                        input = Some(e.u0);
                        if keep_predictions.contains(&k) {
                            predictions.push(Prediction::from_solution(k, &controller));
                        }
                        plan.keep(&controller);
                        break;
                    }
                }
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
        }
        solve_times.push(time);
        progress(k);
        match input {
            Some(u) => u,
            None => {
                iterations.push(0);
                let (u, from_plan) = plan.next(scenario, reference.input(k));
                if from_plan {
                    fallbacks.previous_plan += 1;
                } else {
                    fallbacks.reference_input += 1;
                }
                u
            }
        }
    });
    if let Some(e) = error {
        return Err(e);
    }
    Ok(SchemeRun {
        scheme,
        run: out,
        statuses: controller.policy_counts().clone(),
        fallbacks,
        solve_times,
        iterations,
        predictions,
    })
}
