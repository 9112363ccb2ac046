//! The closed-loop learner on the robot: one update (batches of 100 recorded transitions;
//! 115 steps leave room for dropped ones) moves theta, the
//! projected step keeps `Lambda` PSD and `sigma >= 0`, with the exact and with the
//! paper's Hessian; the same seed gives the same theta, bit for bit; a symmetric `M`
//! stays symmetric and removes `A`'s antisymmetric null directions.

use rl_lstdq::HessianKind;
use rl_rnmpc::Scenario;
use rl_rnmpc::learn::{LearnOptions, learn};
use rl_rnmpc::scenario::ThetaSpec;
use rnmpc_model::linalg::symmetric_eigenvalues;

fn options(hessian: HessianKind, alpha: f64, out: &str) -> LearnOptions {
    LearnOptions {
        method: None,
        scenario: Some(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/wmr_paper.ron").into()),
        transitions: Some(115),
        hessian: Some(hessian),
        seed: None,
        step_size: Some(alpha),
        max_step_norm: None,
        symmetric_m: false,
        theta: None,
        first_update: 0,
        resume: None,
        out: std::env::temp_dir().join(out),
        progress: false,
    }
}

fn check_feasible(theta: &[f64]) {
    let spec = ThetaSpec::from_canonical(15, theta).unwrap();
    let eig = symmetric_eigenvalues(3, &spec.lambda_matrix()).unwrap();
    assert!(eig[0] >= -1e-10, "Lambda eigenvalues {eig:?}");
    assert!(
        spec.sigma.iter().all(|s| *s >= 0.0),
        "sigma {:?}",
        spec.sigma
    );
}

#[test]
fn one_update_moves_theta_and_stays_feasible() {
    let initial = Scenario::paper().unwrap().theta.to_canonical();
    for (hessian, name) in [
        (HessianKind::Exact, "exact"),
        (HessianKind::Approximate, "paper"),
    ] {
        let out = format!("rl-rnmpc-learning-test-{name}");
        let summary = learn(&options(hessian, 1e-2, &out)).unwrap();
        assert_eq!(summary.updates.len(), 1, "{name}");
        let u = &summary.updates[0];
        assert_eq!(u.theta_before, initial);
        let moved: f64 = u
            .theta_after
            .iter()
            .zip(&initial)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(moved > 0.0, "{name}: theta did not move");
        check_feasible(&u.theta_after);
        // A 75-parameter A of rank below 75 (three directions of M never matter, sigma_1
        // sees no active constraint): the pseudo-inverse drops them.
        assert!(
            u.conditioning.numerical_rank < 75,
            "{name}: rank {}",
            u.conditioning.numerical_rank
        );
        assert_eq!(u.transitions_used, 100, "{name}");
        // The checkpoint and the CSV were written, and the checkpoint reads back.
        let dir = std::env::temp_dir().join(&out);
        let text = std::fs::read_to_string(dir.join("theta_000.ron")).unwrap();
        let back: ThetaSpec = ron::from_str(&text).unwrap();
        assert_eq!(back.to_canonical(), u.theta_after);
        let csv = std::fs::read_to_string(dir.join("learning.csv")).unwrap();
        assert_eq!(csv.lines().count(), 2);
        eprintln!(
            "{name}: max |dtheta| {moved:.3e}, rank {}, mean TD {:.4e}, dropped {}",
            u.conditioning.numerical_rank, u.mean_td_error, u.dropped
        );
    }
}

#[test]
fn same_seed_same_theta_bit_for_bit() {
    let a = learn(&options(
        HessianKind::Exact,
        1e-2,
        "rl-rnmpc-learning-seed-a",
    ))
    .unwrap();
    let b = learn(&options(
        HessianKind::Exact,
        1e-2,
        "rl-rnmpc-learning-seed-b",
    ))
    .unwrap();
    assert_eq!(a.theta, b.theta);
    assert_eq!(a.lap_costs, b.lap_costs);
}

#[test]
fn a_symmetric_m_stays_symmetric_and_leaves_one_null_direction() {
    let mut o = options(HessianKind::Exact, 1e-2, "rl-rnmpc-learning-symmetric-m");
    o.symmetric_m = true;
    let summary = learn(&o).unwrap();
    let u = &summary.updates[0];
    // reported in the canonical order, with M symmetric
    assert_eq!(u.theta_after.len(), 75);
    let m = &u.theta_after[..9];
    for a in 0..3 {
        for b in 0..3 {
            assert_eq!(m[a * 3 + b], m[b * 3 + a], "M is not symmetric: {m:?}");
        }
    }
    assert!(m.iter().any(|v| *v != 0.0), "M did not move");
    check_feasible(&u.theta_after);
    // 72 parameters: sigma_1 sees no active constraint, the antisymmetric part of M is
    // gone (75 parameters: rank 71)
    assert_eq!(u.conditioning.numerical_rank, 71);
    // the checkpoint records the choice: resuming without it would be refused
    let dir = std::env::temp_dir().join("rl-rnmpc-learning-symmetric-m");
    let text = std::fs::read_to_string(dir.join("checkpoint_000.ron")).unwrap();
    assert!(
        text.contains("symmetric_m: true"),
        "{}",
        &text[..400.min(text.len())]
    );
}
