//! The projection inside the learning loop: an LQR whose true `h_13` is negative, learned
//! under the constraint `h_13 >= 0` (and `H` PSD). Every update is feasible, the SDP is
//! solved when the Newton step leaves the set, and the reports say so.

mod common;
use common::*;
use rl_lstdq::lqr::{LqrProblem, QuadraticQ};
use rl_lstdq::{
    Learner, LearnerSettings, ProjectionOutcome, PsdBlock, SdpStatus, StepConstraints, Transition,
};

#[test]
fn constrained_learning_stays_feasible_and_reports_projections() {
    let lqr = LqrProblem::new(
        2,
        1,
        &[1.0, 0.1, 0.0, 1.0],
        &[-0.005, -0.1],
        &[1.0, 0.0, 0.0, 1.0],
        &[0.1],
        &[1e-2, 0.0, 0.0, 4e-2],
        0.9,
    )
    .unwrap();
    let truth = lqr.true_parameters().unwrap();
    assert!(truth[2] < 0.0 && truth[4] < 0.0, "{truth:?}");
    let mut theta0 = initial_theta(&truth);
    theta0[2] = 0.1;
    let q = QuadraticQ::new(2, 1, 0.9, &theta0).unwrap();
    let constraints = StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(3, 0)],
        nonnegative: vec![2],
    };
    let settings = LearnerSettings {
        exploration_std: vec![1.0],
        seed: 4,
        constraints,
        ..LearnerSettings::default()
    };
    let mut l = Learner::new(q, settings).unwrap();
    let noise = Noise::Fixed(lqr.noise_sigma_points().unwrap());
    let mut r = rng(41);
    let mut projected = 0;
    for _ in 0..6 {
        let batch = collect(&mut l, &lqr, &mut r, 25, &noise);
        for (s, a, c, s1) in &batch {
            l.record(&Transition {
                state: s,
                action: a,
                cost: *c,
                next_state: s1,
            })
            .unwrap();
        }
        let rep = l.update().unwrap();
        assert!(rep.theta_after[2] >= 0.0);
        assert!(rep.projection.min_eigenvalue_after.unwrap() >= -1e-12);
        assert_eq!(rep.projection.step_before, rep.newton_step);
        let theta_plus_f = rep.theta_before[2] + rep.newton_step[2];
        if theta_plus_f < 0.0 {
            assert_eq!(rep.projection.outcome, ProjectionOutcome::Projected);
            assert_eq!(rep.projection.sdp_status, SdpStatus::Solved);
            assert!(
                rep.theta_after[2] < 1e-8,
                "h_13 sits on its bound: {}",
                rep.theta_after[2]
            );
            projected += 1;
        }
    }
    assert!(projected >= 3, "{projected} projected updates");
    assert_eq!(l.projection_fallbacks(), 0);
    // theta moved towards the constrained fixed point, away from theta0.
    assert!(max_abs_diff(l.theta(), &theta0) > 0.1);
}
