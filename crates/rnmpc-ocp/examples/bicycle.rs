//! A second system through the robust OCP: a kinematic bicycle with four states
//! `(px, py, psi, v)`, two inputs `(a, delta)` (acceleration, steering angle) and two
//! disturbances `(d_v, d_psi)`, discretised by explicit Euler with `Ts = 0.1`:
//!
//! ```text
//!   px+  = px  + Ts (v + d_v) cos psi,       py+ = py + Ts (v + d_v) sin psi,
//!   psi+ = psi + Ts (v / L) tan delta + Ts d_psi,   v+ = v + Ts a,      L = 0.5,
//! ```
//!
//! tracking a straight line at 1 m/s past an elliptic obstacle that reaches into the
//! path (the nonlinear state constraint `1 - ((px - cx)/rx)^2 - ((py - cy)/ry)^2 <= 0`,
//! tightened by the covariance ellipsoid). Its dimensions differ from the robot's, so the
//! transcription's run-time-dimension kernels and the model's AD derivatives serve it;
//! nothing in `rnmpc-ocp` is specific to it.
//!
//! The program builds the robust OCP (`N = 12`, LQR feedback, `Lambda = diag(0.01^2,
//! 0.05^2)`, `sigma_k = 1`), solves `V(theta)`, and checks the gradient in `theta`
//! (`RobustOcp::parameter_derivatives_into`, `dL/dtheta` at the primal-dual solution, by
//! the envelope theorem `dV/dtheta`) against central differences of re-solved problems
//! for entries of each of `M`, `dbar`, `Lambda` and `sigma`. It exits with status 1 when
//! a solve fails or an entry disagrees by more than `1e-4` (relative to `max(1, |g|)`).
//!
//! ```text
//! cargo run --release -p rnmpc-ocp --example bicycle
//! ```

use std::process::ExitCode;

use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::{Dims, Dynamics, Scalar};
use rnmpc_ocp::nlp::{MuStrategy, PivotPairs, Settings, Solver};
use rnmpc_ocp::ocp::{
    FeedbackGain, Margin, OcpConfig, OcpModel, RobustOcp, Scheme, ThetaDerivativesMut,
};

const TS: f64 = 0.1;
const WHEELBASE: f64 = 0.5;
const HORIZON: usize = 12;

/// The kinematic bicycle (explicit Euler), derivatives by the model traits' AD defaults.
#[derive(Debug, Clone, Copy)]
struct Bicycle;

impl Dynamics for Bicycle {
    fn dims(&self) -> Dims {
        Dims {
            nx: 4,
            nu: 2,
            nd: 2,
        }
    }

    fn next_state<S: Scalar>(&self, x: &[S], u: &[S], d: &[S], x_next: &mut [S]) {
        let ts = S::cst(TS);
        let speed = x[3] + d[0];
        x_next[0] = x[0] + ts * speed * x[2].cos();
        x_next[1] = x[1] + ts * speed * x[2].sin();
        x_next[2] = x[2] + ts * (x[3] / S::cst(WHEELBASE)) * u[1].tan() + ts * d[1];
        x_next[3] = x[3] + ts * u[0];
    }
}

type BicycleOcp = RobustOcp<Bicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles>;

fn build() -> BicycleOcp {
    let state_weights = vec![10.0, 10.0, 1.0, 1.0];
    let input_weights = vec![0.1, 0.1];
    let model = OcpModel {
        dynamics: Bicycle,
        stage_cost: QuadraticTracking {
            state_weights: state_weights.clone(),
            input_weights: input_weights.clone(),
        },
        terminal_cost: QuadraticTerminal {
            weights: state_weights.clone(),
        },
        constraints: EllipticObstacles {
            obstacles: vec![EllipticObstacle {
                center: [0.7, -0.05],
                radii: [0.2, 0.15],
            }],
        },
    };
    let config = OcpConfig {
        horizon: HORIZON,
        scheme: Scheme::Robust,
        margin: Margin::Paper,
        sqrt_eps: 1e-8,
        discount: 0.99,
        slack_weights: vec![100.0],
        terminal_slack_weights: vec![100.0],
        input_lower: vec![-2.0, -0.5],
        input_upper: vec![2.0, 0.5],
        feedback: FeedbackGain::Lqr {
            state_weights: state_weights.clone(),
            input_weights,
            terminal_weights: state_weights,
        },
    };
    let mut ocp = RobustOcp::new(model, config).expect("a valid OCP");
    let tl = ocp.layout().theta;
    let mut theta = vec![0.0; tl.len()];
    // Lambda = diag(0.01^2, 0.05^2): the packed upper triangle (11, 12, 22).
    theta[tl.lambda()] = 1e-4;
    theta[tl.lambda() + 2] = 2.5e-3;
    for k in 1..=HORIZON {
        theta[tl.sigma(k)] = 1.0;
    }
    ocp.set_theta(&theta).expect("a valid theta");
    // A straight line along x at 1 m/s, the bicycle starting on it.
    let x_ref: Vec<f64> = (0..=HORIZON)
        .flat_map(|k| [k as f64 * TS, 0.0, 0.0, 1.0])
        .collect();
    let u_ref = vec![0.0; 2 * HORIZON];
    ocp.set_problem(&[0.0, 0.0, 0.0, 1.0], &x_ref, &u_ref)
        .expect("finite data");
    ocp
}

/// The robot's cold-solve settings (adaptive barrier, every unbounded variable pivoted
/// with its row), at a tight tolerance for the finite differences.
fn settings() -> Settings {
    Settings {
        tol: 1e-10,
        mu_strategy: MuStrategy::Adaptive,
        pivot_pairs: PivotPairs::Unbounded,
        ..Settings::default()
    }
}

/// `V` at `theta`, by a cold solve; `None` if it does not converge.
fn value(ocp: &mut BicycleOcp, solver: &mut Solver, theta: &[f64]) -> Option<f64> {
    ocp.set_theta(theta).ok()?;
    let sol = solver.solve(ocp, None).ok()?;
    sol.status.is_success().then_some(sol.objective)
}

fn main() -> ExitCode {
    let mut ocp = build();
    let mut solver = Solver::new(&ocp, settings()).expect("a valid NLP");
    let theta = ocp.theta().to_vec();
    let sol = solver
        .solve(&mut ocp, None)
        .expect("the solve runs")
        .clone();
    if !sol.status.is_success() {
        eprintln!("the nominal solve failed: {:?}", sol.status);
        return ExitCode::FAILURE;
    }
    let layout = ocp.layout().clone();
    // The nominal path's closest approach to the obstacle: max_k h(p_k).
    let closest = (0..=HORIZON)
        .map(|k| {
            let p = layout.state(&sol.x, k);
            1.0 - ((p[0] - 0.7) / 0.2).powi(2) - ((p[1] + 0.05) / 0.15).powi(2)
        })
        .fold(f64::NEG_INFINITY, f64::max);
    println!(
        "bicycle robust OCP: {} variables, {} constraints; V = {:.8} in {} iterations \
         ({:?}); max_k h(p_k) = {closest:.3} (the margin keeps the path off the ellipse)",
        sol.x.len(),
        sol.g.len(),
        sol.objective,
        sol.statistics.iterations,
        sol.status
    );
    let tl = layout.theta;
    let mut gradient = vec![0.0; tl.len()];
    let (mut mixed, mut rows) = (Vec::new(), Vec::new());
    ocp.parameter_derivatives_into(
        &sol.x,
        &sol.lambda,
        false,
        ThetaDerivativesMut {
            gradient: &mut gradient,
            hessian: &mut [],
            mixed: &mut mixed,
            constraints: &mut rows,
        },
    );
    let entries = [
        ("M_11", tl.m()),
        ("M_44", tl.m() + 15),
        ("dbar_0[v]", tl.dbar(0)),
        ("dbar_3[psi]", tl.dbar(3) + 1),
        ("Lambda_11", tl.lambda()),
        ("Lambda_22", tl.lambda() + 2),
        ("sigma_7", tl.sigma(7)),
        ("sigma_8", tl.sigma(8)),
    ];
    let step = 1e-5;
    let mut worst = 0.0f64;
    for (name, i) in entries {
        let mut plus = theta.clone();
        plus[i] += step;
        let mut minus = theta.clone();
        minus[i] -= step;
        let (Some(vp), Some(vm)) = (
            value(&mut ocp, &mut solver, &plus),
            value(&mut ocp, &mut solver, &minus),
        ) else {
            eprintln!("{name}: a perturbed solve failed");
            return ExitCode::FAILURE;
        };
        let fd = (vp - vm) / (2.0 * step);
        let err = (gradient[i] - fd).abs() / gradient[i].abs().max(1.0);
        worst = worst.max(err);
        println!(
            "{name:>12}: dV/dtheta {:+.8e}, central difference {fd:+.8e}, error {err:.1e}",
            gradient[i]
        );
    }
    if worst > 1e-4 {
        eprintln!("the gradient disagrees with the finite differences (worst {worst:.1e})");
        return ExitCode::FAILURE;
    }
    println!("gradient checked: worst relative error {worst:.1e}");
    ExitCode::SUCCESS
}
