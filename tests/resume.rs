//! Checkpoints and resume: a run resumed from a checkpoint file is the continuation of
//! the interrupted run, bit for bit (steps, updates, theta, laps, counters); a
//! checkpoint reads back as written (non-finite values included); a checkpoint of
//! another run, or a damaged file, is refused with an error naming what is wrong.

use std::path::{Path, PathBuf};

use rl_lstdq::UpdateReport;
use rl_rnmpc::AppError;
use rl_rnmpc::Scenario;
use rl_rnmpc::checkpoint::{
    CHECKPOINT_FORMAT, CachedValue, CheckpointConfig, Degeneracy, GoodSolution, LapsCheckpoint,
    LearnerCheckpoint, LearningCheckpoint, PrimalDual, SolverCheckpoint, WorkspaceCheckpoint,
    scenario_hash,
};
use rl_rnmpc::learn::{LearnOptions, LearningConfig, LearningRun, learn, run_learning_resumable};
use wmr_sim::laps::LapSummary;

/// The shipped scenario with batches of 20 transitions, 70 transitions: updates after
/// (about) steps 20, 40 and 60.
fn small() -> (Scenario, LearningConfig) {
    let mut s = Scenario::paper().unwrap();
    s.learning.batch_size = 20;
    let mut c = LearningConfig::from_scenario(&s);
    c.transitions = 70;
    (s, c)
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-rnmpc-resume-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn report_bits(r: &UpdateReport) -> (usize, usize, Vec<u64>, Vec<u64>, Vec<u64>, u64) {
    (
        r.update_index,
        r.transitions_used,
        bits(&r.theta_before),
        bits(&r.theta_after),
        bits(&r.newton_step),
        r.mean_td_error.to_bits(),
    )
}

fn run(
    s: &Scenario,
    c: &LearningConfig,
    resume: Option<&LearningCheckpoint>,
    stop_after: Option<(usize, &Path)>,
) -> (
    Result<LearningRun, AppError>,
    Vec<UpdateReport>,
    Vec<LearningCheckpoint>,
) {
    let (mut reports, mut checkpoints) = (Vec::new(), Vec::new());
    let result = run_learning_resumable(
        s,
        c,
        resume,
        &mut |report, checkpoint| {
            reports.push(report.clone());
            checkpoints.push(checkpoint.clone());
            match stop_after {
                Some((index, path)) if report.update_index == index => {
                    checkpoint.write(path)?;
                    // The process dies here.
                    Err(AppError::Argument {
                        argument: "test".into(),
                        reason: "interrupted".into(),
                    })
                }
                _ => Ok(()),
            }
        },
        &mut |_| {},
    );
    (result, reports, checkpoints)
}

/// Runs `c` straight through and interrupted after update `stop` (then resumed from
/// the checkpoint file), and compares the two; returns the straight run.
fn straight_and_resumed(s: &Scenario, c: &LearningConfig, stop: usize, name: &str) -> LearningRun {
    let (straight, straight_reports, straight_checkpoints) = run(s, c, None, None);
    let straight = straight.unwrap();
    let n = c.transitions;
    assert!(
        straight.updates.len() > stop + 1,
        "an update after the checkpoint"
    );

    // Interrupted right after writing the checkpoint of update `stop`.
    let d = dir(name);
    let path = d.join(format!("checkpoint_{stop:03}.ron"));
    let (interrupted, interrupted_reports, _) = run(s, c, None, Some((stop, &path)));
    assert!(matches!(interrupted, Err(AppError::Argument { .. })));
    assert_eq!(interrupted_reports, straight_reports[..=stop]);

    let back = LearningCheckpoint::read(&path).unwrap();
    // The file is the straight run's checkpoint of the same update, and reads back as
    // written (shortest round-trip formatting of every f64).
    assert_eq!(
        back.to_ron().unwrap(),
        straight_checkpoints[stop].to_ron().unwrap()
    );
    assert_eq!(
        back.to_ron().unwrap(),
        std::fs::read_to_string(&path).unwrap()
    );
    let k0 = back.step;
    assert_eq!(back.learner.updates, stop + 1);
    eprintln!(
        "{name}: checkpoint after update {stop} at step {k0}: {} bytes",
        std::fs::metadata(&path).unwrap().len()
    );

    let (resumed, resumed_reports, resumed_checkpoints) = run(s, c, Some(&back), None);
    let resumed = resumed.unwrap();
    eprintln!(
        "{name}: {} policy failures, {} dropped, {} + {} solves ({} + {} failed)",
        straight.policy_failures,
        straight.dropped,
        straight.policy_solves,
        straight.q_solves,
        straight.policy_failed_solves,
        straight.q_failed_solves
    );

    // The updates after the checkpoint, and the final theta.
    assert_eq!(resumed.updates.len(), straight.updates.len() - stop - 1);
    assert_eq!(
        resumed.updates.iter().map(report_bits).collect::<Vec<_>>(),
        straight.updates[stop + 1..]
            .iter()
            .map(report_bits)
            .collect::<Vec<_>>()
    );
    assert_eq!(resumed_reports, straight_reports[stop + 1..]);
    assert_eq!(bits(&resumed.theta), bits(&straight.theta));
    // Every plant step after the checkpoint.
    assert_eq!(resumed.steps.len(), n - k0);
    for (a, b) in straight.steps[k0..].iter().zip(&resumed.steps) {
        assert_eq!(a.step, b.step);
        assert_eq!(bits(&a.state), bits(&b.state), "state at step {}", a.step);
        assert_eq!(bits(&a.input), bits(&b.input), "input at step {}", a.step);
        assert_eq!(
            bits(&a.disturbance),
            bits(&b.disturbance),
            "disturbance at step {}",
            a.step
        );
        assert_eq!(
            a.cost.to_bits(),
            b.cost.to_bits(),
            "cost at step {}",
            a.step
        );
    }
    assert_eq!(straight.policy_ok[k0..], resumed.policy_ok[..]);
    // The totals over the whole run, and the laps.
    assert_eq!(resumed.laps, straight.laps);
    assert_eq!(resumed.dropped, straight.dropped);
    assert_eq!(resumed.policy_failures, straight.policy_failures);
    assert_eq!(resumed.policy_solves, straight.policy_solves);
    assert_eq!(resumed.policy_failed_solves, straight.policy_failed_solves);
    assert_eq!(resumed.q_solves, straight.q_solves);
    assert_eq!(resumed.q_failed_solves, straight.q_failed_solves);
    // The later checkpoints are the straight run's: the whole carried state agrees.
    for (a, b) in straight_checkpoints[stop + 1..]
        .iter()
        .zip(&resumed_checkpoints)
    {
        assert_eq!(
            a.to_ron().unwrap(),
            b.to_ron().unwrap(),
            "checkpoint at step {}",
            a.step
        );
    }
    straight
}

#[test]
fn a_resumed_run_continues_the_interrupted_one_bit_for_bit() {
    // Updates 0, 1, 2 after 20, 40, 60 steps; interrupted after update 1.
    let (s, c) = small();
    let straight = straight_and_resumed(&s, &c, 1, "short");
    assert_eq!(straight.updates.len(), 3);
}

#[test]
fn a_longer_run_resumed_before_a_lap_boundary_continues_bit_for_bit() {
    // 400 steps (20 updates, one lap of 320 finished after the checkpoint).
    let (s, mut c) = small();
    c.transitions = 400;
    let straight = straight_and_resumed(&s, &c, 7, "long");
    assert_eq!(straight.laps.len(), 1);
}

/// A checkpoint of no run, with every kind of `f64` a checkpoint can hold.
fn synthetic(s: &Scenario, c: &LearningConfig) -> LearningCheckpoint {
    let special = vec![
        0.0,
        -0.0,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        f64::MIN_POSITIVE,
        5e-324,
        f64::MAX,
        -f64::MAX,
        0.1 + 0.2,
        1.0 / 3.0,
        -2.5e-17,
        1e300,
        123_456_789.123_456_79,
    ];
    let point = PrimalDual {
        x: special.clone(),
        lambda: special.iter().map(|v| -v).collect(),
        z_l: special.clone(),
        z_u: Vec::new(),
    };
    let workspace = WorkspaceCheckpoint {
        warm: point.clone(),
        last_success: Some(19),
        last_good: Some(GoodSolution {
            acceptable: true,
            point,
            g: special.clone(),
            objective: f64::NAN,
            mu: 1e-9,
            constr_viol: -0.0,
            dual_inf: f64::INFINITY,
        }),
        solved: 3,
        acceptable: 1,
        failed: 2,
        iterations: 40,
        solver: SolverCheckpoint {
            degeneracy: Degeneracy::Degenerate,
            singular_matrices: 3,
            restoration_degeneracy: Degeneracy::NotYetDetermined,
            restoration_singular_matrices: 1,
            jacobian_degeneracy: Degeneracy::NotDegenerate,
            jacobian_singular_matrices: 2,
            restoration_jacobian_degeneracy: Degeneracy::Degenerate,
            restoration_jacobian_singular_matrices: 0,
            equilibration: vec![1.0, 0.1 + 0.2, 2.5e-300, 1e300],
        },
    };
    let lap = |lap| LapSummary {
        lap,
        cost: 0.1 + 0.7,
        violation_steps: 2,
        max_violation: f64::NEG_INFINITY,
        min_clearance: f64::INFINITY,
    };
    LearningCheckpoint {
        format: CHECKPOINT_FORMAT,
        scenario_hash: scenario_hash(s),
        config: CheckpointConfig::of(s, c),
        first_update: 0,
        step: 20,
        plant_state: [0.1 + 0.2, -0.0, 1e-310],
        plant_word_pos: u64::MAX,
        learner: LearnerCheckpoint {
            theta: s.theta.to_canonical(),
            updates: 1,
            dropped_in_batch: 0,
            dropped_total: 0,
            projection_fallbacks: 0,
            batch_count: 2,
            batch_a_sum: special.clone(),
            batch_b_sum: vec![-0.0, 1.0 / 7.0],
            batch_td_sum: -0.0,
            batch_td_sq_sum: 1e-320,
            exploration_word_pos: 1 << 60,
            value_cache: Some(CachedValue {
                state: vec![1.0, 2.0, 3.0, 4.0],
                theta: special.clone(),
                value: f64::NEG_INFINITY,
                action: vec![0.5, -0.0],
                gradient: special.clone(),
            }),
        },
        laps: LapsCheckpoint {
            lap_steps: 320,
            steps_in_current_lap: 0,
            current: lap(1),
            finished: vec![lap(0)],
        },
        fallback_plan: vec![[0.1, -0.0], [f64::MIN_POSITIVE, 2.0]],
        policy_failures: 1,
        failed_solves: 2,
        policy: workspace.clone(),
        action_value: workspace,
    }
}

/// Every `f64` of a checkpoint, in a fixed order (enough of them to cover each kind).
fn floats(c: &LearningCheckpoint) -> Vec<u64> {
    let w = &c.policy;
    let g = w.last_good.as_ref().unwrap();
    let cache = c.learner.value_cache.as_ref().unwrap();
    let mut v: Vec<f64> = Vec::new();
    v.extend(c.plant_state);
    v.extend(&c.learner.theta);
    v.extend(&c.learner.batch_a_sum);
    v.extend(&c.learner.batch_b_sum);
    v.extend([c.learner.batch_td_sum, c.learner.batch_td_sq_sum]);
    v.extend(&cache.theta);
    v.extend(&cache.gradient);
    v.extend(&cache.action);
    v.push(cache.value);
    for l in c.laps.finished.iter().chain([&c.laps.current]) {
        v.extend([l.cost, l.max_violation, l.min_clearance]);
    }
    v.extend(c.fallback_plan.iter().flatten());
    v.extend(&w.warm.x);
    v.extend(&w.warm.lambda);
    v.extend(&g.point.z_l);
    v.extend(&g.g);
    v.extend([g.objective, g.mu, g.constr_viol, g.dual_inf]);
    v.extend(&w.solver.equilibration);
    v.push(c.config.step_size);
    v.extend(c.config.max_step_norm);
    bits(&v)
}

#[test]
fn a_checkpoint_reads_back_bit_for_bit_non_finite_values_included() {
    let (s, c) = small();
    let cp = synthetic(&s, &c);
    let d = dir("roundtrip");
    let path = d.join("checkpoint_000.ron");
    cp.write(&path).unwrap();
    let back = LearningCheckpoint::read(&path).unwrap();
    assert_eq!(floats(&back), floats(&cp));
    assert_eq!(back.plant_word_pos, u64::MAX);
    assert_eq!(back.learner.exploration_word_pos, 1 << 60);
    assert_eq!(back.to_ron().unwrap(), cp.to_ron().unwrap());
    // NaN != NaN: everything else compares equal.
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("inf") && text.contains("NaN") && text.contains("-0.0"));
}

fn refused(resume: &LearningCheckpoint, s: &Scenario, c: &LearningConfig) -> String {
    let e = run_learning_resumable(s, c, Some(resume), &mut |_, _| Ok(()), &mut |_| {})
        .expect_err("a mismatched checkpoint must be refused");
    assert!(matches!(e, AppError::Resume { .. }), "{e}");
    e.to_string()
}

#[test]
fn a_checkpoint_of_another_run_is_refused_naming_the_mismatch() {
    let (s, c) = small();
    let cp = synthetic(&s, &c);
    // Another seed.
    let mut other = s.clone();
    other.seeds.base += 1;
    let e = refused(&cp, &other, &c);
    assert!(e.contains("`seed`") && e.contains("20240601"), "{e}");
    // Another step size, Hessian, trust region, transitions.
    let mut c2 = c.clone();
    c2.step_size *= 2.0;
    assert!(refused(&cp, &s, &c2).contains("`step_size`"));
    let mut c2 = c.clone();
    c2.hessian = rl_lstdq::HessianKind::Approximate;
    assert!(refused(&cp, &s, &c2).contains("`hessian`"));
    let mut c2 = c.clone();
    c2.max_step_norm = None;
    assert!(refused(&cp, &s, &c2).contains("`max_step_norm`"));
    let mut c2 = c.clone();
    c2.transitions = 80;
    assert!(refused(&cp, &s, &c2).contains("`transitions`"));
    let mut c2 = c.clone();
    c2.symmetric_m = true;
    assert!(refused(&cp, &s, &c2).contains("`symmetric_m`"));
    // Another scenario: batch size, noise.
    let mut other = s.clone();
    other.learning.batch_size = 25;
    let e = refused(&cp, &other, &c);
    assert!(
        e.contains("`scenario_hash`") && e.contains("scenario differs"),
        "{e}"
    );
    let mut other = s.clone();
    other.noise.std_d1 *= 1.5;
    assert!(refused(&cp, &other, &c).contains("`scenario_hash`"));
    // A checkpoint of the run whose parts do not fit together (the synthetic one holds
    // a batch in progress).
    let e = refused(&cp, &s, &c);
    assert!(e.contains("`learner.batch_count`"), "{e}");
    // The scenario's name does not matter.
    let mut renamed = s.clone();
    renamed.name.push_str(" (copy)");
    assert_eq!(scenario_hash(&renamed), scenario_hash(&s));
}

/// The checkpoint of update 1 of the small run, edited by `edit`, is refused naming
/// `field`.
fn edited_is_refused(
    s: &Scenario,
    c: &LearningConfig,
    checkpoint: &LearningCheckpoint,
    field: &str,
    edit: impl FnOnce(&mut LearningCheckpoint),
) {
    let mut cp = checkpoint.clone();
    edit(&mut cp);
    let e = refused(&cp, s, c);
    assert!(e.contains(&format!("`{field}`")), "{field}: {e}");
}

#[test]
fn a_checkpoint_whose_parts_do_not_fit_together_is_refused_naming_the_part() {
    let (s, c) = small();
    let (straight, _, checkpoints) = run(&s, &c, None, None);
    straight.unwrap();
    let cp = &checkpoints[1];
    assert_eq!((cp.learner.updates, cp.step), (2, 40));
    // The unedited checkpoint resumes.
    let (resumed, _, _) = run(&s, &c, Some(cp), None);
    resumed.expect("the checkpoint as written resumes");
    // A hand-edited update count (which would renumber and overwrite earlier files).
    edited_is_refused(&s, &c, cp, "learner.updates", |c| c.learner.updates = 0);
    edited_is_refused(&s, &c, cp, "step", |c| c.learner.updates = 1);
    edited_is_refused(&s, &c, cp, "step", |c| c.step = 41);
    edited_is_refused(&s, &c, cp, "step", |c| c.learner.updates = usize::MAX);
    edited_is_refused(&s, &c, cp, "step", |c| c.policy_failures = 3);
    // A batch in progress, or its sums.
    edited_is_refused(&s, &c, cp, "learner.batch_count", |c| {
        c.learner.batch_count = 1
    });
    edited_is_refused(&s, &c, cp, "learner.batch_count", |c| {
        c.learner.batch_b_sum = vec![1.0; 75]
    });
    edited_is_refused(&s, &c, cp, "learner.batch_count", |c| {
        c.learner.batch_td_sum = 0.5
    });
    edited_is_refused(&s, &c, cp, "learner.projection_fallbacks", |c| {
        c.learner.projection_fallbacks = 3
    });
    // Laps that do not account for the steps, or a damaged lap cost.
    edited_is_refused(&s, &c, cp, "laps.steps_in_current_lap", |c| {
        c.laps.steps_in_current_lap += 1
    });
    edited_is_refused(&s, &c, cp, "laps.steps_in_current_lap", |c| {
        c.laps.finished.push(c.laps.current)
    });
    edited_is_refused(&s, &c, cp, "laps.current.lap", |c| c.laps.current.lap = 4);
    edited_is_refused(&s, &c, cp, "laps.current", |c| {
        c.laps.current.cost = f64::NAN
    });
    edited_is_refused(&s, &c, cp, "laps.current", |c| c.laps.current.cost = -1.0);
    // The fallback plan longer than the horizon, or not finite.
    edited_is_refused(&s, &c, cp, "fallback_plan", |c| {
        c.fallback_plan = vec![[0.1, 0.0]; 16]
    });
    edited_is_refused(&s, &c, cp, "fallback_plan", |c| {
        c.fallback_plan[0][1] = f64::INFINITY
    });
    // theta: the checks of a scenario's theta (a negative-definite Lambda, a negative
    // sigma, a NaN), as for a theta file.
    // The canonical order: M (9), dbar (3 per stage), Lambda's upper triangle (6), sigma.
    let (lambda, sigma) = (9 + 3 * s.horizon, 15 + 3 * s.horizon);
    edited_is_refused(&s, &c, cp, "learner.theta", |c| {
        for i in [0, 3, 5] {
            c.learner.theta[lambda + i] = -1.0;
        }
    });
    edited_is_refused(&s, &c, cp, "learner.theta", |c| {
        c.learner.theta[sigma + 2] = -0.1
    });
    edited_is_refused(&s, &c, cp, "learner.theta", |c| {
        c.learner.theta[0] = f64::NAN
    });
    // Vectors that do not fit the learner.
    edited_is_refused(&s, &c, cp, "learner", |c| c.learner.theta.push(0.0));
}

#[test]
fn a_damaged_checkpoint_file_is_an_error_not_a_panic() {
    let (s, c) = small();
    let text = synthetic(&s, &c).to_ron().unwrap();
    let d = dir("damaged");
    // Truncated at several points.
    for cut in [0, 1, text.len() / 3, text.len() / 2, text.len() - 2] {
        let path = d.join(format!("truncated_{cut}.ron"));
        std::fs::write(&path, &text[..cut]).unwrap();
        let e = LearningCheckpoint::read(&path).unwrap_err();
        assert!(matches!(e, AppError::Checkpoint { .. }), "{e}");
        assert!(e.to_string().contains("truncated_"), "{e}");
    }
    // A misspelt field, and a field of the wrong type, are named.
    let path = d.join("misspelt.ron");
    std::fs::write(
        &path,
        text.replacen("plant_word_pos", "plant_word_position", 1),
    )
    .unwrap();
    let e = LearningCheckpoint::read(&path).unwrap_err().to_string();
    assert!(e.contains("plant_word_position"), "{e}");
    let path = d.join("wrong_type.ron");
    std::fs::write(&path, text.replacen("step: 20", "step: -20", 1)).unwrap();
    let e = LearningCheckpoint::read(&path).unwrap_err().to_string();
    assert!(e.contains("(in `step`)"), "{e}");
    // A truncated vector is named by its path.
    let cut = text.find("lambda: [").unwrap() + 20;
    let path = d.join("truncated_vector.ron");
    std::fs::write(&path, &text[..cut]).unwrap();
    let e = LearningCheckpoint::read(&path).unwrap_err().to_string();
    assert!(e.contains("(in `policy.warm.lambda`)"), "{e}");
    // Through the CLI's entry point: a missing file, a damaged file, --theta with it.
    let scenario: PathBuf = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/wmr_paper.ron").into();
    let options = |resume: &Path, theta: Option<PathBuf>| LearnOptions {
        method: None,
        scenario: Some(scenario.clone()),
        transitions: None,
        hessian: None,
        seed: None,
        step_size: None,
        max_step_norm: None,
        symmetric_m: false,
        theta,
        first_update: 0,
        resume: Some(resume.to_path_buf()),
        out: d.join("out"),
        progress: false,
    };
    let truncated = d.join(format!("truncated_{}.ron", text.len() / 2));
    assert!(matches!(
        learn(&options(&truncated, None)),
        Err(AppError::Checkpoint { .. })
    ));
    assert!(matches!(
        learn(&options(&d.join("missing.ron"), None)),
        Err(AppError::Read { .. })
    ));
    let e = learn(&options(&truncated, Some(scenario.clone()))).unwrap_err();
    assert!(e.to_string().contains("--theta"), "{e}");
}

/// `learn`'s options for the small run (70 transitions) of the scenario file `scenario`.
fn small_cli(scenario: &Path, out: PathBuf, resume: Option<PathBuf>) -> LearnOptions {
    LearnOptions {
        method: None,
        scenario: Some(scenario.to_path_buf()),
        transitions: Some(70),
        hessian: None,
        seed: None,
        step_size: None,
        max_step_norm: None,
        symmetric_m: false,
        theta: None,
        first_update: 0,
        resume,
        out,
        progress: false,
    }
}

#[test]
fn the_cli_continues_learning_csv_theta_files_and_laps() {
    // `learn` straight through, then `learn --resume` from the straight run's
    // checkpoint of update 1 in a folder that holds what an interrupted run leaves (the
    // checkpoint, learning.csv with rows up to update 2): the files are the straight
    // run's.
    let (s, _) = small();
    let d = dir("cli");
    let scenario = d.join("scenario.ron");
    std::fs::write(&scenario, ron::to_string(&s).unwrap()).unwrap();
    let options = |out: PathBuf, resume: Option<PathBuf>| small_cli(&scenario, out, resume);
    let (a, b) = (d.join("straight"), d.join("resumed"));
    let straight = learn(&options(a.clone(), None)).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    std::fs::copy(a.join("checkpoint_001.ron"), b.join("checkpoint_001.ron")).unwrap();
    std::fs::copy(a.join("learning.csv"), b.join("learning.csv")).unwrap();
    // Settings not given are the checkpoint's (transitions 70 is given and matches).
    let resumed = learn(&options(b.clone(), Some(b.join("checkpoint_001.ron")))).unwrap();
    assert_eq!(bits(&resumed.theta), bits(&straight.theta));
    assert_eq!(resumed.lap_costs, straight.lap_costs);
    for file in [
        "learning.csv",
        "laps.csv",
        "theta_002.ron",
        "checkpoint_002.ron",
    ] {
        assert_eq!(
            std::fs::read_to_string(a.join(file)).unwrap(),
            std::fs::read_to_string(b.join(file)).unwrap(),
            "{file}"
        );
    }
    // A given setting that differs is refused before anything runs.
    let mut wrong = options(b.clone(), Some(b.join("checkpoint_001.ron")));
    wrong.transitions = Some(90);
    let e = learn(&wrong).unwrap_err();
    assert!(e.to_string().contains("`transitions`"), "{e}");
}

#[test]
fn a_resume_that_stops_early_leaves_every_newer_checkpoint_resumable() {
    // A straight run (updates 0, 1, 2), then a resume from its first checkpoint into the
    // same folder that fails at its first update (theta_001.ron cannot be written): the
    // rows of updates 1 and 2 stay in learning.csv, and the newest checkpoint still
    // resumes to the straight run's files.
    let (s, _) = small();
    let d = dir("early-stop");
    let scenario = d.join("scenario.ron");
    std::fs::write(&scenario, ron::to_string(&s).unwrap()).unwrap();
    let options = |out: PathBuf, resume: Option<PathBuf>| small_cli(&scenario, out, resume);
    let (a, b) = (d.join("straight"), d.join("stopped"));
    learn(&options(a.clone(), None)).unwrap();
    let straight_csv = std::fs::read_to_string(a.join("learning.csv")).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    for file in ["checkpoint_000.ron", "checkpoint_002.ron", "learning.csv"] {
        std::fs::copy(a.join(file), b.join(file)).unwrap();
    }
    std::fs::create_dir_all(b.join("theta_001.ron")).unwrap();
    let e = learn(&options(b.clone(), Some(b.join("checkpoint_000.ron")))).unwrap_err();
    assert!(matches!(e, AppError::Write { .. }), "{e}");
    assert_eq!(
        std::fs::read_to_string(b.join("learning.csv")).unwrap(),
        straight_csv,
        "the rows of the newer checkpoints are kept"
    );
    std::fs::remove_dir(b.join("theta_001.ron")).unwrap();
    learn(&options(b.clone(), Some(b.join("checkpoint_002.ron")))).unwrap();
    for file in ["learning.csv", "laps.csv"] {
        assert_eq!(
            std::fs::read_to_string(a.join(file)).unwrap(),
            std::fs::read_to_string(b.join(file)).unwrap(),
            "{file}"
        );
    }
    // A checkpoint renamed to another update's number is refused before anything is
    // written.
    std::fs::copy(a.join("checkpoint_001.ron"), b.join("checkpoint_004.ron")).unwrap();
    let e = learn(&options(b.clone(), Some(b.join("checkpoint_004.ron")))).unwrap_err();
    assert!(e.to_string().contains("`learner.updates`"), "{e}");
    assert_eq!(
        std::fs::read_to_string(b.join("learning.csv")).unwrap(),
        straight_csv
    );
}
