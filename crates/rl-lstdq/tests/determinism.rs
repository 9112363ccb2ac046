//! Same seed, same theta trajectory, bit for bit: sequentially, in parallel, and
//! across thread counts.

mod common;
use common::*;

fn trajectory(seed: u64, threads: usize) -> Vec<Vec<u64>> {
    let lqr = problem(1e-2);
    let truth = lqr.true_parameters().unwrap();
    let mut l = learner(&initial_theta(&truth), seed, true);
    let noise = Noise::Gaussian([0.1, 0.2]);
    run(&mut l, &lqr, 21, 5, 60, &noise, threads)
        .iter()
        .map(|r| r.theta_after.iter().map(|v| v.to_bits()).collect())
        .collect()
}

#[test]
fn same_seed_same_theta_bit_for_bit() {
    let a = trajectory(4, 0);
    let b = trajectory(4, 0);
    assert_eq!(a, b);
    // A different exploration seed gives a different trajectory.
    assert_ne!(a, trajectory(5, 0));
}

#[test]
fn parallel_evaluation_matches_sequential_bit_for_bit() {
    let seq = trajectory(4, 0);
    for threads in [1, 2, 3, 7] {
        assert_eq!(seq, trajectory(4, threads), "threads = {threads}");
    }
}
