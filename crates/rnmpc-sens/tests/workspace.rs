//! The sensitivity workspace on the robot's robust NMPC (`N = 15`): a reused workspace
//! gives exactly the one-off `compute`, does not allocate in a warm call, the gradient-only
//! call matches the full one, the solver's factorisation agrees with the independent
//! equilibrated LU of `kkt::OwnKkt` (the fallback), and the exact Hessian by the Schur
//! complement (no `dz*/dtheta`) agrees with the one assembled from `dz*/dtheta`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_ocp::nlp::{Settings, Solver};
use rnmpc_ocp::ocp::{FeedbackGain, Margin, OcpConfig, OcpModel, RobustOcp, Scheme};
use rnmpc_sens::{KktSource, SensitivityOptions, SensitivityResult, SensitivityWorkspace, compute};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

type RobotOcp =
    RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles>;

const HORIZON: usize = 15;
const TS: f64 = 0.2;

/// The figure-eight at time `t`: `[px, py, psi]`, `[v, omega]`.
fn reference(t: f64) -> ([f64; 3], [f64; 2]) {
    let w = 2.0 * std::f64::consts::PI / 64.0;
    let (dpx, dpy) = (4.0 * w * (w * t).cos(), 3.0 * w * (2.0 * w * t).cos());
    let (ddpx, ddpy) = (
        -4.0 * w * w * (w * t).sin(),
        -6.0 * w * w * (2.0 * w * t).sin(),
    );
    let mut psi = dpy.atan2(dpx);
    if psi > std::f64::consts::FRAC_PI_2 {
        psi -= 2.0 * std::f64::consts::PI;
    }
    let v2 = dpx * dpx + dpy * dpy;
    let x = [
        -1.0 + 4.0 * (w * t).sin(),
        2.0 + 1.5 * (2.0 * w * t).sin(),
        psi,
    ];
    (x, [v2.sqrt(), (dpx * ddpy - dpy * ddpx) / v2])
}

fn robot(k0: usize) -> RobotOcp {
    let obstacle = |center, radii| EllipticObstacle { center, radii };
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
                obstacle([3.26, 2.0], [0.25, 0.6]),
                obstacle([-5.24, 2.1], [0.22, 0.5]),
                obstacle([1.83, 3.6], [0.5, 0.25]),
            ],
        },
    };
    let config = OcpConfig {
        horizon: HORIZON,
        scheme: Scheme::Robust,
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
    theta[tl.lambda()..tl.lambda() + 6].copy_from_slice(&[0.04, 0.0, 0.0, 0.16, 0.0, 0.16]);
    for k in 1..=HORIZON {
        theta[tl.sigma(k)] = 2.65;
    }
    ocp.set_theta(&theta).unwrap();
    let (mut x_ref, mut u_ref) = (Vec::new(), Vec::new());
    for j in 0..=HORIZON {
        let (x, u) = reference((k0 + j) as f64 * TS);
        x_ref.extend_from_slice(&x);
        if j < HORIZON {
            u_ref.extend_from_slice(&u);
        }
    }
    let state = x_ref[..3].to_vec();
    ocp.set_problem(&state, &x_ref, &u_ref).unwrap();
    ocp
}

fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// The allocations of one `compute_into` call.
fn warm_allocations(
    workspace: &mut SensitivityWorkspace,
    solver: &mut Solver,
    ocp: &mut RobotOcp,
    options: SensitivityOptions,
    result: &mut SensitivityResult,
) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    workspace
        .compute_into(solver, ocp, options, result)
        .unwrap();
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn workspace_matches_compute_and_the_fallback() {
    let all = SensitivityOptions::default();
    let mut workspace = SensitivityWorkspace::new();
    let mut result = SensitivityResult::default();
    for k0 in [0, 16] {
        let mut ocp = robot(k0);
        let settings = Settings {
            tol: 1e-10,
            ..Settings::default()
        };
        let mut solver = Solver::new(&ocp, settings).unwrap();
        assert!(solver.solve(&mut ocp, None).unwrap().status.is_success());
        let one_off = compute(&mut solver, &mut ocp, all).unwrap();
        assert_eq!(one_off.kkt_source, KktSource::Solver);
        assert!(one_off.kkt_residual <= 1e-10, "{}", one_off.kkt_residual);
        workspace
            .compute_into(&mut solver, &mut ocp, all, &mut result)
            .unwrap();
        assert_eq!(result, one_off);
        // A warm call (same structure, buffers sized) allocates nothing.
        let allocated = warm_allocations(&mut workspace, &mut solver, &mut ocp, all, &mut result);
        assert_eq!(
            allocated, 0,
            "k0 {k0}: a warm call allocated {allocated} times"
        );
        // The gradient alone is the full call's gradient.
        let gradient = compute(&mut solver, &mut ocp, SensitivityOptions::GRADIENT).unwrap();
        assert!(max_rel(&gradient.gradient, &one_off.gradient) < 1e-14);
        assert!(gradient.exact_hessian.is_empty() && gradient.dx_dtheta.is_empty());
        // The independent LU of the fallback (its D_g comes from the constraint values,
        // not from the solver's slacks; measured agreement about 1e-13).
        let mut own = SensitivityWorkspace::new();
        own.set_kkt_source(KktSource::Equilibrated);
        let mut lu = SensitivityResult::default();
        own.compute_into(&mut solver, &mut ocp, all, &mut lu)
            .unwrap();
        assert_eq!(lu.kkt_source, KktSource::Equilibrated);
        let (dh, dg) = (
            max_rel(&lu.exact_hessian, &one_off.exact_hessian),
            max_rel(&lu.gradient, &one_off.gradient),
        );
        eprintln!("k0 {k0}: fallback vs solver: exact Hessian {dh:.1e}, gradient {dg:.1e}");
        assert!(dg == 0.0, "{dg}");
        assert!(dh < 1e-10, "{dh}");
        // The Hessian without dz*/dtheta (the Schur complement of the final system) at
        // the same solution: the one assembled from dz*/dtheta, to rounding, exactly
        // symmetric, and a warm call allocates nothing either.
        let hessian = SensitivityOptions::HESSIAN;
        let schur = compute(&mut solver, &mut ocp, hessian).unwrap();
        assert_eq!(schur.kkt_source, KktSource::Solver);
        assert!(schur.schur_complement);
        assert!(schur.kkt_residual <= 1e-10, "{}", schur.kkt_residual);
        assert!(schur.dx_dtheta.is_empty() && schur.dlambda_dtheta.is_empty());
        assert_eq!(schur.gradient, one_off.gradient);
        assert_eq!(schur.paper_hessian, one_off.paper_hessian);
        let ds = max_rel(&schur.exact_hessian, &one_off.exact_hessian);
        eprintln!("k0 {k0}: Schur complement vs dz*/dtheta: exact Hessian {ds:.1e}");
        assert!(ds < 1e-12, "{ds}");
        let p = schur.gradient.len();
        for a in 0..p {
            for b in 0..a {
                assert_eq!(
                    schur.exact_hessian[a * p + b],
                    schur.exact_hessian[b * p + a]
                );
            }
        }
        workspace
            .compute_into(&mut solver, &mut ocp, hessian, &mut result)
            .unwrap();
        let allocated =
            warm_allocations(&mut workspace, &mut solver, &mut ocp, hessian, &mut result);
        assert_eq!(
            allocated, 0,
            "k0 {k0}: a warm Hessian call allocated {allocated} times"
        );
        assert_eq!(result, schur);
    }
}
