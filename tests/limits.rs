//! Counts a user sets are checked before any work: too many laps or steps, a learning
//! run too short for one update. Each is an error naming the option, not a panic, an
//! abort allocating the whole run up front, or a "successful" run that did nothing.

use std::path::PathBuf;

use rl_rnmpc::AppError;
use rl_rnmpc::closed_loop_cli::{ClosedLoopOptions, closed_loop};
use rl_rnmpc::learn::{LearnOptions, learn};
use rl_rnmpc::simulate::{SimulateOptions, simulate};
use rnmpc_ocp::ocp::Scheme;
use wmr_sim::Scenario;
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
        (wmr_sim::scenario::LearningMethod::Lstdq, 0),
        (wmr_sim::scenario::LearningMethod::Lstdq, 99),
        (wmr_sim::scenario::LearningMethod::Dpg, 1999),
        (wmr_sim::scenario::LearningMethod::Lstdq, MAX_RUN_STEPS + 1),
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
