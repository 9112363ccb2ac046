//! The deterministic policy gradient on a discounted LQR: from a wrong gain, the learner
//! converges to the optimal gain of the Riccati equation.

use rand::SeedableRng;
use rand_chacha::ChaCha20Rng;
use rand_distr::{Distribution, Normal};
use rl_lstdq::lqr::{LinearPolicy, LqrProblem};
use rl_lstdq::{DpgLearner, DpgRecordOutcome, DpgSettings, GradientKind, PolicyApproximator};

/// A scalar-input, two-state problem: `x+ = A x + B u + w`.
fn problem() -> LqrProblem {
    LqrProblem::new(
        2,
        1,
        &[1.0, 0.1, 0.0, 0.9],
        &[0.0, 0.1],
        &[1.0, 0.0, 0.0, 0.5],
        &[0.1],
        &[1e-4, 0.0, 0.0, 1e-4],
        0.9,
    )
    .unwrap()
}

/// Runs `updates` batches of `batch` transitions, restarting the state from a fresh draw
/// every 50 steps (the LQR's state decays to the noise level), and returns the gain.
fn learn(gradient: GradientKind, updates: usize, batch: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let lqr = problem();
    let truth = lqr.solve().unwrap().gain;
    let start: Vec<f64> = truth.iter().map(|k| 0.5 * k).collect();
    let policy = LinearPolicy::new(2, 1, 0.9, &start).unwrap();
    let settings = DpgSettings {
        step_size: match gradient {
            GradientKind::Natural => 0.8,
            GradientKind::Vanilla => 20.0,
        },
        step_size_decay: 0.93,
        batch_size: batch,
        exploration_std: vec![0.3],
        seed,
        gradient,
        damping: 0.0,
        max_policy_change: Some(0.5),
        ..DpgSettings::default()
    };
    let mut learner = DpgLearner::new(policy, settings).unwrap();
    let mut rng = ChaCha20Rng::seed_from_u64(seed);
    let start_state = Normal::new(0.0, 1.0).unwrap();
    let noise = Normal::new(0.0, 1e-2).unwrap();
    let mut x = vec![start_state.sample(&mut rng), start_state.sample(&mut rng)];
    let mut t = 0;
    while learner.updates_done() < updates {
        let mut u = [0.0];
        learner.act(&x, &mut u).unwrap().unwrap();
        let cost = lqr.stage_cost(&x, &u).unwrap();
        let w = [noise.sample(&mut rng), noise.sample(&mut rng)];
        let next = lqr.next_state(&x, &u, &w).unwrap();
        assert_eq!(
            learner.record(cost, &next).unwrap(),
            DpgRecordOutcome::Recorded
        );
        t += 1;
        x = if t % 50 == 0 {
            vec![start_state.sample(&mut rng), start_state.sample(&mut rng)]
        } else {
            next
        };
        if learner.batch_is_full() {
            learner.update().unwrap();
        }
    }
    (learner.approximator().parameters().to_vec(), truth)
}

#[test]
fn natural_gradient_converges_to_the_riccati_gain() {
    let (gain, truth) = learn(GradientKind::Natural, 40, 2000, 3);
    for (k, t) in gain.iter().zip(&truth) {
        assert!(
            (k - t).abs() < 0.04 * t.abs().max(0.1),
            "learned {gain:?}, optimal {truth:?}"
        );
    }
}

#[test]
fn vanilla_gradient_moves_towards_the_riccati_gain() {
    let lqr = problem();
    let truth = lqr.solve().unwrap().gain;
    let start: Vec<f64> = truth.iter().map(|k| 0.5 * k).collect();
    let (gain, _) = learn(GradientKind::Vanilla, 20, 500, 5);
    let dist = |a: &[f64]| {
        a.iter()
            .zip(&truth)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    assert!(
        dist(&gain) < 0.5 * dist(&start),
        "learned {gain:?} from {start:?}, optimal {truth:?}"
    );
}

#[test]
fn record_without_an_action_is_an_error() {
    let policy = LinearPolicy::new(2, 1, 0.9, &[0.0, 0.0]).unwrap();
    let settings = DpgSettings {
        exploration_std: vec![0.1],
        ..DpgSettings::default()
    };
    let mut learner = DpgLearner::new(policy, settings).unwrap();
    assert!(learner.record(1.0, &[0.0, 0.0]).is_err());
    assert!(learner.update().is_err(), "an empty batch cannot update");
    let bad = DpgSettings {
        exploration_std: vec![0.1, 0.1],
        ..DpgSettings::default()
    };
    let policy = LinearPolicy::new(2, 1, 0.9, &[0.0, 0.0]).unwrap();
    assert!(DpgLearner::new(policy, bad).is_err());
}

/// At the optimal gain the gradient is zero: the critic's `w` is noise, and the
/// shrinkage takes away most of the step it would otherwise make. Away from it the
/// evidence is overwhelming and the step is kept.
#[test]
fn shrinkage_stops_steps_the_data_do_not_support() {
    let lqr = problem();
    let truth = lqr.solve().unwrap().gain;
    let run = |gain: &[f64], shrinkage: bool| {
        let policy = LinearPolicy::new(2, 1, 0.9, gain).unwrap();
        let settings = DpgSettings {
            batch_size: 400,
            exploration_std: vec![0.3],
            seed: 11,
            damping: 0.0,
            shrinkage,
            ..DpgSettings::default()
        };
        let mut learner = DpgLearner::new(policy, settings).unwrap();
        let mut rng = ChaCha20Rng::seed_from_u64(11);
        let start = Normal::new(0.0, 1.0).unwrap();
        let noise = Normal::new(0.0, 1e-2).unwrap();
        let mut x = vec![start.sample(&mut rng), start.sample(&mut rng)];
        let mut t = 0;
        while !learner.batch_is_full() {
            let mut u = [0.0];
            learner.act(&x, &mut u).unwrap().unwrap();
            let cost = lqr.stage_cost(&x, &u).unwrap();
            let w = [noise.sample(&mut rng), noise.sample(&mut rng)];
            let next = lqr.next_state(&x, &u, &w).unwrap();
            learner.record(cost, &next).unwrap();
            t += 1;
            x = if t % 50 == 0 {
                vec![start.sample(&mut rng), start.sample(&mut rng)]
            } else {
                next
            };
        }
        learner.update().unwrap()
    };
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (plain, shrunk) = (run(&truth, false), run(&truth, true));
    assert_eq!(plain.shrinkage, 1.0);
    assert!(
        norm(&shrunk.projection.step_after) < 0.5 * norm(&plain.projection.step_after),
        "at the optimum: shrinkage {} (T^2 {:?})",
        shrunk.shrinkage,
        shrunk.evidence
    );
    let far: Vec<f64> = truth.iter().map(|k| 0.5 * k).collect();
    let shrunk = run(&far, true);
    assert!(
        shrunk.shrinkage > 0.9,
        "far from it: {} ({:?})",
        shrunk.shrinkage,
        shrunk.evidence
    );
}
