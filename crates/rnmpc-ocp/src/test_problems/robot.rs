//! The robot's robust NMPC NLP (the shipped scenario's data, `N = 15`) along the
//! figure-eight reference: a test problem of the OCP transcription with the robot's
//! dimensions, for the cold-start tests and the cold-start lab
//! (`examples/robust_cold_starts.rs`).

use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;

use crate::ocp::{FeedbackGain, Margin, OcpConfig, OcpModel, RobustOcp, Scheme};

/// The robot's OCP: the disturbed unicycle, quadratic tracking, elliptic obstacles.
pub type RobotOcp =
    RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles>;

/// The horizon of the robot's OCP.
pub const HORIZON: usize = 15;
/// The sampling time (s).
pub const TS: f64 = 0.2;

/// The spec's figure-eight reference at time `t`: `[px, py, psi]` and `[v, omega]`.
pub fn reference(t: f64) -> ([f64; 3], [f64; 2]) {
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

/// The robust (or nominal) OCP of the robot with the paper's initial theta.
///
/// # Panics
/// Never: the data are the shipped scenario's.
pub fn robot_ocp(scheme: Scheme) -> RobotOcp {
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
///
/// # Panics
/// Never: the reference is finite.
pub fn set_window(ocp: &mut RobotOcp, k0: usize) {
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
