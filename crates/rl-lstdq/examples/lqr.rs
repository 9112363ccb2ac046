//! Runs second-order LSTDQ on the double-integrator LQR alone and compares the learned
//! parameters with the closed-form `theta*`.
//!
//! ```text
//! cargo run -p rl-lstdq --example lqr -- [--updates N] [--batch B] [--seed S]
//!                                        [--noise none|sigma|gaussian] [--alpha A]
//! ```
//!
//! The plant runs in episodes of 20 steps from `x0 ~ N(0, I)`; the action is the
//! learner's `clip(pi(x) + e)`, `e ~ N(0, 1)`. With `--noise sigma` every step is followed
//! by the `2n` sigma-point successors (empirical covariance exactly `W`), so `theta*` is an
//! exact root of every batch; with `--noise gaussian` one successor with `w ~ N(0, W)`.
//! One line per update goes to stdout (the learner's log), then the final error.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::StandardNormal;
use rl_lstdq::lqr::{LqrProblem, QuadraticQ};
use rl_lstdq::{Learner, LearnerSettings, PsdBlock, RecordOutcome, StepConstraints, Transition};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut updates = 8usize;
    let mut batch = 100usize;
    let mut seed = 1u64;
    let mut noise = String::from("sigma");
    let mut alpha = 1.0f64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--updates" => updates = value()?.parse()?,
            "--batch" => batch = value()?.parse()?,
            "--seed" => seed = value()?.parse()?,
            "--noise" => noise = value()?,
            "--alpha" => alpha = value()?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let w_scale = if noise == "none" { 0.0 } else { 1e-2 };
    let w = [w_scale, 0.0, 0.0, 4.0 * w_scale];
    let lqr = LqrProblem::new(
        2,
        1,
        &[1.0, 0.1, 0.0, 1.0],
        &[0.005, 0.1],
        &[1.0, 0.0, 0.0, 1.0],
        &[0.1],
        &w,
        0.9,
    )?;
    let truth = lqr.true_parameters()?;
    let mut theta0: Vec<f64> = truth.iter().map(|v| 1.3 * v).collect();
    // Perturb the off-diagonal entries too, so that the initial policy is not optimal.
    theta0[1] += 0.2;
    theta0[4] -= 0.1;
    theta0[6] = 0.0;
    let approx = QuadraticQ::new(2, 1, 0.9, &theta0)?;
    let settings = LearnerSettings {
        step_size: alpha,
        exploration_std: vec![1.0],
        seed,
        batch_size: batch,
        constraints: StepConstraints {
            psd_blocks: vec![PsdBlock::contiguous(3, 0)],
            nonnegative: if w_scale > 0.0 {
                vec![approx.constant_index()]
            } else {
                vec![]
            },
        },
        ..LearnerSettings::default()
    };
    let mut learner = Learner::new(approx, settings)?;
    learner.set_log(Box::new(std::io::stdout()));
    let successors: Vec<Vec<f64>> = match noise.as_str() {
        "none" => vec![vec![0.0, 0.0]],
        "sigma" => lqr.noise_sigma_points()?,
        "gaussian" => Vec::new(),
        other => return Err(format!("unknown noise {other}").into()),
    };
    let mut rng = ChaCha20Rng::seed_from_u64(seed.wrapping_add(1000));
    let normal = |rng: &mut ChaCha20Rng| -> f64 { rng.sample(StandardNormal) };
    let mut x: Vec<f64> = (0..2).map(|_| normal(&mut rng)).collect();
    let mut step = 0usize;
    for _ in 0..updates {
        while !learner.batch_is_full() {
            let mut a = vec![0.0];
            if learner.act(&x, &mut a)?.is_err() {
                a = vec![0.0]; // fallback action
            }
            let cost = lqr.stage_cost(&x, &a)?;
            let mut next = Vec::new();
            if successors.is_empty() {
                let wk = [0.1 * normal(&mut rng), 0.2 * normal(&mut rng)];
                next.push(lqr.next_state(&x, &a, &wk)?);
            } else {
                for wk in &successors {
                    next.push(lqr.next_state(&x, &a, wk)?);
                }
            }
            for s1 in &next {
                let t = Transition {
                    state: &x,
                    action: &a,
                    cost,
                    next_state: s1,
                };
                if let RecordOutcome::Dropped(why) = learner.record(&t)? {
                    eprintln!("dropped: {why:?}");
                }
            }
            step += 1;
            x = if step.is_multiple_of(20) {
                (0..2).map(|_| normal(&mut rng)).collect()
            } else {
                next[0].clone()
            };
        }
        learner.update()?;
    }
    let err = learner
        .theta()
        .iter()
        .zip(&truth)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("theta   = {:?}", learner.theta());
    println!("theta*  = {truth:?}");
    println!(
        "max |theta - theta*| = {err:.3e} after {updates} updates, {} dropped",
        learner.dropped_total()
    );
    Ok(())
}
