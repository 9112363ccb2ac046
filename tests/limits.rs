//! Counts a user sets are checked before any work: too many laps or steps, a learning
//! run too short for one update. Each is an error naming the option, not a panic, an
//! abort allocating the whole run up front, or a "successful" run that did nothing.

use std::path::PathBuf;

use rl_rnmpc::AppError;
use rl_rnmpc::Scenario;
use rl_rnmpc::closed_loop_cli::{ClosedLoopOptions, closed_loop};
use rl_rnmpc::evaluate::{EvaluateCliOptions, evaluate_cli};
use rl_rnmpc::learn::{LearnOptions, learn};
use rl_rnmpc::simulate::{SimulateOptions, simulate};
use rl_rnmpc::study::{StudyCliOptions, study_cli};
use rnmpc_ocp::ocp::Scheme;
use wmr_sim::closed_loop::MAX_RUN_STEPS;

fn scenario() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/wmr_paper.ron")
}

fn argument(e: AppError) -> String {
    match e {
        AppError::Argument { argument, .. } => argument,
        other => panic!("not an argument error: {other}"),
    }
}

#[test]
fn lap_counts_that_overflow_or_exceed_the_limit_are_refused() {
    for laps in [usize::MAX, usize::MAX / 320 + 1, MAX_RUN_STEPS / 320 + 1] {
        let e = simulate(&SimulateOptions {
            scenario: Some(scenario()),
            laps: Some(laps),
            seed: None,
            csv: None,
        })
        .expect_err("too many laps");
        assert_eq!(argument(e), "--laps", "{laps} laps");
    }
    let mut s = Scenario::paper().expect("the shipped scenario");
    s.laps = usize::MAX;
    let e = s.validate().expect_err("laps overflow");
    assert!(e.to_string().contains("`laps`"), "{e}");
}

#[test]
fn a_closed_loop_longer_than_the_limit_is_refused_before_it_starts() {
    for steps in [0, MAX_RUN_STEPS + 1, usize::MAX] {
        let e = closed_loop(&ClosedLoopOptions {
            scenario: Some(scenario()),
            scheme: Scheme::Robust,
            steps: Some(steps),
            seed: None,
            csv: None,
            theta: None,
        })
        .expect_err("a bad step count");
        assert_eq!(argument(e), "--steps", "{steps} steps");
    }
}

#[test]
fn a_learning_run_without_an_update_is_refused() {
    for (method, transitions) in [
        (rl_rnmpc::scenario::LearningMethod::Lstdq, 0),
        (rl_rnmpc::scenario::LearningMethod::Lstdq, 99),
        (rl_rnmpc::scenario::LearningMethod::Dpg, 1999),
        (rl_rnmpc::scenario::LearningMethod::Lstdq, MAX_RUN_STEPS + 1),
    ] {
        let out = std::env::temp_dir().join(format!(
            "rl-rnmpc-limits-{}-{transitions}",
            std::process::id()
        ));
        let e = learn(&LearnOptions {
            method: Some(method),
            scenario: Some(scenario()),
            transitions: Some(transitions),
            hessian: None,
            seed: None,
            step_size: None,
            max_step_norm: None,
            symmetric_m: false,
            theta: None,
            first_update: 0,
            resume: None,
            out: out.clone(),
            progress: false,
        })
        .expect_err("no update");
        assert_eq!(argument(e), "--transitions", "{method:?}, {transitions}");
        assert!(!out.join("learning.csv").exists(), "nothing written");
        let _ = std::fs::remove_dir_all(&out);
    }
}

fn study_options() -> StudyCliOptions {
    StudyCliOptions {
        scenario: None,
        out: std::env::temp_dir().join(format!("rl-rnmpc-limits-study-{}", std::process::id())),
        laps: None,
        transitions: None,
        seed: None,
        seeds: 1,
        hessian: None,
        step_size: None,
        max_step_norm: None,
        methods: None,
        eval_seeds: None,
        first_eval_seed: None,
        eval_laps: None,
        no_evaluation: false,
        no_sweep: false,
        jobs: None,
        quick: true,
        progress: false,
    }
}

#[test]
fn seed_counts_and_seed_ranges_that_overflow_are_refused() {
    // The study: too many seeds, seeds past u64::MAX, a run longer than the limit.
    let refused = |edit: &dyn Fn(&mut StudyCliOptions)| {
        let mut o = study_options();
        edit(&mut o);
        argument(study_cli(&o).expect_err("refused"))
    };
    assert_eq!(refused(&|o| o.seeds = usize::MAX), "--seeds");
    assert_eq!(refused(&|o| o.seeds = 0), "--seeds");
    assert_eq!(
        refused(&|o| {
            o.seed = Some(u64::MAX);
            o.seeds = 2;
        }),
        "--seed"
    );
    assert_eq!(
        refused(&|o| o.transitions = Some(usize::MAX)),
        "--transitions"
    );
    assert!(refused(&|o| o.laps = Some(MAX_RUN_STEPS / 320 + 1)).starts_with("--laps"));
    assert_eq!(
        refused(&|o| o.eval_seeds = Some(usize::MAX)),
        "--eval-seeds"
    );
    assert!(refused(&|o| o.eval_laps = Some(usize::MAX / 320)).starts_with("--laps"));
    // The evaluation on its own.
    let evaluate = |seeds: Option<usize>, laps: Option<usize>| {
        argument(
            evaluate_cli(&EvaluateCliOptions {
                scenario: None,
                thetas: Vec::new(),
                seeds,
                first_seed: None,
                laps,
                sweep: false,
                jobs: None,
                out: None,
                progress: false,
            })
            .expect_err("refused"),
        )
    };
    assert_eq!(evaluate(Some(usize::MAX), None), "--eval-seeds");
    assert_eq!(evaluate(Some(1), None), "--eval-seeds");
    assert!(evaluate(None, Some(1_000_000_000)).starts_with("--laps"));
}

#[test]
fn update_numbers_that_would_wrap_are_refused() {
    let out = std::env::temp_dir().join(format!("rl-rnmpc-limits-first-{}", std::process::id()));
    for method in [
        rl_rnmpc::scenario::LearningMethod::Lstdq,
        rl_rnmpc::scenario::LearningMethod::Dpg,
    ] {
        let e = learn(&LearnOptions {
            method: Some(method),
            scenario: None,
            transitions: Some(4000),
            hessian: None,
            seed: None,
            step_size: None,
            max_step_norm: None,
            symmetric_m: false,
            theta: None,
            first_update: usize::MAX - 1,
            resume: None,
            out: out.clone(),
            progress: false,
        })
        .expect_err("update numbers wrap");
        assert_eq!(argument(e), "--first-update", "{method:?}");
        assert!(!out.join("learning.csv").exists(), "nothing written");
    }
}

#[test]
fn an_ocp_error_from_scenario_data_names_the_scenario_field() {
    // Values `validate` would refuse, put past it: the OCP's refusal names the field of
    // the scenario, not only the OCP's own option.
    type Edit = Box<dyn Fn(&mut Scenario)>;
    let cases: [(&str, Edit); 4] = [
        (
            "robust.sqrt_eps",
            Box::new(|s| s.robust.sqrt_eps = f64::NAN),
        ),
        ("cost.discount", Box::new(|s| s.cost.discount = 2.0)),
        (
            "input_bounds.lower",
            Box::new(|s| s.input_bounds.lower = [2.0, 0.0]),
        ),
        ("theta", Box::new(|s| s.theta.sigma[0] = -1.0)),
    ];
    for (field, edit) in cases {
        let mut s = Scenario::paper().expect("the shipped scenario");
        edit(&mut s);
        let e = rl_rnmpc::mpc::build_ocp(&s, Scheme::Robust)
            .err()
            .unwrap_or_else(|| panic!("{field}: accepted"));
        assert!(
            e.to_string().contains(&format!("`{field}`")),
            "{field}: {e}"
        );
    }
}
