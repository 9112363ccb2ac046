//! The study (`rl_rnmpc::study`): its runs are independent jobs, so one worker thread and
//! two give the same numbers, bit for bit; the held-out evaluation pairs every candidate
//! on the same disturbances; and its data files hold what they claim.

use rl_rnmpc::Scenario;
use rl_rnmpc::learn::LearningConfig;
use rl_rnmpc::policy_gradient::DpgConfig;
use rl_rnmpc::scenario::LearningMethod;
use rl_rnmpc::study::{
    EvaluationPlan, RunKind, Study, StudyOptions, learned_name, prediction_steps, run_study,
    write_data,
};

fn options(jobs: usize) -> StudyOptions {
    let scenario = Scenario::paper().expect("the shipped scenario");
    let mut learning = LearningConfig::from_scenario(&scenario);
    learning.transitions = 200; // two updates of 100
    let mut dpg = DpgConfig::from_scenario(&scenario);
    dpg.transitions = 200;
    dpg.settings.batch_size = 100;
    StudyOptions {
        scenario,
        laps: 1,
        learning,
        dpg,
        methods: LearningMethod::ALL.to_vec(),
        seeds: vec![20240601],
        evaluation: Some(EvaluationPlan {
            seeds: vec![1, 2],
            laps: 1,
            sweep: false,
        }),
        jobs: Some(jobs),
        progress: false,
    }
}

/// Every number of a study except the measured times.
fn numbers(study: &Study) -> Vec<u64> {
    let mut v = Vec::new();
    for s in &study.seeds {
        v.push(s.seed);
        for l in &s.learners {
            v.extend(l.theta.iter().map(|x| x.to_bits()));
            for u in &l.updates {
                v.extend(u.theta_after.iter().map(|x| x.to_bits()));
                v.push(u.rms_td_error.to_bits());
            }
        }
        for r in &s.runs {
            for st in &r.steps {
                v.extend(st.state.iter().chain(&st.input).map(|x| x.to_bits()));
                v.push(st.cost.to_bits());
            }
            v.extend(r.iterations.iter().map(|&i| i as u64));
            v.push(r.solves.policy as u64);
            v.push(r.solves.policy_failed as u64);
        }
    }
    if let Some(e) = &study.evaluation {
        for c in &e.candidates {
            for o in &c.seeds {
                v.push(o.mean_cost.to_bits());
                v.push(o.violating_steps as u64);
            }
        }
    }
    v
}

#[test]
fn one_thread_and_two_give_the_same_study_and_the_files_are_complete() {
    let a = run_study(&options(1)).expect("study with one thread");
    let b = run_study(&options(2)).expect("study with two threads");
    assert_eq!(numbers(&a), numbers(&b));

    let s = &a.seeds[0];
    let kinds: Vec<RunKind> = s.runs.iter().map(|r| r.kind).collect();
    assert_eq!(
        kinds,
        [
            RunKind::Nominal,
            RunKind::Robust,
            RunKind::Learning(LearningMethod::Lstdq),
            RunKind::Learning(LearningMethod::Dpg),
        ]
    );
    let initial = options(1).scenario.theta.to_canonical();
    for l in &s.learners {
        assert_eq!(
            l.updates.len(),
            2,
            "{:?}: 200 transitions in batches of 100",
            l.method
        );
        assert_ne!(l.theta, initial, "{:?} moved theta", l.method);
    }
    let (nominal, robust) = (&s.runs[0], &s.runs[1]);
    assert_eq!(robust.steps.len(), 320);
    assert_eq!(
        nominal.steps[5].disturbance, robust.steps[5].disturbance,
        "common random numbers"
    );
    // Predictions at the requested steps of the robust runs, with a PSD position block.
    let keep = prediction_steps(&options(1).scenario);
    assert!(!keep.is_empty());
    assert!(!robust.predictions.is_empty());
    for p in &robust.predictions {
        assert!(keep.contains(&p.step));
        assert_eq!(p.states.len(), 16);
        for c in &p.position_covariance {
            assert!(c[0] >= 0.0 && c[2] >= 0.0 && c[0] * c[2] >= c[1] * c[1] - 1e-12);
        }
    }

    // The evaluation: nmpc, rnmpc and both learned thetas on seeds 1 and 2.
    let e = a.evaluation.as_ref().expect("an evaluation");
    assert_eq!(e.seeds, vec![1, 2]);
    let names: Vec<&str> = e
        .candidates
        .iter()
        .map(|c| c.candidate.name.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "nmpc",
            "rnmpc",
            &learned_name(LearningMethod::Lstdq, 20240601),
            "dpg@20240601"
        ]
    );
    let lstdq = e.get("lstdq@20240601").expect("the LSTDQ candidate");
    assert_eq!(lstdq.candidate.theta, s.learners[0].theta);
    // The unlearned candidate on evaluation seed 1 is not the learning seed's run.
    let rnmpc = e.get("rnmpc").expect("the reference");
    assert_eq!(rnmpc.seeds.len(), 2);
    assert_ne!(rnmpc.seeds[0].mean_cost, robust.laps[0].cost);
    let zero = e.change("rnmpc", "rnmpc").expect("self-change");
    assert_eq!(zero.mean, 0.0);

    let dir = std::env::temp_dir().join(format!("rl-rnmpc-study-test-{}", std::process::id()));
    write_data(&a, &options(1).scenario, &dir).expect("write the data");
    let steps = std::fs::read_to_string(dir.join("steps.csv")).expect("steps.csv");
    // Header + 320 steps of the two closed loops + 200 of each learner.
    assert_eq!(steps.lines().count(), 1 + 2 * 320 + 2 * 200);
    let updates = std::fs::read_to_string(dir.join("updates.csv")).expect("updates.csv");
    let header: Vec<&str> = updates.lines().next().unwrap_or("").split(',').collect();
    assert_eq!(header.len(), 2 + 13 + 75);
    assert_eq!(updates.lines().count(), 1 + 2 * 2);
    let evaluation = std::fs::read_to_string(dir.join("evaluation.csv")).expect("evaluation.csv");
    assert_eq!(
        evaluation.lines().count(),
        1 + 2 * 4,
        "against rnmpc and nmpc"
    );
    let per_seed =
        std::fs::read_to_string(dir.join("evaluation_seeds.csv")).expect("evaluation_seeds.csv");
    assert_eq!(per_seed.lines().count(), 1 + 4 * 2);
    for f in [
        "laps.csv",
        "predictions.csv",
        "solver.csv",
        "reference.csv",
        "obstacles.csv",
        "theta.csv",
        "theta_learned_lstdq_20240601.ron",
        "theta_learned_dpg_20240601.ron",
    ] {
        assert!(
            std::fs::metadata(dir.join(f)).is_ok_and(|m| m.len() > 0),
            "{f} missing"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);

    let mut overlapping = options(1);
    overlapping.evaluation = Some(EvaluationPlan {
        seeds: vec![20240601, 20240602],
        laps: 1,
        sweep: false,
    });
    assert!(
        run_study(&overlapping).is_err(),
        "held-out seeds must differ"
    );
}
