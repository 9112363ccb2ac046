//! The robot's NMPC schemes as closed-loop controllers: the OCP of `rnmpc-ocp` built from
//! a [`Scenario`], fed with the figure-eight's reference window at every call, solved by
//! the interior-point solver with warm starts from the shifted previous solution.
//!
//! Two solver workspaces are kept per controller because `V(s)` (free `u_0`) and
//! `Q(s, a)` (fixed `u_0`) have different fixed-variable sets, hence different KKT
//! structures.

use rnmpc_model::obstacles::EllipticObstacles;
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_ocp::nlp::{Settings, Solution, Solver, SolverError, Status, WarmStart};
use rnmpc_ocp::ocp::{FeedbackGain, Margin, OcpConfig, OcpError, OcpModel, RobustOcp, Scheme};
use wmr_sim::Scenario;
use wmr_sim::reference::FigureEight;
use wmr_sim::scenario::{Feedback, Margin as ScenarioMargin};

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
    let feedback = match &scenario.robust.feedback {
        Feedback::Lqr => FeedbackGain::Lqr {
            state_weights: scenario.cost.state_weights.to_vec(),
            input_weights: scenario.cost.input_weights.to_vec(),
            terminal_weights: scenario.cost.terminal_weights.to_vec(),
        },
        Feedback::Constant(k) => FeedbackGain::Constant(k.to_vec()),
        Feedback::Zero => FeedbackGain::Zero,
    };
    let config = OcpConfig {
        horizon: scenario.horizon,
        scheme,
        margin: match scenario.robust.margin {
            ScenarioMargin::Paper => Margin::Paper,
            ScenarioMargin::Radius => Margin::Radius,
        },
        sqrt_eps: scenario.robust.sqrt_eps,
        discount: scenario.cost.discount,
        slack_weights: scenario.cost.slack_weights.clone(),
        terminal_slack_weights: scenario.cost.terminal_slack_weights.clone(),
        input_lower: scenario.input_bounds.lower.to_vec(),
        input_upper: scenario.input_bounds.upper.to_vec(),
        feedback,
    };
    let mut ocp = RobustOcp::new(model, config)?;
    ocp.set_theta(&scenario.theta.to_canonical())?;
    Ok(ocp)
}

/// Solver settings for closed-loop MPC: IPOPT's defaults with the adaptive barrier
/// update and a tight tolerance (the value is good to about 1e-8 relative).
pub fn closed_loop_settings() -> Settings {
    Settings {
        tol: 1e-8,
        ..Settings::default()
    }
}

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
    fn record(&mut self, solution: &Solution) {
        match solution.status {
            Status::Solved => self.solved += 1,
            Status::SolvedToAcceptableLevel => self.acceptable += 1,
            _ => self.failed += 1,
        }
        self.iterations += solution.statistics.iterations;
    }

    /// Number of solves.
    pub fn total(&self) -> usize {
        self.solved + self.acceptable + self.failed
    }
}

/// One NLP (a fixed-variable pattern) with its solver workspace and warm start.
#[derive(Debug)]
struct Workspace {
    ocp: RobotOcp,
    solver: Solver,
    warm: WarmStart,
    has_warm: bool,
}

impl Workspace {
    fn new(ocp: RobotOcp, settings: &Settings) -> Result<Self, MpcError> {
        let solver = Solver::new(&ocp, settings.clone())?;
        Ok(Self {
            ocp,
            solver,
            warm: WarmStart::default(),
            has_warm: false,
        })
    }
}

/// A receding-horizon controller on the figure-eight.
#[derive(Debug)]
pub struct MpcController {
    reference: FigureEight,
    horizon: usize,
    policy: Workspace,
    counts: StatusCounts,
    x_ref: Vec<f64>,
    u_ref: Vec<f64>,
    last_k0: Option<usize>,
}

impl MpcController {
    /// A controller of `scheme` for the scenario.
    ///
    /// # Errors
    /// [`MpcError`] for options that do not fit.
    pub fn new(scenario: &Scenario, scheme: Scheme, settings: &Settings) -> Result<Self, MpcError> {
        let ocp = build_ocp(scenario, scheme)?;
        let n = scenario.horizon;
        Ok(Self {
            reference: scenario.figure_eight(),
            horizon: n,
            policy: Workspace::new(ocp, settings)?,
            counts: StatusCounts::default(),
            x_ref: vec![0.0; (n + 1) * 3],
            u_ref: vec![0.0; n * 2],
            last_k0: None,
        })
    }

    fn fill_window(&mut self, k0: usize) {
        for k in 0..=self.horizon {
            self.x_ref[k * 3..k * 3 + 3].copy_from_slice(&self.reference.state(k0 + k));
            if k < self.horizon {
                self.u_ref[k * 2..k * 2 + 2].copy_from_slice(&self.reference.input(k0 + k));
            }
        }
    }

    /// Solves `V(s)` at reference index `k0` and returns the solution (`pi(s)` is its
    /// first input, see [`MpcController::first_input`]). Warm-starts from the shifted
    /// previous solution when the previous call was at `k0 - 1` and succeeded.
    ///
    /// # Errors
    /// [`MpcError`] for bad data; a failed solve is a [`Status`] in the solution.
    pub fn solve(&mut self, state: &[f64; 3], k0: usize) -> Result<&Solution, MpcError> {
        self.fill_window(k0);
        let w = &mut self.policy;
        w.ocp.set_problem(state, &self.x_ref, &self.u_ref)?;
        let warm = if w.has_warm && self.last_k0 == Some(k0.wrapping_sub(1)) {
            let prev = w.solver.solution().clone();
            w.ocp.shifted_warm_start(&prev, &mut w.warm);
            Some(&w.warm)
        } else {
            None
        };
        let sol = w.solver.solve(&mut w.ocp, warm)?;
        self.counts.record(sol);
        w.has_warm = sol.status.is_success();
        self.last_k0 = Some(k0);
        Ok(w.solver.solution())
    }

    /// `u_0` of a solution.
    pub fn first_input(&self, solution: &Solution) -> [f64; 2] {
        let u = self.policy.ocp.first_input(&solution.x);
        [u[0], u[1]]
    }

    /// Outcome counts so far.
    pub fn counts(&self) -> &StatusCounts {
        &self.counts
    }

    /// The OCP (for its layout and data).
    pub fn ocp(&self) -> &RobotOcp {
        &self.policy.ocp
    }
}
