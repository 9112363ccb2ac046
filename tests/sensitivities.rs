//! Sensitivities of the robust NMPC against central finite differences of re-solved
//! problems: `dV/dtheta`, `dQ/dtheta`, `dpi/dtheta` and the exact Hessian (with
//! `dz*/dtheta`, and alone: by the Schur complement, or by the columns where the factor
//! grows).
//!
//! Errors are relative: `|fd - s| / (1 + max |grad|)` for the gradient, `|fd - s| / (1 + |s|)`
//! for `dpi/dtheta` and the Hessian (whose finite differences are of the computed
//! gradients). The re-solves are warm-started at `tol = 1e-10` with a step of `1e-4`
//! (relative); the finite differences themselves carry about 1e-6 of noise in the
//! policy, which sets the `dpi` and Hessian tolerances. Measured worst errors are printed
//! (`--nocapture`) and recorded in `docs/sensitivities.md`.

use rl_rnmpc::Scenario;
use rl_rnmpc::mpc::{Evaluation, MpcController, Start};
use rnmpc_ocp::nlp::Settings;
use rnmpc_ocp::ocp::Scheme;
use rnmpc_sens::SensitivityOptions;

/// A fixed final barrier (`mu_target`): the solution is then a smooth function of
/// `theta`, its implicit-function derivatives are exact, and finite differences of
/// re-solved problems are limited by the solve tolerance only.
fn tight() -> Settings {
    Settings {
        tol: 1e-10,
        mu_target: 0.0,
        ..Settings::default()
    }
}

/// The central finite-difference step in `theta`.
fn fd_step() -> f64 {
    1e-4
}

struct Case {
    name: &'static str,
    state: [f64; 3],
    k0: usize,
    theta: Vec<f64>,
    action: Option<[f64; 2]>,
}

fn eval(c: &mut MpcController, case: &Case, theta: &[f64], sens: bool) -> Evaluation {
    eval_with(c, case, theta, sens.then(SensitivityOptions::default))
}

fn eval_with(
    c: &mut MpcController,
    case: &Case,
    theta: &[f64],
    opts: Option<SensitivityOptions>,
) -> Evaluation {
    c.set_theta(theta).unwrap();
    // Warm: from the previous solve at the same (s, k0) (the base case or a neighbouring
    // theta), as in closed loop.
    if case.action.is_some() {
        let v = c
            .evaluate_v(&case.state, case.k0, Start::Warm, None)
            .unwrap();
        assert!(
            v.status.is_success(),
            "{}: V before Q: {:?}",
            case.name,
            v.status
        );
    }
    let e = match case.action {
        None => c
            .evaluate_v(&case.state, case.k0, Start::Warm, opts)
            .unwrap(),
        Some(a) => c
            .evaluate_q(&case.state, case.k0, &a, Start::Warm, opts)
            .unwrap(),
    };
    assert!(e.status.is_success(), "{}: {:?}", case.name, e.status);
    e
}

/// What [`report`] measured: the active tightened rows, the sensitivities with
/// `dz*/dtheta` and those of the Hessian alone.
struct Report {
    active: Vec<(usize, usize)>,
    full: rnmpc_sens::SensitivityResult,
    hessian_only: rnmpc_sens::SensitivityResult,
}

fn report(case: &Case, scenario: &Scenario) -> Report {
    let mut c = MpcController::new(scenario, Scheme::Robust, &tight()).unwrap();
    // Reach the case as a closed loop would: a cold solve some steps back, then
    // warm-started solves along the reference with the closed loop's retries (cold
    // starts near the obstacles can fail, docs/ocp.md; start further back when one
    // does).
    c.set_theta(&case.theta).unwrap();
    let reference = scenario.figure_eight();
    let primed = [10, 20, 30, 40].into_iter().any(|back| {
        (case.k0.saturating_sub(back)..case.k0).all(|k| {
            let start = if k + back == case.k0 {
                Start::Cold
            } else {
                Start::Warm
            };
            let state = reference.state(k);
            let e = match start {
                Start::Cold => c.evaluate_v(&state, k, start, None),
                // A failed warm solve is retried as the closed loop retries it.
                _ => c.evaluate_v_with_retries(&state, k, None),
            };
            e.unwrap().status.is_success()
        })
    });
    assert!(
        primed,
        "{}: no warm-started path to k0 = {}",
        case.name, case.k0
    );
    let base = eval(&mut c, case, &case.theta, true);
    let s = base
        .sensitivities
        .clone()
        .unwrap_or_else(|| panic!("{:?}", base.sensitivity_error));
    let p = case.theta.len();
    // The exact Hessian without dz*/dtheta (the Schur complement of the final KKT
    // system, what the learner asks for) is the one assembled from dz*/dtheta, up to the
    // re-solve's own difference (the same solve warm-started again; both paths at one
    // solution agree to 1e-13, crates/rnmpc-sens/tests/workspace.rs); the finite
    // differences below then check both.
    let schur = eval_with(&mut c, case, &case.theta, Some(SensitivityOptions::HESSIAN))
        .sensitivities
        .unwrap();
    assert!(schur.dx_dtheta.is_empty() && schur.dlambda_dtheta.is_empty());
    let mut worst_schur = 0.0f64;
    for a in 0..p {
        for b in 0..p {
            let (x, y) = (s.exact_hessian[a * p + b], schur.exact_hessian[a * p + b]);
            worst_schur = worst_schur.max((x - y).abs() / (1.0 + x.abs()));
            assert_eq!(y, schur.exact_hessian[b * p + a], "{}: symmetry", case.name);
        }
    }
    eprintln!(
        "{}: Hessian without dz against dz: {worst_schur:.1e} ({}, {:?}, backward error {:.1e})",
        case.name,
        if schur.schur_complement {
            "Schur complement"
        } else {
            "columns"
        },
        schur.kkt_source,
        schur.kkt_residual
    );
    assert!(
        worst_schur < 1e-7,
        "{}: Schur Hessian {worst_schur:e}",
        case.name
    );
    // The policy's sensitivities by the adjoint (two KKT solves) are the u_0 rows of
    // dz*/dtheta, and d u_0 / d s matches finite differences of re-solves at moved states.
    if case.action.is_none() {
        let rows = base
            .policy_sensitivities
            .clone()
            .unwrap_or_else(|| panic!("{}: {:?}", case.name, base.sensitivity_error));
        let u0 = c.ocp().layout().variables[0].u;
        let mut worst_rows = 0.0f64;
        for j in 0..2 {
            for i in 0..p {
                let (x, y) = (s.dx_dtheta[(u0 + j) * p + i], rows.dx_dtheta[j * p + i]);
                worst_rows = worst_rows.max((x - y).abs() / (1.0 + x.abs()));
            }
        }
        let mut worst_ds = 0.0f64;
        let h = 1e-5;
        for i in 0..3 {
            let moved = |d: f64| {
                let mut st = case.state;
                st[i] += d;
                Case {
                    name: case.name,
                    state: st,
                    k0: case.k0,
                    theta: case.theta.clone(),
                    action: None,
                }
            };
            let ep = eval(&mut c, &moved(h), &case.theta, false);
            let em = eval(&mut c, &moved(-h), &case.theta, false);
            for j in 0..2 {
                let fd = (ep.u0[j] - em.u0[j]) / (2.0 * h);
                let an = rows.dx_drhs[j * 3 + i];
                worst_ds = worst_ds.max((fd - an).abs() / (1.0 + an.abs()));
            }
        }
        eprintln!(
            "{}: adjoint dpi/dtheta against dz: {worst_rows:.1e}, dpi/ds against finite \
             differences: {worst_ds:.1e}",
            case.name
        );
        assert!(
            worst_rows < 1e-8,
            "{}: adjoint rows {worst_rows:e}",
            case.name
        );
        assert!(worst_ds < 1e-5, "{}: dpi/ds {worst_ds:e}", case.name);
    }
    let (mut worst_g, mut worst_pi, mut worst_h) = (0.0f64, 0.0f64, 0.0f64);
    let gscale = s.gradient.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..p {
        let h = fd_step() * case.theta[i].abs().max(1.0);
        let mut tp = case.theta.clone();
        let mut tm = case.theta.clone();
        tp[i] += h;
        tm[i] -= h;
        if i >= 60 && tm[i] < 0.0 {
            continue;
        }
        let ep = eval(&mut c, case, &tp, true);
        let em = eval(&mut c, case, &tm, true);
        let fd = (ep.value - em.value) / (2.0 * h);
        let err = (fd - s.gradient[i]).abs() / (1.0 + gscale);
        worst_g = worst_g.max(err);
        if err > 1e-5 {
            eprintln!("{}: grad[{i}] sens {} fd {}", case.name, s.gradient[i], fd);
        }
        let u0 = c.ocp().layout().variables[0].u;
        for j in 0..2 {
            let fd_pi = (ep.u0[j] - em.u0[j]) / (2.0 * h);
            let an = s.dx_dtheta[(u0 + j) * p + i];
            let e = (fd_pi - an).abs() / (1.0 + an.abs());
            if e > 1e-6 {
                eprintln!(
                    "{}: dpi[{j}]/dtheta[{i}] sens {an} fd {fd_pi} (u0 {:?})",
                    case.name, base.u0
                );
            }
            worst_pi = worst_pi.max(e);
        }
        let (gp, gm) = (
            &ep.sensitivities.as_ref().unwrap().gradient,
            &em.sensitivities.as_ref().unwrap().gradient,
        );
        for j in 0..p {
            let fd_h = (gp[j] - gm[j]) / (2.0 * h);
            let an = s.exact_hessian[j * p + i];
            let e = (fd_h - an).abs() / (1.0 + an.abs());
            if e > 1e-3 {
                eprintln!("{}: hess[{j},{i}] exact {an} fd {fd_h}", case.name);
            }
            worst_h = worst_h.max(e);
        }
    }
    // Which tightened obstacle rows are active (multiplier > 0 beyond stage 0)?
    let sol = {
        eval(&mut c, case, &case.theta, false);
        c.last_q_or_policy(case.action.is_some()).clone()
    };
    let lay = c.ocp().layout().clone();
    let active: Vec<(usize, usize)> = (1..=lay.horizon)
        .flat_map(|k| (0..lay.nh).map(move |j| (k, j)))
        .filter(|&(k, j)| sol.lambda[lay.rows[k].obstacles + j] > 1e-6)
        .collect();
    eprintln!(
        "{}: V = {}, |grad| = {gscale:.3e}, worst grad err {worst_g:.2e}, dpi {worst_pi:.2e}, \
         hess {worst_h:.2e}, kkt residual {:.1e} ({:?}), active tightened rows {:?}",
        case.name, base.value, s.kkt_residual, s.kkt_source, active
    );
    assert!(worst_g < 2e-6, "{}: gradient error {worst_g:e}", case.name);
    assert!(
        worst_pi < 3e-5,
        "{}: dpi/dtheta error {worst_pi:e}",
        case.name
    );
    assert!(worst_h < 1e-3, "{}: Hessian error {worst_h:e}", case.name);
    let p = case.theta.len();
    for a in 0..p {
        for b in 0..p {
            assert_eq!(s.exact_hessian[a * p + b], s.exact_hessian[b * p + a]);
        }
    }
    Report {
        active,
        full: s,
        hessian_only: schur,
    }
}

fn on_reference(s: &Scenario, k0: usize) -> [f64; 3] {
    s.figure_eight().state(k0)
}

fn perturbed_theta(s: &Scenario) -> Vec<f64> {
    let mut t = s.theta.to_canonical();
    let m = [0.3, -0.1, 0.05, 0.2, 0.1, -0.04, 0.0, 0.07, 0.2];
    t[..9].copy_from_slice(&m);
    for k in 0..15 {
        t[9 + 3 * k] = 0.02 * (k as f64 / 15.0);
        t[9 + 3 * k + 1] = -0.03;
        t[9 + 3 * k + 2] = 0.01;
    }
    t[54..60].copy_from_slice(&[0.05, 0.01, 0.0, 0.2, 0.08, 0.15]);
    for k in 0..15 {
        t[60 + k] = 2.0 + 0.1 * k as f64;
    }
    t
}

#[test]
fn at_the_start() {
    let s = Scenario::paper().unwrap();
    let theta = s.theta.to_canonical();
    let r = report(
        &Case {
            name: "start",
            state: s.initial_state,
            k0: 0,
            theta,
            action: None,
        },
        &s,
    );
    assert!(r.hessian_only.schur_complement, "took the columns");
}

#[test]
fn near_each_obstacle_with_its_tightened_row_active() {
    let s = Scenario::paper().unwrap();
    let theta = s.theta.to_canonical();
    for (name, k0, obstacle) in [
        ("obstacle 1", 72, 0),
        ("obstacle 2", 232, 1),
        ("obstacle 3", 28, 2),
    ] {
        let Report { active, .. } = report(
            &Case {
                name,
                state: on_reference(&s, k0),
                k0,
                theta: theta.clone(),
                action: None,
            },
            &s,
        );
        assert!(
            active.iter().any(|&(_, j)| j == obstacle),
            "{name}: no active tightened row"
        );
    }
}

#[test]
fn at_a_perturbed_theta() {
    let s = Scenario::paper().unwrap();
    let theta = perturbed_theta(&s);
    report(
        &Case {
            name: "perturbed theta",
            state: on_reference(&s, 30),
            k0: 30,
            theta,
            action: None,
        },
        &s,
    );
}

#[test]
fn q_with_the_action_on_an_input_bound() {
    let s = Scenario::paper().unwrap();
    let theta = s.theta.to_canonical();
    // At the start the policy turns at the bound omega = 1: perturb its speed and keep
    // the turn rate on the bound.
    let state = s.initial_state;
    let mut c = MpcController::new(&s, Scheme::Robust, &tight()).unwrap();
    let pi = c.evaluate_v(&state, 0, Start::Cold, None).unwrap();
    assert!(pi.status.is_success());
    let action = [pi.u0[0] + 0.02, s.input_bounds.upper[1]];
    let case = Case {
        name: "Q on bound",
        state,
        k0: 0,
        theta,
        action: Some(action),
    };
    let sens = report(&case, &s).full;
    // u_0 is fixed: its sensitivity is zero.
    let u0 = c.ocp().layout().variables[0].u;
    assert!(
        sens.dx_row(u0)
            .iter()
            .chain(sens.dx_row(u0 + 1))
            .all(|v| *v == 0.0)
    );
}

/// Where the final KKT factor has tiny pivots (the robust OCP at k0 = 18 on the
/// reference, with a perturbed action), its growth routes the Hessian without dz*/dtheta
/// from the Schur complement to the refined columns (at the start it takes the Schur
/// complement, `at_the_start`); it agrees with the finite differences.
#[test]
fn the_hessian_alone_takes_the_columns_where_the_factor_grows() {
    let s = Scenario::paper().unwrap();
    let theta = s.theta.to_canonical();
    let state = on_reference(&s, 18);
    let mut c = MpcController::new(&s, Scheme::Robust, &tight()).unwrap();
    let pi = c.evaluate_v(&state, 18, Start::Cold, None).unwrap();
    assert!(pi.status.is_success());
    let case = Case {
        name: "Q at k0 = 18",
        state,
        k0: 18,
        theta,
        action: Some([(pi.u0[0] + 0.3).min(1.0), pi.u0[1]]),
    };
    let r = report(&case, &s);
    assert!(
        !r.hessian_only.schur_complement,
        "took the Schur complement"
    );
    assert!(r.hessian_only.kkt_residual <= 1e-10);
}
