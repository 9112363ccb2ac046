//! Benchmarks of the robust NMPC and its sensitivities on the robot:
//! a cold solve, warm closed-loop solves along a lap of the real plant, the gradient and
//! the exact Hessian of `V` at `N = 15` (also with `dz*/dtheta`, with a reused
//! sensitivity workspace, and the final KKT factorisation alone), warm solves for
//! `N = 30, 60, 120`, each warm lap with the sparse, the stagewise and the Riccati
//! backend of the Newton matrix, per solve and per interior-point iteration, and one
//! learning update (100 transitions with their solves and sensitivities, the update and
//! the projection).
//!
//! `cargo bench --bench mpc` measures; `cargo test --benches` runs each once (CI).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rl_rnmpc::Scenario;
use rl_rnmpc::closed_loop::run_scheme;
use rl_rnmpc::learn::{LearningConfig, run_learning};
use rl_rnmpc::mpc::{MpcController, Start, build_ocp, closed_loop_settings};
use rnmpc_ocp::nlp::{LinearSolverKind, Settings, Solver};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_sens::{SensitivityOptions, SensitivityResult, SensitivityWorkspace, compute};

fn scenario(horizon: usize) -> Scenario {
    let mut s = Scenario::paper().expect("shipped scenario");
    if horizon != s.horizon {
        s.horizon = horizon;
        s.theta.dbar = vec![[0.0; 3]; horizon];
        s.theta.sigma = vec![s.theta.sigma[0]; horizon];
    }
    s
}

fn cold_solve(c: &mut Criterion) {
    let s = scenario(15);
    let mut ctrl = MpcController::new(&s, Scheme::Robust, &closed_loop_settings()).unwrap();
    c.bench_function("robust N=15 cold solve (start)", |b| {
        b.iter(|| {
            let e = ctrl
                .evaluate_v(&s.initial_state, 0, Start::Cold, None)
                .unwrap();
            black_box(e.value)
        })
    });
}

/// Warm solves along the states of a closed-loop lap (step k warm-started from k - 1),
/// with the Newton matrix on the given backend.
fn warm_lap(c: &mut Criterion, horizon: usize, backend: LinearSolverKind) {
    let s = scenario(horizon);
    let steps = s.reference.lap_steps;
    let settings = Settings {
        linear_solver: backend,
        ..closed_loop_settings()
    };
    let lap = run_scheme(&s, Scheme::Robust, &settings, steps).unwrap();
    let states: Vec<[f64; 3]> = lap.run.steps.iter().map(|r| r.state).collect();
    // Long horizons fail from a cold start at the beginning of the lap (docs/ocp.md):
    // measure from the first step the closed loop solved.
    let first = lap.iterations.iter().position(|&i| i > 0).unwrap_or(0);
    let mut ctrl = MpcController::new(&s, Scheme::Robust, &settings).unwrap();
    ctrl.evaluate_v(&states[first], first, Start::Cold, None)
        .unwrap();
    let mut k = first;
    let suffix = match backend {
        LinearSolverKind::Sparse => "",
        LinearSolverKind::Riccati => " (Riccati)",
        _ => " (stagewise)",
    };
    // The lap's states from `first`, then around again (the wrap-around solve is cold).
    c.bench_function(
        &format!("robust N={horizon} warm closed-loop solve{suffix}"),
        |b| {
            b.iter(|| {
                k = if k + 1 == steps { first } else { k + 1 };
                let e = ctrl.evaluate_v(&states[k], k, Start::Warm, None).unwrap();
                black_box(e.value)
            })
        },
    );
    // The cost of one interior-point iteration: eight warm solves spread over the lap,
    // each started from the memory the lap left before it (bit for bit the lap's solve),
    // repeated in whole rounds; the solves' time divided by their iterations. Unlike the
    // lap's solves, the work per round is fixed, so that the horizons compare.
    let picks: Vec<usize> = (0..8)
        .map(|j| first + 1 + j * (steps - first - 2) / 8)
        .collect();
    let mut probe = MpcController::new(&s, Scheme::Robust, &settings).unwrap();
    probe
        .evaluate_v(&states[first], first, Start::Cold, None)
        .unwrap();
    let mut memories = Vec::new();
    for step in first + 1..=picks[7] {
        if picks.contains(&step) {
            memories.push((step, probe.warm_memory(false)));
        }
        probe
            .evaluate_v(&states[step], step, Start::Warm, None)
            .unwrap();
    }
    c.bench_function(
        &format!("robust N={horizon} warm time per IPM iteration{suffix}"),
        |b| {
            b.iter_custom(|iters| {
                let (mut done, mut solves) = (0u64, 0usize);
                let mut time = std::time::Duration::ZERO;
                while done < iters || solves % memories.len() != 0 {
                    let (step, memory) = &memories[solves % memories.len()];
                    probe.restore_warm_memory(false, memory).unwrap();
                    let start = std::time::Instant::now();
                    let e = probe
                        .evaluate_v(&states[*step], *step, Start::Warm, None)
                        .unwrap();
                    time += start.elapsed();
                    black_box(e.value);
                    done += e.iterations.max(1) as u64;
                    solves += 1;
                }
                time.mul_f64(iters as f64 / done as f64)
            })
        },
    );
}

fn sensitivities(c: &mut Criterion) {
    let s = scenario(15);
    let mut ocp = build_ocp(&s, Scheme::Robust).unwrap();
    let r = s.figure_eight();
    let x_ref: Vec<f64> = (0..=15).flat_map(|k| r.state(k)).collect();
    let u_ref: Vec<f64> = (0..15).flat_map(|k| r.input(k)).collect();
    ocp.set_problem(&s.initial_state, &x_ref, &u_ref).unwrap();
    let mut solver = Solver::new(&ocp, closed_loop_settings()).unwrap();
    assert!(solver.solve(&mut ocp, None).unwrap().status.is_success());
    c.bench_function("robust N=15 gradient dV/dtheta", |b| {
        b.iter(|| black_box(compute(&mut solver, &mut ocp, SensitivityOptions::GRADIENT).unwrap()))
    });
    // After a solve the first sensitivity call factorises the final KKT system and later
    // calls reuse it: refactorise in every iteration, as each closed-loop step pays it.
    // The gradient and the exact Hessian, as the learner asks for them of Q (the Schur
    // complement of the final KKT system, no dz*/dtheta), into a reused workspace and
    // result as the closed loop keeps them.
    let mut workspace = SensitivityWorkspace::new();
    let mut result = SensitivityResult::default();
    c.bench_function("robust N=15 gradient + exact Hessian", |b| {
        b.iter(|| {
            workspace.final_system().factor(&mut solver).unwrap();
            workspace
                .compute_into(
                    &mut solver,
                    &mut ocp,
                    SensitivityOptions::HESSIAN,
                    &mut result,
                )
                .unwrap();
            black_box(result.exact_hessian[0])
        })
    });
    // Everything, dz*/dtheta included (the Hessian then assembled from its columns).
    c.bench_function("robust N=15 gradient + exact Hessian + dz/dtheta", |b| {
        b.iter(|| {
            workspace.final_system().factor(&mut solver).unwrap();
            workspace
                .compute_into(
                    &mut solver,
                    &mut ocp,
                    SensitivityOptions::default(),
                    &mut result,
                )
                .unwrap();
            black_box(result.exact_hessian[0])
        })
    });
    c.bench_function("robust N=15 final KKT factorisation", |b| {
        b.iter(|| workspace.final_system().factor(&mut solver).unwrap())
    });
}

/// One learning update as the learner runs it: 100 transitions of the real plant from
/// the initial state (warm policy solve with gradient, exploration, `Q` solve with
/// gradient and exact Hessian) and the update with its SDP projection. Measured twice:
/// the steps alone (the sum of the run's per-step wall times, which include the update;
/// what one of the 80 updates of a learning run costs), and the whole call, which also
/// builds the OCP (its sparsity probe; the `Q` workspace copies it) and the learner once.
fn learning_update(c: &mut Criterion) {
    let s = scenario(15);
    let mut config = LearningConfig::from_scenario(&s);
    config.transitions = s.learning.batch_size;
    c.bench_function(
        "learning: 100 transitions + one update (exact Hessian)",
        |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    let run = run_learning(&s, &config, &mut |_| Ok(()), &mut |_| {}).unwrap();
                    assert_eq!(run.updates.len(), 1);
                    total += std::time::Duration::from_secs_f64(run.step_times.iter().sum());
                    black_box(run.theta);
                }
                total
            })
        },
    );
    c.bench_function(
        "learning: set-up + 100 transitions + one update (exact Hessian)",
        |b| {
            b.iter(|| {
                let run = run_learning(&s, &config, &mut |_| Ok(()), &mut |_| {}).unwrap();
                assert_eq!(run.updates.len(), 1);
                black_box(run.theta)
            })
        },
    );
}

fn benches(c: &mut Criterion) {
    learning_update(c);
    cold_solve(c);
    let backends = [
        LinearSolverKind::Sparse,
        LinearSolverKind::Stagewise,
        LinearSolverKind::Riccati,
    ];
    for backend in backends {
        warm_lap(c, 15, backend);
    }
    sensitivities(c);
    for horizon in [30, 60, 120] {
        for backend in backends {
            warm_lap(c, horizon, backend);
        }
    }
}

criterion_group! {
    name = mpc;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(mpc);
