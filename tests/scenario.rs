//! The shipped scenario: round trip, validation of every field, parse errors with position.

use rl_rnmpc::scenario::ThetaSpec;
use rl_rnmpc::{Scenario, ScenarioError};
use rnmpc_ocp::ocp::FeedbackGain;

fn paper() -> Scenario {
    Scenario::paper().expect("the shipped scenario is valid")
}

#[test]
fn the_shipped_file_holds_the_spec_defaults() {
    let s = paper();
    assert_eq!(s.sampling_time, 0.2);
    assert_eq!(s.horizon, 15);
    assert_eq!(s.laps * s.reference.lap_steps, 8000);
    assert_eq!(s.initial_state, [-1.0, 2.0, 0.0]);
    assert_eq!(s.obstacles.len(), 3);
    assert_eq!(s.obstacles[2].center, [1.83, 3.60]);
    assert_eq!(s.cost.discount, 0.99);
    assert_eq!(s.theta.lambda, [0.04, 0.0, 0.0, 0.16, 0.0, 0.16]);
    assert_eq!(s.learning.transitions, 8000);
    let canonical = s.theta.to_canonical();
    assert_eq!(canonical.len(), 75);
    assert_eq!(&canonical[54..60], &[0.04, 0.0, 0.0, 0.16, 0.0, 0.16]);
    assert!(canonical[60..].iter().all(|&v| v == 2.65));
    assert_eq!(ThetaSpec::from_canonical(15, &canonical).unwrap(), s.theta);
}

#[test]
fn the_shipped_file_round_trips_through_ron() {
    let s = paper();
    let text = s.to_ron_string();
    let back = Scenario::from_ron_str(&text, "<round trip>").unwrap();
    assert_eq!(s, back);
    // And the file on disk is the compiled-in one.
    let disk = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/wmr_paper.ron"
    ))
    .unwrap();
    assert_eq!(disk, s);
    // The file's `Lqr` is the LQR on the cost's weights, `Paper` the approximate Hessian.
    assert_eq!(s.robust.feedback, s.lqr_feedback());
    assert_eq!(
        s.robust.feedback,
        FeedbackGain::Lqr {
            state_weights: vec![10.0, 10.0, 1.0],
            input_weights: vec![1.0, 1.0],
            terminal_weights: vec![10.0, 10.0, 1.0],
        }
    );
    assert!(text.contains("feedback: Lqr"), "{text}");
    assert!(text.contains("margin: Paper"), "{text}");
    assert!(text.contains("hessian: Exact"), "{text}");
    let paper_hessian = text.replace("hessian: Exact", "hessian: Paper");
    let back = Scenario::from_ron_str(&paper_hessian, "<paper hessian>").unwrap();
    assert_eq!(back.learning.hessian, rl_lstdq::HessianKind::Approximate);
    assert!(back.to_ron_string().contains("hessian: Paper"));
    let zero = text.replace("feedback: Lqr", "feedback: Zero");
    let back = Scenario::from_ron_str(&zero, "<zero feedback>").unwrap();
    assert_eq!(back.robust.feedback, FeedbackGain::Zero);
    let constant = text.replace(
        "feedback: Lqr",
        "feedback: Constant((1.0, 2.0, 3.0, 4.0, 5.0, 6.0))",
    );
    let back = Scenario::from_ron_str(&constant, "<constant feedback>").unwrap();
    assert_eq!(
        back.robust.feedback,
        FeedbackGain::Constant(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    );
    assert_eq!(
        Scenario::from_ron_str(&back.to_ron_string(), "<again>").unwrap(),
        back
    );
}

#[test]
fn the_canonical_theta_follows_the_ocp_layout() {
    let s = paper();
    let layout = ThetaSpec::layout(s.horizon);
    let v = s.theta.to_canonical();
    assert_eq!(v.len(), layout.len());
    assert_eq!(ThetaSpec::canonical_len(s.horizon), layout.len());
    assert_eq!(&v[layout.m()..layout.m() + 9], &s.theta.m);
    for k in 0..s.horizon {
        assert_eq!(&v[layout.dbar(k)..layout.dbar(k) + 3], &s.theta.dbar[k]);
        assert_eq!(v[layout.sigma(k + 1)], s.theta.sigma[k]);
    }
    assert_eq!(&v[layout.lambda()..layout.lambda() + 6], &s.theta.lambda);
}

/// A change to the shipped scenario that `validate` must reject.
type Mutation = Box<dyn FnOnce(&mut Scenario)>;

fn rejected(mutate: impl FnOnce(&mut Scenario)) -> (String, String) {
    let mut s = paper();
    mutate(&mut s);
    match s.validate() {
        Err(ScenarioError::Invalid { field, reason }) => (field, reason),
        other => panic!("expected a validation error, got {other:?}"),
    }
}

#[test]
fn each_invalid_field_gets_its_own_error() {
    let cases: Vec<(&str, Mutation)> = vec![
        ("sampling_time", Box::new(|s| s.sampling_time = 0.0)),
        ("sampling_time", Box::new(|s| s.sampling_time = f64::NAN)),
        ("horizon", Box::new(|s| s.horizon = 0)),
        ("horizon", Box::new(|s| s.horizon = 1_000_000)),
        ("laps", Box::new(|s| s.laps = 0)),
        (
            "initial_state[2]",
            Box::new(|s| s.initial_state[2] = f64::NAN),
        ),
        (
            "reference.amplitude[1]",
            Box::new(|s| s.reference.amplitude[1] = -1.5),
        ),
        (
            "reference.lap_steps",
            Box::new(|s| s.reference.lap_steps = 0),
        ),
        (
            "obstacles[1].radii[0]",
            Box::new(|s| s.obstacles[1].radii[0] = -0.22),
        ),
        (
            "obstacles[2].radii[1]",
            Box::new(|s| s.obstacles[2].radii[1] = 0.0),
        ),
        (
            "obstacles[0].center[0]",
            Box::new(|s| s.obstacles[0].center[0] = f64::INFINITY),
        ),
        ("obstacles", Box::new(|s| s.obstacles.clear())),
        (
            "input_bounds.lower[0]",
            Box::new(|s| s.input_bounds.lower[0] = 2.0),
        ),
        (
            "input_bounds.lower[1]",
            Box::new(|s| s.input_bounds.lower[1] = 1.5),
        ),
        (
            "input_bounds.upper[1]",
            Box::new(|s| s.input_bounds.upper[1] = f64::NAN),
        ),
        (
            "cost.state_weights[0]",
            Box::new(|s| s.cost.state_weights[0] = -10.0),
        ),
        ("cost.discount", Box::new(|s| s.cost.discount = 1.5)),
        ("cost.discount", Box::new(|s| s.cost.discount = 0.0)),
        (
            "cost.violation_weights",
            Box::new(|s| s.cost.violation_weights.pop().map(drop).unwrap_or(())),
        ),
        (
            "cost.slack_weights[1]",
            Box::new(|s| s.cost.slack_weights[1] = -1.0),
        ),
        ("robust.sqrt_eps", Box::new(|s| s.robust.sqrt_eps = 0.0)),
        (
            "robust.feedback",
            Box::new(|s| {
                s.robust.feedback = FeedbackGain::Lqr {
                    state_weights: vec![1.0; 3],
                    input_weights: vec![1.0; 2],
                    terminal_weights: vec![1.0; 3],
                }
            }),
        ),
        (
            "robust.feedback.Constant",
            Box::new(|s| s.robust.feedback = FeedbackGain::Constant(vec![0.0; 5])),
        ),
        (
            "robust.feedback.Constant[3]",
            Box::new(|s| {
                s.robust.feedback = FeedbackGain::Constant(vec![0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0])
            }),
        ),
        ("noise.std_d1", Box::new(|s| s.noise.std_d1 = -0.2)),
        ("noise.std_d2", Box::new(|s| s.noise.std_d2 = f64::NAN)),
        ("theta.m[4]", Box::new(|s| s.theta.m[4] = f64::INFINITY)),
        (
            "theta.dbar",
            Box::new(|s| {
                s.theta.dbar.pop();
            }),
        ),
        (
            "theta.dbar[3][1]",
            Box::new(|s| s.theta.dbar[3][1] = f64::NAN),
        ),
        (
            "theta.lambda",
            Box::new(|s| s.theta.lambda = [0.04, 0.1, 0.0, 0.16, 0.0, 0.16]),
        ),
        ("theta.lambda", Box::new(|s| s.theta.lambda[5] = -0.01)),
        ("theta.sigma", Box::new(|s| s.theta.sigma.push(2.65))),
        ("theta.sigma[0]", Box::new(|s| s.theta.sigma[0] = -1.0)),
        (
            "learning.batch_size",
            Box::new(|s| s.learning.batch_size = 0),
        ),
        (
            "learning.step_size",
            Box::new(|s| s.learning.step_size = -1e-6),
        ),
        (
            "learning.exploration_std[1]",
            Box::new(|s| s.learning.exploration_std[1] = -0.1),
        ),
        // Finite values beyond any physical meaning, which would overflow to inf or NaN.
        ("sampling_time", Box::new(|s| s.sampling_time = 1e308)),
        ("sampling_time", Box::new(|s| s.sampling_time = 1e-300)),
        (
            "reference.amplitude[0]",
            Box::new(|s| s.reference.amplitude[0] = 1e308),
        ),
        (
            "reference.center[1]",
            Box::new(|s| s.reference.center[1] = -1e200),
        ),
        ("initial_state[0]", Box::new(|s| s.initial_state[0] = 1e300)),
        ("noise.std_d1", Box::new(|s| s.noise.std_d1 = 1e308)),
        ("noise.mean_d2", Box::new(|s| s.noise.mean_d2 = -1e100)),
        (
            "obstacles[0].radii[1]",
            Box::new(|s| s.obstacles[0].radii[1] = 1e-300),
        ),
        (
            "obstacles[1].center[0]",
            Box::new(|s| s.obstacles[1].center[0] = 1e308),
        ),
        (
            "input_bounds.upper[0]",
            Box::new(|s| s.input_bounds.upper[0] = 1e308),
        ),
        (
            "cost.state_weights[2]",
            Box::new(|s| s.cost.state_weights[2] = 1e300),
        ),
        ("theta.m[0]", Box::new(|s| s.theta.m[0] = 1e308)),
        ("theta.sigma[3]", Box::new(|s| s.theta.sigma[3] = 1e20)),
        (
            "learning.step_size",
            Box::new(|s| s.learning.step_size = 1e308),
        ),
        // A lap of one or two samples (the path's y component turns twice a lap).
        (
            "reference.lap_steps",
            Box::new(|s| s.reference.lap_steps = 1),
        ),
        (
            "reference.lap_steps",
            Box::new(|s| s.reference.lap_steps = 2),
        ),
        (
            "learning.dpg.harmonics",
            Box::new(|s| s.learning.dpg.harmonics = 1_000_000_000),
        ),
        (
            "learning.dpg.harmonics",
            Box::new(|s| {
                s.reference.lap_steps = 9;
                s.laps = 1;
            }),
        ),
        (
            "evaluation.seeds",
            Box::new(|s| s.evaluation.seeds = usize::MAX),
        ),
        (
            "evaluation.laps",
            Box::new(|s| s.evaluation.laps = Some(usize::MAX / 100)),
        ),
    ];
    for (want, mutate) in cases {
        let (field, reason) = rejected(mutate);
        assert_eq!(field, want, "reason given: {reason}");
        assert!(!reason.is_empty());
    }
}

#[test]
fn a_non_psd_lambda_names_its_smallest_eigenvalue() {
    // [[0.04, 0.1], [0.1, 0.16]] block: determinant 0.0064 - 0.01 < 0.
    let (_, reason) = rejected(|s| s.theta.lambda = [0.04, 0.1, 0.0, 0.16, 0.0, 0.16]);
    assert!(reason.contains("positive semidefinite"), "{reason}");
    // A PSD but singular Lambda (perfectly correlated d_b, d_c) is accepted.
    let mut s = paper();
    s.theta.lambda = [0.04, 0.0, 0.0, 0.16, 0.16, 0.16];
    s.validate().unwrap();
}

#[test]
fn a_malformed_file_reports_line_and_column() {
    let good = Scenario::PAPER_RON;
    // Break the value of `horizon` (a string where a number belongs).
    let bad = good.replace("horizon: 15,", "horizon: \"fifteen\",");
    let line_of = |text: &str, pat: &str| text.lines().position(|l| l.contains(pat)).unwrap() + 1;
    match Scenario::from_ron_str(&bad, "bad.ron") {
        Err(ScenarioError::Parse {
            origin,
            line,
            column,
            message,
        }) => {
            assert_eq!(origin, "bad.ron");
            assert_eq!(line, line_of(&bad, "horizon:"));
            assert!(column > 1, "column {column}");
            assert!(!message.is_empty());
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    // A misspelt field is named.
    let bad = good.replace("sampling_time:", "samplingtime:");
    let err = Scenario::from_ron_str(&bad, "bad.ron").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("samplingtime"), "{text}");
    assert!(
        text.starts_with(&format!("bad.ron:{}:", line_of(&bad, "samplingtime"))),
        "{text}"
    );
    // A missing field is named.
    let bad = good.replace("    laps: 25,\n", "");
    let text = Scenario::from_ron_str(&bad, "bad.ron")
        .unwrap_err()
        .to_string();
    assert!(text.contains("laps"), "{text}");
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let err = Scenario::load("/nonexistent/scenario.ron").unwrap_err();
    assert!(matches!(err, ScenarioError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/scenario.ron"));
}

/// The optional `solver` section: absent from the shipped file (the sparse backend, with
/// which the published numbers were computed), `Riccati` chosen by a scenario reaches
/// every controller's settings and drives the same closed loop to rounding, and an
/// unknown backend is a parse error with its position.
#[test]
fn the_solver_section_chooses_the_backend() {
    use rl_rnmpc::closed_loop::run_scheme;
    use rl_rnmpc::mpc::scenario_settings;
    use rnmpc_ocp::nlp::LinearSolverKind;
    use rnmpc_ocp::ocp::Scheme;

    let shipped = paper();
    assert_eq!(shipped.solver.linear_solver, LinearSolverKind::Sparse);
    let text = include_str!("../scenarios/wmr_paper.ron");
    let end = text.rfind(')').unwrap();
    let with = |backend: &str| {
        format!(
            "{}    solver: (linear_solver: {backend}),\n{}",
            &text[..end],
            &text[end..]
        )
    };
    let riccati = Scenario::from_ron_str(&with("Riccati"), "riccati.ron").unwrap();
    assert_eq!(riccati.solver.linear_solver, LinearSolverKind::Riccati);
    assert_eq!(
        scenario_settings(&riccati).linear_solver,
        LinearSolverKind::Riccati
    );
    let a = run_scheme(&shipped, Scheme::Robust, &scenario_settings(&shipped), 40).unwrap();
    let b = run_scheme(&riccati, Scheme::Robust, &scenario_settings(&riccati), 40).unwrap();
    assert_eq!(a.statuses.failed, 0);
    assert_eq!(b.statuses.failed, 0);
    for (x, y) in a.run.steps.iter().zip(&b.run.steps) {
        for (u, v) in x.state.iter().zip(&y.state) {
            assert!((u - v).abs() < 1e-9, "{u} vs {v}");
        }
    }
    let e = Scenario::from_ron_str(&with("Cholesky"), "bad.ron")
        .unwrap_err()
        .to_string();
    eprintln!("{e}");
    assert!(e.contains("bad.ron") && e.contains("Cholesky"), "{e}");
}
