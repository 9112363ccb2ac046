//! Shared set-up of the integration tests: a double-integrator LQR.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::StandardNormal;
use rl_lstdq::lqr::{LqrProblem, QuadraticQ};
use rl_lstdq::{
    Learner, LearnerSettings, PsdBlock, QApproximator, RecordOutcome, StepConstraints, Transition,
    UpdateReport,
};

/// Double integrator, `n = 2`, `m = 1`, `gamma = 0.9`, noise covariance `w_scale * diag(1, 4)`.
pub fn problem(w_scale: f64) -> LqrProblem {
    LqrProblem::new(
        2,
        1,
        &[1.0, 0.1, 0.0, 1.0],
        &[0.005, 0.1],
        &[1.0, 0.0, 0.0, 1.0],
        &[0.1],
        &[w_scale, 0.0, 0.0, 4.0 * w_scale],
        0.9,
    )
    .unwrap()
}

/// `theta*` perturbed: the `H` entries scaled by 1.3, off-diagonal ones shifted, `c` set to 0.
pub fn initial_theta(true_theta: &[f64]) -> Vec<f64> {
    let mut t: Vec<f64> = true_theta.iter().map(|v| 1.3 * v).collect();
    t[1] += 0.2;
    t[4] -= 0.1;
    let last = t.len() - 1;
    t[last] = 0.0;
    t
}

/// A learner on the LQR problem; `c >= 0` and `H` PSD as step constraints when asked.
pub fn learner(theta0: &[f64], seed: u64, constrained: bool) -> Learner<QuadraticQ> {
    let q = QuadraticQ::new(2, 1, 0.9, theta0).unwrap();
    let constraints = if constrained {
        StepConstraints {
            psd_blocks: vec![PsdBlock::contiguous(3, 0)],
            nonnegative: vec![q.constant_index()],
        }
    } else {
        StepConstraints::none()
    };
    let settings = LearnerSettings {
        exploration_std: vec![1.0],
        seed,
        constraints,
        batch_size: 100,
        ..LearnerSettings::default()
    };
    Learner::new(q, settings).unwrap()
}

/// `(s, a, L, s+)` owned.
pub type OwnedTransition = (Vec<f64>, Vec<f64>, f64, Vec<f64>);

/// Process noise of the test data.
#[derive(Debug, Clone)]
pub enum Noise {
    /// One successor per listed noise vector for every `(x, u)`.
    Fixed(Vec<Vec<f64>>),
    /// One successor with fresh `w ~ N(0, diag(std^2))`.
    Gaussian([f64; 2]),
}

/// Transitions of one batch: `groups` states `x ~ N(0, I)` (from `rng`), the learner's
/// explored action, and the successors given by `noise`.
pub fn collect<A: QApproximator>(
    learner: &mut Learner<A>,
    lqr: &LqrProblem,
    rng: &mut ChaCha20Rng,
    groups: usize,
    noise: &Noise,
) -> Vec<OwnedTransition> {
    let mut out = Vec::new();
    for _ in 0..groups {
        let x: Vec<f64> = (0..2)
            .map(|_| rng.sample::<f64, _>(StandardNormal))
            .collect();
        let mut a = vec![0.0];
        learner.act(&x, &mut a).unwrap().unwrap();
        let cost = lqr.stage_cost(&x, &a).unwrap();
        let ws = match noise {
            Noise::Fixed(ws) => ws.clone(),
            Noise::Gaussian(sd) => vec![
                sd.iter()
                    .map(|s| s * rng.sample::<f64, _>(StandardNormal))
                    .collect(),
            ],
        };
        for w in &ws {
            out.push((
                x.clone(),
                a.clone(),
                cost,
                lqr.next_state(&x, &a, w).unwrap(),
            ));
        }
    }
    out
}

/// Runs `updates` updates; returns the reports. `threads = 0` records sequentially.
pub fn run<A: QApproximator + Clone + Send>(
    learner: &mut Learner<A>,
    lqr: &LqrProblem,
    data_seed: u64,
    updates: usize,
    groups: usize,
    noise: &Noise,
    threads: usize,
) -> Vec<UpdateReport> {
    let mut rng = ChaCha20Rng::seed_from_u64(data_seed);
    let mut reports = Vec::new();
    for _ in 0..updates {
        let batch = collect(learner, lqr, &mut rng, groups, noise);
        let ts: Vec<Transition<'_>> = batch
            .iter()
            .map(|(s, a, l, s1)| Transition {
                state: s,
                action: a,
                cost: *l,
                next_state: s1,
            })
            .collect();
        if threads == 0 {
            for t in &ts {
                assert!(matches!(
                    learner.record(t).unwrap(),
                    RecordOutcome::Recorded { .. }
                ));
            }
        } else {
            for o in learner.record_parallel(&ts, threads).unwrap() {
                assert!(matches!(o, RecordOutcome::Recorded { .. }));
            }
        }
        reports.push(learner.update().unwrap());
    }
    reports
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Seeded ChaCha20 for test data.
pub fn rng(seed: u64) -> ChaCha20Rng {
    ChaCha20Rng::seed_from_u64(seed)
}
