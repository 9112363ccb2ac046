//! The robot's NMPC schemes as closed-loop controllers: the OCP of `rnmpc-ocp` built from
//! a [`Scenario`], fed with the figure-eight's reference window at every call, solved by
//! the interior-point solver with warm starts from the shifted previous solution.
//!
//! Two solver workspaces are kept per controller because `V(s)` (free `u_0`) and
//! `Q(s, a)` (fixed `u_0`) have different fixed-variable sets, hence different KKT
//! structures.

use crate::Scenario;
use rnmpc_model::obstacles::EllipticObstacles;
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_ocp::nlp::{
    MuStrategy, PivotPairs, Settings, Solution, Solver, SolverError, SolverMemory, Status,
    WarmStart,
};
use rnmpc_ocp::ocp::{OcpConfig, OcpError, OcpModel, RobustOcp, Scheme};
use rnmpc_sens::{RowSensitivity, SensitivityOptions, SensitivityResult, SensitivityWorkspace};
use wmr_sim::reference::FigureEight;

/// The robot's OCP type.
pub type RobotOcp =
    RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles>;

/// Errors of the MPC layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MpcError {
    /// Bad OCP options or data.
    #[error(transparent)]
    Ocp(#[from] OcpError),
    /// The OCP refused a value that came from this field of the scenario.
    #[error("invalid scenario: `{field}` (in the OCP: {source})")]
    Scenario {
        /// The scenario's field.
        field: &'static str,
        /// The OCP's error.
        source: OcpError,
    },
    /// Misuse of the solver.
    #[error(transparent)]
    Solver(#[from] SolverError),
}

/// The OCP of `scheme` for the scenario, with its `theta` and margin.
///
/// # Errors
/// [`MpcError::Ocp`] if the scenario's options do not fit the OCP.
pub fn build_ocp(scenario: &Scenario, scheme: Scheme) -> Result<RobotOcp, MpcError> {
    let model = OcpModel {
        dynamics: scenario.model(),
        stage_cost: scenario.tracking_cost(),
        terminal_cost: scenario.terminal_cost(),
        constraints: scenario.obstacles(),
    };
    let config = OcpConfig {
        horizon: scenario.horizon,
        scheme,
        margin: scenario.robust.margin,
        sqrt_eps: scenario.robust.sqrt_eps,
        discount: scenario.cost.discount,
        slack_weights: scenario.cost.slack_weights.clone(),
        terminal_slack_weights: scenario.cost.terminal_slack_weights.clone(),
        input_lower: scenario.input_bounds.lower.to_vec(),
        input_upper: scenario.input_bounds.upper.to_vec(),
        feedback: scenario.robust.feedback.clone(),
    };
    let mut ocp = RobustOcp::new(model, config).map_err(in_scenario)?;
    ocp.set_theta(&scenario.theta.to_canonical())
        .map_err(in_scenario)?;
    Ok(ocp)
}

/// The scenario field behind an OCP option or datum that [`build_ocp`] fills from it.
pub fn scenario_field(ocp_field: &str) -> Option<&'static str> {
    Some(match ocp_field {
        "horizon" => "horizon",
        "sqrt_eps" => "robust.sqrt_eps",
        "discount" => "cost.discount",
        "slack_weights" => "cost.slack_weights",
        "terminal_slack_weights" => "cost.terminal_slack_weights",
        "input_lower" => "input_bounds.lower",
        "input_upper" => "input_bounds.upper",
        "feedback" => "robust.feedback",
        "theta" => "theta",
        "x_ref" | "u_ref" => "reference",
        _ => return None,
    })
}

/// An OCP error of the scenario's data, named by the scenario's field where there is one.
fn in_scenario(e: OcpError) -> MpcError {
    let field = match &e {
        OcpError::InvalidOption { field, .. } => scenario_field(field),
        OcpError::InvalidData { what, .. } | OcpError::DimensionMismatch { what, .. } => {
            scenario_field(what)
        }
        _ => None,
    };
    match field {
        Some(field) => MpcError::Scenario { field, source: e },
        None => MpcError::Ocp(e),
    }
}

/// Solver settings of a cold MPC solve: IPOPT's defaults with the adaptive barrier
/// update and `tol = 1e-8`, and every unbounded variable pivoted with its defining row
/// ([`PivotPairs::Unbounded`]): with it 95 of 96 robust one-off solves 0.05 to 0.5 m
/// off the reference succeed, 73 without (`docs/ocp.md`, "Cold starts off the
/// reference"; the 96th needs [`MpcController::evaluate_one_off`]'s continuation).
/// Warm solves keep [`PivotPairs::ZeroDiagonal`] ([`warm_settings`]), whose factor is
/// smaller. (`BoundMultInitMethod::MuBased` solves no more cold starts along the lap,
/// 39 of 40 with adaptive mu as the constant initialisation, `docs/solver.md`, and made
/// 16 of 328 solves of a warm-started closed-loop lap fail, against none: not the
/// default.)
pub fn closed_loop_settings() -> Settings {
    Settings {
        tol: 1e-8,
        mu_strategy: MuStrategy::Adaptive,
        pivot_pairs: PivotPairs::Unbounded,
        ..Settings::default()
    }
}

/// [`closed_loop_settings`] with the scenario's choices (its `solver` section: the
/// backend of the Newton matrix), the settings of every controller the application
/// builds for the scenario.
pub fn scenario_settings(scenario: &Scenario) -> Settings {
    Settings {
        linear_solver: scenario.solver.linear_solver,
        ..closed_loop_settings()
    }
}

/// The settings of a warm-started solve derived from cold ones: primal and dual warm
/// start (`warm_start_init_point`) with a small initial barrier, as IPOPT recommends.
///
/// The bound multipliers are pushed only to [`WARM_MULT_BOUND_PUSH`]: the shifted
/// solution's multipliers of inactive bounds are of the order of the previous barrier
/// over the slack, and lifting them to `1e-6` (the primal push) restarts the barrier
/// well above where the previous solve ended, costing a Newton iteration
/// (`docs/performance.md`, "Choices the measurements decide"). The factorisation pairs
/// only the structurally zero diagonals ([`PivotPairs::ZeroDiagonal`]): near the
/// previous solution it is as robust as [`PivotPairs::Unbounded`] (the closed-loop lap
/// has no failure with either) and about 8 % cheaper per solve.
pub fn warm_settings(cold: &Settings) -> Settings {
    Settings {
        warm_start_init_point: true,
        pivot_pairs: PivotPairs::ZeroDiagonal,
        mu_init: 1e-4,
        warm_start_bound_push: 1e-6,
        warm_start_bound_frac: 1e-6,
        warm_start_mult_bound_push: WARM_MULT_BOUND_PUSH,
        ..cold.clone()
    }
}

/// The smallest bound multiplier of a warm start ([`warm_settings`]). Re-solving the 319
/// warm steps of a closed-loop lap of the robust NMPC from their recorded states, every
/// value from `1e-10` to `1e-16` takes 1158 to 1162 iterations in all (median 3 per
/// solve), `1e-9` 1233, `1e-8` 1357 and `1e-6` 1330 (median 4); `1e-12` is the middle
/// of that plateau.
pub const WARM_MULT_BOUND_PUSH: f64 = 1e-12;

/// Counts of solve outcomes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StatusCounts {
    /// `Solved`.
    pub solved: usize,
    /// `SolvedToAcceptableLevel`.
    pub acceptable: usize,
    /// Any other status (a failure).
    pub failed: usize,
    /// Total iterations over all solves.
    pub iterations: usize,
}

impl StatusCounts {
    fn record(&mut self, status: Status, iterations: usize) {
        // Saturating: a counter restored from a damaged checkpoint must not stop a run.
        match status {
            Status::Solved => self.solved = self.solved.saturating_add(1),
            Status::SolvedToAcceptableLevel => self.acceptable = self.acceptable.saturating_add(1),
            _ => self.failed = self.failed.saturating_add(1),
        }
        self.iterations = self.iterations.saturating_add(iterations);
    }

    /// Number of solves.
    pub fn total(&self) -> usize {
        self.solved
            .saturating_add(self.acceptable)
            .saturating_add(self.failed)
    }
}

/// The warm-start memory of one of a controller's two NLPs (`V` or `Q`): everything of
/// its workspace that a later solve starts from (see [`MpcController::warm_memory`]).
#[derive(Debug, Clone, PartialEq)]
pub struct WorkspaceMemory {
    /// The warm-start buffer as the last solve left it (empty before the first warm
    /// start).
    pub warm: WarmStart,
    /// Reference index of the last successful solve.
    pub last_success: Option<usize>,
    /// The last successful solution (what warm starts and primal-only retries shift).
    pub last_good: Option<Solution>,
    /// Outcome counts of the solves so far.
    pub counts: StatusCounts,
    /// The solver workspace's memory of earlier solves (degeneracy verdicts).
    pub solver: SolverMemory,
    /// The Ruiz iterate the equilibration of the next final KKT system starts from
    /// (`rnmpc_sens::FinalSystem::equilibration`).
    pub equilibration: Vec<f64>,
}

/// One NLP (a fixed-variable pattern) with its solver workspace and warm start.
#[derive(Debug)]
struct Workspace {
    ocp: RobotOcp,
    solver: Solver,
    cold_settings: Settings,
    warm_settings: Settings,
    warm: WarmStart,
    /// Reference index of the last successful solve (for the shifted warm start).
    last_success: Option<usize>,
    /// A copy of the last successful solution (the solver's own may be a failed one).
    last_good: Option<Solution>,
    counts: StatusCounts,
    /// Buffers of the sensitivities, reused across solves.
    sensitivities: SensitivityWorkspace,
}

impl Workspace {
    fn new(ocp: RobotOcp, settings: &Settings) -> Result<Self, MpcError> {
        let solver = Solver::new(&ocp, settings.clone())?;
        Ok(Self {
            ocp,
            solver,
            cold_settings: settings.clone(),
            warm_settings: warm_settings(settings),
            warm: WarmStart::default(),
            last_success: None,
            last_good: None,
            counts: StatusCounts::default(),
            sensitivities: SensitivityWorkspace::new(),
        })
    }
}

/// The outcome of one MPC solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// How the solve ended.
    pub status: Status,
    /// The optimal value (`V(s)` or `Q(s, a)`).
    pub value: f64,
    /// `u_0*` (equal to `a` for `Q`).
    pub u0: [f64; 2],
    /// Solver iterations.
    pub iterations: usize,
    /// Wall time of the solve [s].
    pub solve_time: f64,
    /// Sensitivities, when requested and the solve succeeded.
    pub sensitivities: Option<SensitivityResult>,
    /// Why sensitivities were requested but are missing (a failed solve or KKT system).
    pub sensitivity_error: Option<String>,
    /// With [`SensitivityOptions::rows`] on a `V` solve: the policy's sensitivities,
    /// `d u_0* / d theta` (`dx_dtheta`, `2 x p`) and `d u_0* / d s` (`dx_drhs`, `2 x 3`:
    /// the initial state is the constant of the rows `x_0 - s = 0`).
    pub policy_sensitivities: Option<RowSensitivity>,
}

/// How a solve is started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// From the OCP's initial guess (the reference window, `Sigma` propagated).
    Cold,
    /// From the previous solution of the same workspace, shifted by one stage when the
    /// reference index advanced by one (cold when there is none).
    Warm,
    /// Like [`Start::Warm`] but primal only, with the cold settings (IPOPT's default
    /// multiplier initialisation and barrier), and from the last successful solution
    /// shifted over up to half a horizon: the retry after failed warm solves.
    WarmPrimal,
}

/// A receding-horizon controller on the figure-eight: `V(s)`, `pi(s)` and `Q(s, a)`.
#[derive(Debug)]
pub struct MpcController {
    reference: FigureEight,
    horizon: usize,
    policy: Workspace,
    action_value: Workspace,
    x_ref: Vec<f64>,
    u_ref: Vec<f64>,
}

impl MpcController {
    /// A controller of `scheme` for the scenario (its `theta`).
    ///
    /// # Errors
    /// [`MpcError`] for options that do not fit.
    pub fn new(scenario: &Scenario, scheme: Scheme, settings: &Settings) -> Result<Self, MpcError> {
        let n = scenario.horizon;
        let policy_ocp = build_ocp(scenario, scheme)?;
        // A copy, not a second build: the construction's sparsity probe is most of a
        // controller's set-up (about 40 ms), and it would find the same patterns.
        let mut q_ocp = policy_ocp.clone();
        // Fix u_0 (at a feasible placeholder) so that the Q workspace has its pattern.
        let lo = scenario.input_bounds.lower;
        q_ocp.set_action(Some(&lo))?;
        Ok(Self {
            reference: scenario.figure_eight(),
            horizon: n,
            policy: Workspace::new(policy_ocp, settings)?,
            action_value: Workspace::new(q_ocp, settings)?,
            x_ref: vec![0.0; (n + 1) * 3],
            u_ref: vec![0.0; n * 2],
        })
    }

    /// Sets `theta` (canonical order) for both `V` and `Q`.
    ///
    /// # Errors
    /// [`MpcError::Ocp`] for a wrong length, non-finite entries or a negative `sigma`.
    pub fn set_theta(&mut self, theta: &[f64]) -> Result<(), MpcError> {
        self.policy.ocp.set_theta(theta)?;
        self.action_value.ocp.set_theta(theta)?;
        Ok(())
    }

    /// The current `theta`.
    pub fn theta(&self) -> &[f64] {
        self.policy.ocp.theta()
    }

    fn fill_window(&mut self, k0: usize) {
        for k in 0..=self.horizon {
            let i = self.reference.index(k0, k);
            self.x_ref[k * 3..k * 3 + 3].copy_from_slice(&self.reference.state(i));
            if k < self.horizon {
                self.u_ref[k * 2..k * 2 + 2].copy_from_slice(&self.reference.input(i));
            }
        }
    }

    /// Solves `V(s)` at reference index `k0`; `pi(s)` is the returned `u0`.
    ///
    /// # Errors
    /// [`MpcError`] for bad data (a failed solve is a [`Status`] in the evaluation).
    pub fn evaluate_v(
        &mut self,
        state: &[f64; 3],
        k0: usize,
        start: Start,
        sensitivities: Option<SensitivityOptions>,
    ) -> Result<Evaluation, MpcError> {
        self.fill_window(k0);
        let w = &mut self.policy;
        w.ocp
            .set_problem(state, &self.x_ref, &self.u_ref)
            .map_err(in_scenario)?;
        // Warm: from the previous solution when it succeeded, shifted by one stage (or as
        // it is at the same k0). After a failure the next solve is cold: a warm start
        // shifted over several stages was measured to chain failures (docs/learning.md).
        let warm_like = matches!(start, Start::Warm | Start::WarmPrimal);
        // A primal retry may shift the last good solution over several stages (up to
        // half a horizon) after failed steps.
        let max_shift = if start == Start::WarmPrimal {
            self.horizon / 2
        } else {
            1
        };
        let warm = match (warm_like, w.last_success, &w.last_good) {
            (true, Some(prev), Some(good)) if prev < k0 && k0 - prev <= max_shift => {
                w.ocp.shifted_warm_start_by(good, k0 - prev, &mut w.warm);
                true
            }
            (true, Some(prev), Some(good)) if prev == k0 => {
                w.warm.copy_from_solution(good);
                true
            }
            _ => false,
        };
        let mode = match (warm, start) {
            (false, _) => Mode::Cold,
            (true, Start::WarmPrimal) => Mode::WarmPrimal,
            (true, _) => Mode::Warm,
        };
        solve_workspace(w, k0, mode, sensitivities)
    }

    /// `V(s)` by the learners' ladder: warm from the previous solution, then primal-only
    /// from the last good one ([`Start::WarmPrimal`], as the closed loop retries), then
    /// [`MpcController::evaluate_one_off`] (a cold start, the continuation in `eps`,
    /// warm solves along the reference). The returned evaluation is the last attempt's.
    ///
    /// # Errors
    /// [`MpcError`] for bad data (a solve failing on every rung is a status).
    pub fn evaluate_v_with_retries(
        &mut self,
        state: &[f64; 3],
        k0: usize,
        sensitivities: Option<SensitivityOptions>,
    ) -> Result<Evaluation, MpcError> {
        let mut e = self.evaluate_v(state, k0, Start::Warm, sensitivities)?;
        if !e.status.is_success() {
            e = self.evaluate_v(state, k0, Start::WarmPrimal, sensitivities)?;
        }
        if !e.status.is_success() {
            e = self.evaluate_one_off(state, k0, None, sensitivities)?;
        }
        Ok(e)
    }

    /// Solves `Q(s, a)` at reference index `k0`. With [`Start::Warm`] it starts from the
    /// last `V` solution at the same `(s, k0)` (the same NLP but for the fixed `u_0`).
    ///
    /// # Errors
    /// [`MpcError`] for bad data or an action outside the input bounds.
    pub fn evaluate_q(
        &mut self,
        state: &[f64; 3],
        k0: usize,
        action: &[f64; 2],
        start: Start,
        sensitivities: Option<SensitivityOptions>,
    ) -> Result<Evaluation, MpcError> {
        self.fill_window(k0);
        let w = &mut self.action_value;
        w.ocp
            .set_problem(state, &self.x_ref, &self.u_ref)
            .map_err(in_scenario)?;
        w.ocp.set_action(Some(action))?;
        let policy_matches =
            self.policy.last_success == Some(k0) && self.policy.ocp.state() == state.as_slice();
        let mode = match (
            &self.policy.last_good,
            start != Start::Cold && policy_matches,
        ) {
            (Some(good), true) => {
                w.warm.copy_from_solution(good);
                let u0 = w.ocp.layout().variables[0].u;
                w.warm.x[u0..u0 + 2].copy_from_slice(action);
                if start == Start::WarmPrimal {
                    Mode::WarmPrimal
                } else {
                    Mode::Warm
                }
            }
            _ => Mode::Cold,
        };
        solve_workspace(w, k0, mode, sensitivities)
    }

    /// A one-off solve of `V(s)` (or `Q(s, a)` with `action`) at reference index `k0`,
    /// with the fallback ladder a failed cold start needs: (1) a cold start; (2) for the
    /// robust scheme, a continuation in the root's `eps` (solves at `1e4 eps` and
    /// `1e2 eps`, each warm-starting the next); (3) warm-started solves along the
    /// reference from `k0 - 10` to `k0 - 1` (the way a closed loop reaches `k0`), then a
    /// warm solve at `(s, k0)`. `Q` is warm-started from the `V` solution at the same
    /// `(s, k0)`. Every solve of the ladder, warm ones included, pivots all unbounded
    /// variables with their rows ([`PivotPairs::Unbounded`]; the warm solves of a
    /// closed loop pair only the zero diagonals). On the robot, 96 of 96 one-off solves
    /// 0.05 to 0.5 m off the reference succeed (`docs/ocp.md`).
    ///
    /// # Errors
    /// [`MpcError`] for bad data. A solve that fails on every rung is returned with its
    /// status.
    pub fn evaluate_one_off(
        &mut self,
        state: &[f64; 3],
        k0: usize,
        action: Option<&[f64; 2]>,
        sensitivities: Option<SensitivityOptions>,
    ) -> Result<Evaluation, MpcError> {
        let pairs = [&mut self.policy, &mut self.action_value]
            .map(|w| std::mem::replace(&mut w.warm_settings.pivot_pairs, PivotPairs::Unbounded));
        let result = self.one_off_ladder(state, k0, action, sensitivities);
        for (w, p) in [&mut self.policy, &mut self.action_value]
            .into_iter()
            .zip(pairs)
        {
            w.warm_settings.pivot_pairs = p;
        }
        result
    }

    fn one_off_ladder(
        &mut self,
        state: &[f64; 3],
        k0: usize,
        action: Option<&[f64; 2]>,
        sensitivities: Option<SensitivityOptions>,
    ) -> Result<Evaluation, MpcError> {
        let v_sens = if action.is_none() {
            sensitivities
        } else {
            None
        };
        let mut v = self.evaluate_v(state, k0, Start::Cold, v_sens)?;
        if !v.status.is_success() && self.policy.ocp.layout().robust() {
            // The problem is set (evaluate_v did it): the continuation in eps.
            match solve_eps_continuation(&mut self.policy, k0, v_sens)? {
                Ok(mut e) => {
                    e.iterations += v.iterations;
                    e.solve_time += v.solve_time;
                    v = e;
                }
                // Counted in the totals of the evaluation that is returned.
                Err((iterations, time)) => {
                    v.iterations += iterations;
                    v.solve_time += time;
                }
            }
        }
        if !v.status.is_success() {
            let mut attempts = (v.iterations, v.solve_time);
            for k in k0.saturating_sub(10)..k0 {
                let state_k = self.reference.state(k);
                let e = self.evaluate_v(&state_k, k, Start::Warm, None)?;
                attempts.0 += e.iterations;
                attempts.1 += e.solve_time;
            }
            v = self.evaluate_v(state, k0, Start::Warm, v_sens)?;
            v.iterations += attempts.0;
            v.solve_time += attempts.1;
        }
        match action {
            None => Ok(v),
            Some(a) => {
                let mut q = self.evaluate_q(state, k0, a, Start::Warm, sensitivities)?;
                if !q.status.is_success() {
                    q = self.evaluate_q(state, k0, a, Start::Cold, sensitivities)?;
                }
                q.iterations += v.iterations;
                q.solve_time += v.solve_time;
                Ok(q)
            }
        }
    }

    /// The warm-start memory of the `V` workspace (`q = false`) or the `Q` workspace
    /// (`q = true`), e.g. for a checkpoint.
    pub fn warm_memory(&self, q: bool) -> WorkspaceMemory {
        let w = if q { &self.action_value } else { &self.policy };
        WorkspaceMemory {
            warm: w.warm.clone(),
            last_success: w.last_success,
            last_good: w.last_good.clone(),
            counts: w.counts.clone(),
            solver: w.solver.memory(),
            equilibration: w.sensitivities.final_system_ref().equilibration(&w.solver),
        }
    }

    /// Puts a [`MpcController::warm_memory`] back into the `V` (`q = false`) or `Q`
    /// workspace of a controller built from the same scenario: its next solves start as
    /// those of the controller the memory came from, bit for bit.
    ///
    /// # Errors
    /// The name of a vector whose length does not fit the NLP, or the solver's error on
    /// its memory; nothing is changed then.
    pub fn restore_warm_memory(&mut self, q: bool, memory: &WorkspaceMemory) -> Result<(), String> {
        let w = if q {
            &mut self.action_value
        } else {
            &mut self.policy
        };
        let (n, m) = (w.ocp.layout().n, w.ocp.layout().m);
        let fits = |what: &str, v: &[f64], len: usize, empty_ok: bool| {
            if v.len() == len || (empty_ok && v.is_empty()) {
                Ok(())
            } else {
                Err(format!(
                    "{what} has length {}, the NLP needs {len}",
                    v.len()
                ))
            }
        };
        let ws = &memory.warm;
        fits("warm.x", &ws.x, n, true)?;
        fits("warm.lambda", &ws.lambda, m, true)?;
        fits("warm.z_l", &ws.z_l, n, true)?;
        fits("warm.z_u", &ws.z_u, n, true)?;
        if let Some(g) = &memory.last_good {
            fits("last_good.x", &g.x, n, false)?;
            fits("last_good.g", &g.g, m, false)?;
            fits("last_good.lambda", &g.lambda, m, false)?;
            fits("last_good.z_l", &g.z_l, n, false)?;
            fits("last_good.z_u", &g.z_u, n, false)?;
        }
        if memory.last_good.is_some() != memory.last_success.is_some() {
            return Err("last_success and last_good must be both present or both absent".into());
        }
        w.sensitivities
            .final_system()
            .restore_equilibration(&w.solver, &memory.equilibration)
            .map_err(|e| format!("solver: {e}"))?;
        w.solver.restore_memory(&memory.solver);
        w.warm.clone_from(&memory.warm);
        w.last_success = memory.last_success;
        w.last_good.clone_from(&memory.last_good);
        w.counts = memory.counts.clone();
        Ok(())
    }

    /// Outcome counts of the `V` solves.
    pub fn policy_counts(&self) -> &StatusCounts {
        &self.policy.counts
    }

    /// Outcome counts of the `Q` solves.
    pub fn q_counts(&self) -> &StatusCounts {
        &self.action_value.counts
    }

    /// The `V` OCP (for its layout and data).
    pub fn ocp(&self) -> &RobotOcp {
        &self.policy.ocp
    }

    /// The last `V` solution.
    pub fn last_policy_solution(&self) -> &Solution {
        self.policy.solver.solution()
    }

    /// The last `Q` solution (`q = true`) or `V` solution.
    pub fn last_q_or_policy(&self, q: bool) -> &Solution {
        if q {
            self.action_value.solver.solution()
        } else {
            self.policy.solver.solution()
        }
    }
}

/// How a workspace's solve starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Cold,
    Warm,
    WarmPrimal,
}

/// The `eps` factors of the continuation rung of [`MpcController::evaluate_one_off`]:
/// the NLP is solved with `1e4 eps`, then with `1e2 eps`, each solve warm-started
/// (primal and dual) from the last, before the NLP itself.
const EPS_CONTINUATION: [f64; 2] = [1e4, 1e2];

/// Tolerance of the continuation's intermediate solves (only their final point matters).
const EPS_CONTINUATION_TOL: f64 = 1e-6;

/// The continuation in `eps` of the guarded root (`docs/ocp.md`, "Cold starts off the
/// reference"): cold at `1e4 eps`, warm at `1e2 eps`, then a warm solve of the NLP itself
/// through [`solve_workspace`]. When an intermediate solve fails, `Err((iterations,
/// time))` of the attempt (no status is counted then); the OCP's `eps` is restored in
/// every case.
fn solve_eps_continuation(
    w: &mut Workspace,
    k0: usize,
    sensitivities: Option<SensitivityOptions>,
) -> Result<Result<Evaluation, (usize, f64)>, MpcError> {
    /// `Ok(true)` when every intermediate solve succeeded; the attempts in `spent`.
    fn steps(w: &mut Workspace, eps: f64, spent: &mut (usize, f64)) -> Result<bool, MpcError> {
        for (i, factor) in EPS_CONTINUATION.into_iter().enumerate() {
            w.ocp.set_sqrt_eps(eps * factor)?;
            let base = if i == 0 {
                &w.cold_settings
            } else {
                &w.warm_settings
            };
            w.solver.set_settings(Settings {
                tol: base.tol.max(EPS_CONTINUATION_TOL),
                final_kkt: false,
                ..base.clone()
            })?;
            let sol = w.solver.solve(&mut w.ocp, (i > 0).then_some(&w.warm))?;
            spent.0 += sol.statistics.iterations;
            spent.1 += sol.statistics.time_total;
            if !sol.status.is_success() {
                return Ok(false);
            }
            w.warm.copy_from_solution(sol);
        }
        Ok(true)
    }
    let eps = w.ocp.config().sqrt_eps;
    let mut spent = (0, 0.0);
    let outcome = steps(w, eps, &mut spent);
    w.ocp.set_sqrt_eps(eps)?;
    if !outcome? {
        return Ok(Err(spent));
    }
    let mut e = solve_workspace(w, k0, Mode::Warm, sensitivities)?;
    e.iterations += spent.0;
    e.solve_time += spent.1;
    Ok(Ok(e))
}

fn solve_workspace(
    w: &mut Workspace,
    k0: usize,
    mode: Mode,
    sensitivities: Option<SensitivityOptions>,
) -> Result<Evaluation, MpcError> {
    let mut settings = if mode == Mode::Warm {
        w.warm_settings.clone()
    } else {
        w.cold_settings.clone()
    };
    // The final KKT system only serves dz*/dtheta (and the exact Hessian): without it
    // the solve saves the Hessian at the final iterate.
    settings.final_kkt = sensitivities.is_some_and(|o| o.needs_final_system());
    w.solver.set_settings(settings)?;
    let sol = w
        .solver
        .solve(&mut w.ocp, (mode != Mode::Cold).then_some(&w.warm))?;
    let (status, value, iterations, solve_time) = (
        sol.status,
        sol.objective,
        sol.statistics.iterations,
        sol.statistics.time_total,
    );
    let u = w.ocp.first_input(&sol.x);
    let u0 = [u[0], u[1]];
    w.counts.record(status, iterations);
    if status.is_success() {
        w.last_success = Some(k0);
        match &mut w.last_good {
            Some(good) => good.clone_from(w.solver.solution()),
            None => w.last_good = Some(w.solver.solution().clone()),
        }
    }
    let (mut sens, mut sens_err, mut rows) = (None, None, None);
    if let Some(options) = sensitivities {
        let mut r = SensitivityResult::default();
        match w
            .sensitivities
            .compute_into(&mut w.solver, &mut w.ocp, options, &mut r)
        {
            Ok(()) => sens = Some(r),
            Err(e) => sens_err = Some(e.to_string()),
        }
        if options.rows && w.ocp.action().is_none() && status.is_success() {
            let l = w.ocp.layout();
            let u0 = l.variables[0].u;
            let variables: Vec<usize> = (u0..u0 + l.nu).collect();
            let initial = l.rows[0].initial;
            let rhs_rows: Vec<usize> = (initial..initial + l.nx).collect();
            let mut out = RowSensitivity::default();
            match w.sensitivities.rows_into(
                &mut w.solver,
                &mut w.ocp,
                &variables,
                &rhs_rows,
                &mut out,
            ) {
                Ok(()) => rows = Some(out),
                Err(e) => sens_err = Some(format!("policy sensitivities: {e}")),
            }
        }
    }
    Ok(Evaluation {
        status,
        value,
        u0,
        iterations,
        solve_time,
        sensitivities: sens,
        sensitivity_error: sens_err,
        policy_sensitivities: rows,
    })
}
