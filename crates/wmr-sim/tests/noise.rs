//! The plant's disturbances: statistics, determinism per seed, common random numbers.

mod common;

use common::Robot;
use wmr_sim::noise::{DisturbanceStream, GaussianStream, NoiseLevels};

const LEVELS: NoiseLevels = NoiseLevels {
    std_d1: 0.2,
    std_d2: 0.4,
    mean_d1: 0.0,
    mean_d2: 0.0,
};

#[test]
fn statistics_over_1e5_draws_match_the_spec() {
    let n = 100_000;
    let mut s = DisturbanceStream::plant(7, LEVELS);
    let (mut sum, mut sq, mut cross) = ([0.0; 2], [0.0; 2], 0.0);
    for _ in 0..n {
        let d = s.draw();
        for i in 0..2 {
            sum[i] += d[i];
            sq[i] += d[i] * d[i];
        }
        cross += d[0] * d[1];
    }
    let nf = n as f64;
    for (i, std) in [0.2, 0.4].into_iter().enumerate() {
        let mean = sum[i] / nf;
        let var = sq[i] / nf - mean * mean;
        // 4 standard errors: the mean's is std / sqrt(n), the variance's std^2 sqrt(2 / n).
        assert!(
            mean.abs() < 4.0 * std / nf.sqrt(),
            "mean of d{} = {mean}",
            i + 1
        );
        let var_tol = 4.0 * std * std * (2.0 / nf).sqrt();
        assert!(
            (var - std * std).abs() < var_tol,
            "var of d{} = {var}",
            i + 1
        );
    }
    let corr = cross / nf / (0.2 * 0.4);
    assert!(corr.abs() < 4.0 / nf.sqrt(), "correlation {corr}");
}

fn trajectory(seed: u64) -> Vec<[f64; 3]> {
    let mut scenario = Robot::paper();
    scenario.seeds.base = seed;
    let mut plant = scenario.plant();
    let mut x = scenario.initial_state;
    (0..200)
        .map(|_| {
            x = plant.step(&x, &[0.4, 0.1]).0;
            x
        })
        .collect()
}

#[test]
fn same_seed_same_trajectory_different_seed_different_one() {
    let a = trajectory(11);
    assert_eq!(a, trajectory(11));
    let b = trajectory(12);
    assert_ne!(a, b);
    let gap = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .fold(0.0, f64::max);
    assert!(
        gap > 0.05,
        "different seeds should drift apart, max gap {gap}"
    );
}

#[test]
fn the_first_draws_of_a_seed_are_pinned() {
    // Regression pin: a change of generator, stream layout or Gaussian transform changes
    // every reproduced number; this test says so first.
    let mut s = GaussianStream::<2>::new(20240601, 0, [1.0, 1.0]);
    let first = s.draw();
    assert_eq!(first, [0.4342861325761442, 1.254001539615415]);
    let mut again = GaussianStream::<2>::new(20240601, 0, [1.0, 1.0]);
    assert_eq!(first, again.draw());
    let mut other_stream = GaussianStream::<2>::new(20240601, 1, [1.0, 1.0]);
    assert_ne!(first, other_stream.draw());
}

#[test]
fn the_plant_shares_d2_between_turn_rate_and_heading() {
    let scenario = Robot::paper();
    let plant = scenario.plant();
    let x = [0.0, 0.0, 0.0];
    let u = [0.5, 0.2];
    let clean = plant.transition(&x, &u, [0.0, 0.0]);
    let bumped = plant.transition(&x, &u, [0.0, 0.1]);
    // d2 = 0.1 adds v d2 to the turn rate (Ts v d2 of heading over the RK4 step) and
    // Ts v d2 directly: 2 Ts v d2 in all.
    let expected = 2.0 * 0.2 * 0.5 * 0.1;
    assert!((bumped[2] - clean[2] - expected).abs() < 1e-14);
}

#[test]
fn a_stream_moved_to_a_word_position_continues_bit_for_bit() {
    // Ziggurat draws consume a variable number of words: positions after 1..40 draws
    // land at every offset within ChaCha's 64-word buffer.
    let mut straight = DisturbanceStream::plant(11, LEVELS);
    let mut positions = Vec::new();
    let mut draws = Vec::new();
    for _ in 0..200 {
        positions.push(straight.word_pos());
        draws.push(straight.draw());
    }
    for start in [0, 1, 7, 33, 150] {
        let mut resumed = DisturbanceStream::plant(11, LEVELS);
        resumed.set_word_pos(positions[start]);
        for expected in &draws[start..start + 40] {
            let d = resumed.draw();
            assert_eq!(
                d.map(f64::to_bits),
                expected.map(f64::to_bits),
                "from {start}"
            );
        }
    }
    let s = Robot::paper();
    let (mut a, mut b) = (s.plant(), s.plant());
    let x = s.initial_state;
    for _ in 0..5 {
        a.step(&x, &[0.5, 0.0]);
    }
    b.set_noise_word_pos(a.noise_word_pos());
    assert_eq!(a.step(&x, &[0.5, 0.0]), b.step(&x, &[0.5, 0.0]));
}

#[test]
fn a_mean_shifts_every_draw_of_the_same_seed() {
    let shifted = NoiseLevels {
        mean_d1: -0.1,
        mean_d2: 0.05,
        ..LEVELS
    };
    let mut a = DisturbanceStream::plant(11, LEVELS);
    let mut b = DisturbanceStream::plant(11, shifted);
    let (mut sum, n) = ([0.0; 2], 20_000);
    for _ in 0..n {
        let (x, y) = (a.draw(), b.draw());
        assert!((y[0] - x[0] + 0.1).abs() < 1e-15);
        assert!((y[1] - x[1] - 0.05).abs() < 1e-15);
        sum[0] += y[0];
        sum[1] += y[1];
    }
    // Sample means within 4 standard errors of the set means.
    assert!((sum[0] / n as f64 + 0.1).abs() < 4.0 * 0.2 / (n as f64).sqrt());
    assert!((sum[1] / n as f64 - 0.05).abs() < 4.0 * 0.4 / (n as f64).sqrt());
}
