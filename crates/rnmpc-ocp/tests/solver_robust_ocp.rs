//! Cold starts of the robot's robust NMPC NLP (spec sections 2-3, N = 15) along the
//! figure-eight, both barrier strategies, and the final KKT system at a converged point.
//!
//! `ROBUST_DEBUG=<k0>` prints the iteration log of that window (`ROBUST_ADAPTIVE=1` for
//! adaptive mu); `ROBUST_SWEEP=1` prints every window's status and iteration count.

use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_ocp::nlp::{MuStrategy, Settings, Solver, Status};
use rnmpc_ocp::ocp::{FeedbackGain, Margin, OcpConfig, OcpModel, RobustOcp, Scheme};

type RobotOcp =
    RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles>;

const HORIZON: usize = 15;
const TS: f64 = 0.2;

/// The spec's figure-eight reference at time `t`: `[px, py, psi]` and `[v, omega]`.
fn reference(t: f64) -> ([f64; 3], [f64; 2]) {
    let w = 2.0 * std::f64::consts::PI / 64.0;
    let px = -1.0 + 4.0 * (w * t).sin();
    let py = 2.0 + 1.5 * (2.0 * w * t).sin();
    let dpx = 4.0 * w * (w * t).cos();
    let dpy = 3.0 * w * (2.0 * w * t).cos();
    let ddpx = -4.0 * w * w * (w * t).sin();
    let ddpy = -6.0 * w * w * (2.0 * w * t).sin();
    let mut psi = dpy.atan2(dpx);
    if psi > std::f64::consts::FRAC_PI_2 {
        psi -= 2.0 * std::f64::consts::PI;
    }
    let v2 = dpx * dpx + dpy * dpy;
    let omega = (dpx * ddpy - dpy * ddpx) / v2;
    ([px, py, psi], [v2.sqrt(), omega])
}

fn robot_ocp(scheme: Scheme) -> RobotOcp {
    let model = OcpModel {
        dynamics: DisturbedUnicycle::new(TS),
        stage_cost: QuadraticTracking {
            state_weights: vec![10.0, 10.0, 1.0],
            input_weights: vec![1.0, 1.0],
        },
        terminal_cost: QuadraticTerminal {
            weights: vec![10.0, 10.0, 1.0],
        },
        constraints: EllipticObstacles {
            obstacles: vec![
                EllipticObstacle {
                    center: [3.26, 2.0],
                    radii: [0.25, 0.6],
                },
                EllipticObstacle {
                    center: [-5.24, 2.1],
                    radii: [0.22, 0.5],
                },
                EllipticObstacle {
                    center: [1.83, 3.6],
                    radii: [0.5, 0.25],
                },
            ],
        },
    };
    let config = OcpConfig {
        horizon: HORIZON,
        scheme,
        margin: Margin::Paper,
        sqrt_eps: 1e-8,
        discount: 0.99,
        slack_weights: vec![100.0; 3],
        terminal_slack_weights: vec![100.0; 3],
        input_lower: vec![0.0, -1.0],
        input_upper: vec![1.0, 1.0],
        feedback: FeedbackGain::Lqr {
            state_weights: vec![10.0, 10.0, 1.0],
            input_weights: vec![1.0, 1.0],
            terminal_weights: vec![10.0, 10.0, 1.0],
        },
    };
    let mut ocp = RobustOcp::new(model, config).unwrap();
    let tl = ocp.layout().theta;
    let mut theta = vec![0.0; tl.len()];
    if scheme == Scheme::Robust {
        theta[tl.lambda()..tl.lambda() + 6].copy_from_slice(&[0.04, 0.0, 0.0, 0.16, 0.0, 0.16]);
        for k in 1..=HORIZON {
            theta[tl.sigma(k)] = 2.65;
        }
    }
    ocp.set_theta(&theta).unwrap();
    ocp
}

/// Sets the window starting at reference index `k0`, the state being the reference's.
fn set_window(ocp: &mut RobotOcp, k0: usize) {
    let mut x_ref = Vec::with_capacity(3 * (HORIZON + 1));
    let mut u_ref = Vec::with_capacity(2 * HORIZON);
    for j in 0..=HORIZON {
        let (x, u) = reference((k0 + j) as f64 * TS);
        x_ref.extend_from_slice(&x);
        if j < HORIZON {
            u_ref.extend_from_slice(&u);
        }
    }
    let state = x_ref[..3].to_vec();
    ocp.set_problem(&state, &x_ref, &u_ref).unwrap();
}

fn settings(strategy: MuStrategy) -> Settings {
    Settings {
        tol: 1e-8,
        mu_strategy: strategy,
        ..Settings::default()
    }
}

/// Cold-solves every 8th window of the lap; returns the windows that failed.
fn sweep(scheme: Scheme, strategy: MuStrategy) -> (Vec<(usize, Status)>, usize) {
    let print = std::env::var("ROBUST_SWEEP").is_ok();
    let mut ocp = robot_ocp(scheme);
    set_window(&mut ocp, 0);
    let mut solver = Solver::new(&ocp, settings(strategy)).unwrap();
    let mut failures = Vec::new();
    let mut iterations = 0;
    for k0 in (0..320).step_by(8) {
        set_window(&mut ocp, k0);
        let sol = solver.solve(&mut ocp, None).unwrap();
        iterations += sol.statistics.iterations;
        if print {
            eprintln!(
                "{scheme:?} {strategy:?} k0 {k0:3}: {:?} in {} iterations ({} restoration)",
                sol.status, sol.statistics.iterations, sol.statistics.restoration_iterations
            );
        }
        if !sol.status.is_success() {
            failures.push((k0, sol.status));
        }
    }
    (failures, iterations)
}

#[test]
fn debug_log() {
    let Ok(k0) = std::env::var("ROBUST_DEBUG") else {
        return;
    };
    let k0: usize = k0.parse().expect("ROBUST_DEBUG=<k0>");
    let strategy = if std::env::var("ROBUST_ADAPTIVE").is_ok() {
        MuStrategy::Adaptive
    } else {
        MuStrategy::Monotone
    };
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, k0);
    let mut s = settings(strategy);
    s.print_level = 5;
    let mut solver = Solver::new(&ocp, s).unwrap();
    solver.set_log_writer(Some(Box::new(std::io::stderr())));
    let sol = solver.solve(&mut ocp, None).unwrap();
    eprintln!("{:?} {:?}", sol.status, sol.statistics);
}

#[test]
fn nominal_cold_starts_all_solve() {
    let (failures, _) = sweep(Scheme::Nominal, MuStrategy::Monotone);
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn robust_cold_starts_monotone() {
    let (failures, iterations) = sweep(Scheme::Robust, MuStrategy::Monotone);
    eprintln!("monotone: failures {failures:?}, {iterations} iterations");
    assert!(failures.len() <= 8, "{failures:?}");
}

#[test]
fn robust_cold_starts_adaptive() {
    let (failures, iterations) = sweep(Scheme::Robust, MuStrategy::Adaptive);
    eprintln!("adaptive: failures {failures:?}, {iterations} iterations");
    assert!(failures.len() <= 8, "{failures:?}");
}
