//! The SDP projection of the step.

mod common;
use common::rng;
use rand::RngExt;
use rand_distr::StandardNormal;
use rl_lstdq::{
    ProjectionOutcome, ProjectionSettings, PsdBlock, SdpStatus, StepConstraints, StepNorm,
    project_step,
};

/// Eigenvalues (nondecreasing) and eigenvectors (columns, row-major) of a symmetric 3x3
/// matrix by Jacobi rotations (independent of the crate's faer path).
fn jacobi_eigen(m: &[f64; 9]) -> ([f64; 3], [f64; 9]) {
    let mut a = *m;
    let mut v = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    for _ in 0..100 {
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let apq = a[p * 3 + q];
            if apq.abs() < 1e-300 {
                continue;
            }
            let theta = (a[q * 3 + q] - a[p * 3 + p]) / (2.0 * apq);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k * 3 + p], a[k * 3 + q]);
                a[k * 3 + p] = c * akp - s * akq;
                a[k * 3 + q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p * 3 + k], a[q * 3 + k]);
                a[p * 3 + k] = c * apk - s * aqk;
                a[q * 3 + k] = s * apk + c * aqk;
            }
            for k in 0..3 {
                let (vkp, vkq) = (v[k * 3 + p], v[k * 3 + q]);
                v[k * 3 + p] = c * vkp - s * vkq;
                v[k * 3 + q] = s * vkp + c * vkq;
            }
        }
    }
    ([a[0], a[4], a[8]], v)
}

fn min_eig(m: &[f64]) -> f64 {
    let m: [f64; 9] = m.try_into().unwrap();
    let (e, _) = jacobi_eigen(&m);
    e.iter().copied().fold(f64::INFINITY, f64::min)
}

fn clip_eigenvalues(m: &[f64; 9]) -> [f64; 9] {
    let (e, v) = jacobi_eigen(m);
    let mut out = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            out[i * 3 + j] = (0..3)
                .map(|k| v[i * 3 + k] * e[k].max(0.0) * v[j * 3 + k])
                .sum();
        }
    }
    out
}

fn gauss(r: &mut rand_chacha::ChaCha20Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| r.sample::<f64, _>(StandardNormal)).collect()
}

/// The robot-like layout: 10 parameters, `Lambda` at scattered indices, sigma at 3.
fn robot_like() -> StepConstraints {
    StepConstraints {
        psd_blocks: vec![PsdBlock {
            size: 3,
            indices: vec![2, 3, 5, 6, 8, 9],
        }],
        nonnegative: vec![0, 4, 7],
    }
}

#[test]
fn output_is_always_feasible_on_random_steps() {
    let c = robot_like();
    let mut r = rng(5);
    for norm in [StepNorm::Euclidean, StepNorm::Frobenius] {
        let settings = ProjectionSettings {
            norm,
            ..ProjectionSettings::default()
        };
        let mut projected = 0;
        for case in 0..200 {
            let theta = gauss(&mut r, 10);
            let step: Vec<f64> = gauss(&mut r, 10).iter().map(|v| 2.0 * v).collect();
            let rep = project_step(&theta, &step, &c, &settings).unwrap();
            assert_eq!(rep.step_before, step);
            let after: Vec<f64> = theta
                .iter()
                .zip(&rep.step_after)
                .map(|(t, d)| t + d)
                .collect();
            let block = c.psd_blocks[0].matrix(&after);
            let scale = block.iter().fold(1.0f64, |a, v| a.max(v.abs()));
            assert!(
                min_eig(&block) >= -1e-12 * scale,
                "case {case}: min eig {}",
                min_eig(&block)
            );
            for &i in &c.nonnegative {
                assert!(after[i] >= 0.0, "case {case}: theta[{i}] = {}", after[i]);
            }
            // Unconstrained entries keep their step exactly.
            assert_eq!(rep.step_after[1], step[1]);
            match rep.outcome {
                ProjectionOutcome::Projected => {
                    projected += 1;
                    assert_eq!(rep.sdp_status, SdpStatus::Solved, "case {case}");
                }
                ProjectionOutcome::AlreadyFeasible => assert_eq!(rep.step_after, step),
                o => panic!("case {case}: fallback {o:?}"),
            }
        }
        assert!(projected > 150, "only {projected} projected");
    }
}

#[test]
fn frobenius_projection_of_matrix_entries_is_eigenvalue_clipping() {
    let c = StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(3, 0)],
        nonnegative: vec![],
    };
    let settings = ProjectionSettings {
        norm: StepNorm::Frobenius,
        ..ProjectionSettings::default()
    };
    let mut r = rng(6);
    for case in 0..50 {
        let theta = gauss(&mut r, 6);
        let step = gauss(&mut r, 6);
        let target: Vec<f64> = theta.iter().zip(&step).map(|(t, f)| t + f).collect();
        let m: [f64; 9] = c.psd_blocks[0].matrix(&target).try_into().unwrap();
        let clipped = clip_eigenvalues(&m);
        let rep = project_step(&theta, &step, &c, &settings).unwrap();
        let after: Vec<f64> = theta
            .iter()
            .zip(&rep.step_after)
            .map(|(t, d)| t + d)
            .collect();
        let got = c.psd_blocks[0].matrix(&after);
        let err = got
            .iter()
            .zip(&clipped)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if min_eig(&m) < 0.0 {
            assert_eq!(rep.outcome, ProjectionOutcome::Projected);
            assert!(err < 1e-7, "case {case}: |proj - clip| = {err:e}");
        } else {
            assert_eq!(rep.outcome, ProjectionOutcome::AlreadyFeasible);
        }
    }
}

#[test]
fn euclidean_projection_differs_from_clipping_and_is_optimal_against_it() {
    // In the plain norm on the packed entries, the clipped matrix is feasible but not the
    // nearest point: the SDP's answer must be at least as close in that norm.
    let c = StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(3, 0)],
        nonnegative: vec![],
    };
    let settings = ProjectionSettings::default();
    assert_eq!(settings.norm, StepNorm::Euclidean);
    let mut r = rng(8);
    let mut strictly_better = 0;
    for _ in 0..50 {
        let theta = gauss(&mut r, 6);
        let step = gauss(&mut r, 6);
        let target: Vec<f64> = theta.iter().zip(&step).map(|(t, f)| t + f).collect();
        let m: [f64; 9] = c.psd_blocks[0].matrix(&target).try_into().unwrap();
        if min_eig(&m) >= 0.0 {
            continue;
        }
        let cl = clip_eigenvalues(&m);
        let clipped_packed = [cl[0], cl[1], cl[2], cl[4], cl[5], cl[8]];
        let rep = project_step(&theta, &step, &c, &settings).unwrap();
        let dist = |p: &[f64]| -> f64 {
            p.iter()
                .zip(&target)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt()
        };
        let after: Vec<f64> = theta
            .iter()
            .zip(&rep.step_after)
            .map(|(t, d)| t + d)
            .collect();
        assert!(dist(&after) <= dist(&clipped_packed) + 1e-8);
        if dist(&after) < dist(&clipped_packed) - 1e-6 {
            strictly_better += 1;
        }
    }
    assert!(strictly_better > 0);
}

#[test]
fn feasible_step_is_left_alone() {
    let c = robot_like();
    // Lambda = I + small, sigma positive.
    let theta = [1.0, 9.0, 1.0, 0.1, 0.5, 0.0, 1.0, 0.3, 0.2, 1.0];
    let step = [0.1, -3.0, -0.2, 0.05, -0.4, 0.1, 0.1, -0.3, 0.0, -0.1];
    for norm in [StepNorm::Euclidean, StepNorm::Frobenius] {
        let settings = ProjectionSettings {
            norm,
            ..ProjectionSettings::default()
        };
        let rep = project_step(&theta, &step, &c, &settings).unwrap();
        assert_eq!(rep.outcome, ProjectionOutcome::AlreadyFeasible);
        assert_eq!(rep.sdp_status, SdpStatus::NotRun);
        assert_eq!(rep.step_after, step.to_vec());
    }
    // No constraint at all: the step is returned as is.
    let rep = project_step(
        &theta,
        &step,
        &StepConstraints::none(),
        &ProjectionSettings::default(),
    )
    .unwrap();
    assert_eq!(rep.step_after, step.to_vec());
}

#[test]
fn nonnegativity_alone_is_clamping() {
    // Only sigma >= 0: the Euclidean projection onto the orthant clamps at zero.
    let c = StepConstraints {
        psd_blocks: vec![],
        nonnegative: vec![0, 2, 3],
    };
    let theta = [0.5, -1.0, 0.2, 0.0];
    let step = [-1.0, -5.0, 0.3, -0.25];
    let rep = project_step(&theta, &step, &c, &ProjectionSettings::default()).unwrap();
    assert_eq!(rep.outcome, ProjectionOutcome::Projected);
    let want = [-0.5, -5.0, 0.3, 0.0];
    for i in 0..4 {
        assert!(
            (rep.step_after[i] - want[i]).abs() < 1e-8,
            "{i}: {:?}",
            rep.step_after
        );
        if c.nonnegative.contains(&i) {
            assert!(theta[i] + rep.step_after[i] >= 0.0);
        }
    }
    let m = rep.min_nonnegative_after.unwrap();
    assert!((0.0..1e-8).contains(&m), "{m:e}");
}

#[test]
fn bad_constraints_are_errors() {
    let s = ProjectionSettings::default();
    let theta = [1.0; 4];
    let bad_len = StepConstraints {
        psd_blocks: vec![PsdBlock {
            size: 2,
            indices: vec![0, 1],
        }],
        nonnegative: vec![],
    };
    assert!(project_step(&theta, &[0.0; 4], &bad_len, &s).is_err());
    let out_of_range = StepConstraints {
        psd_blocks: vec![],
        nonnegative: vec![4],
    };
    assert!(project_step(&theta, &[0.0; 4], &out_of_range, &s).is_err());
    let twice = StepConstraints {
        psd_blocks: vec![
            PsdBlock {
                size: 1,
                indices: vec![0],
            },
            PsdBlock {
                size: 1,
                indices: vec![0],
            },
        ],
        nonnegative: vec![],
    };
    assert!(project_step(&theta, &[0.0; 4], &twice, &s).is_err());
    assert!(project_step(&theta, &[0.0; 3], &StepConstraints::none(), &s).is_err());
    assert!(project_step(&[f64::NAN; 4], &[0.0; 4], &StepConstraints::none(), &s).is_err());
    let bad_tol = ProjectionSettings { tol: 0.0, ..s };
    assert!(project_step(&theta, &[0.0; 4], &StepConstraints::none(), &bad_tol).is_err());
}

#[test]
fn entries_in_a_block_and_the_nonnegative_set_satisfy_both() {
    // The off-diagonal entry 1 of the 2x2 block must also be >= 0.
    let c = StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(2, 0)],
        nonnegative: vec![1],
    };
    let mut r = rng(9);
    for case in 0..100 {
        let theta = gauss(&mut r, 3);
        let step = gauss(&mut r, 3);
        let rep = project_step(&theta, &step, &c, &ProjectionSettings::default()).unwrap();
        let after: Vec<f64> = theta
            .iter()
            .zip(&rep.step_after)
            .map(|(t, d)| t + d)
            .collect();
        assert!(after[1] >= 0.0, "case {case}");
        let m = c.psd_blocks[0].matrix(&after);
        let det = m[0] * m[3] - m[1] * m[2];
        assert!(
            m[0] >= -1e-12 && m[3] >= -1e-12 && det >= -1e-10,
            "case {case}: {m:?}"
        );
    }
}
