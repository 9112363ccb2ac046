//! Criterion benchmarks of the interior-point solver: HS071 and the scalable unicycle
//! tracking OCP of `rnmpc_ocp::test_problems` for horizons 15, 30, 60, 120, 240.
//!
//! Each benchmark times one full solve on a reused workspace (the warm path: no
//! allocation); the iteration count is printed once so that the time per iteration
//! follows (time / iterations).

use criterion::{Criterion, criterion_group, criterion_main};
use rnmpc_ocp::nlp::{Nlp, Settings, Solver};
use rnmpc_ocp::test_problems::UnicycleTracking;
use std::hint::black_box;

#[path = "../tests/solver_common/mod.rs"]
mod solver_common;

fn bench_problem<P: Nlp>(c: &mut Criterion, name: &str, mut p: P) {
    let mut solver = match Solver::new(&p, Settings::default()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{name}: {e}");
            return;
        }
    };
    let (status, iters, t) = match solver.solve(&mut p, None) {
        Ok(s) => (s.status, s.statistics.iterations, s.statistics),
        Err(e) => {
            eprintln!("{name}: {e}");
            return;
        }
    };
    eprintln!(
        "{name}: {status:?}, {iters} iterations, {:?} (eval {:.3} ms, factor+solve {:.3} ms, other {:.3} ms)",
        solver,
        1e3 * t.time_evaluation,
        1e3 * t.time_factorization,
        1e3 * t.time_other
    );
    c.bench_function(&format!("{name} ({iters} it)"), |b| {
        b.iter(|| {
            let s = solver.solve(&mut p, None).map(|s| s.statistics.iterations);
            black_box(s.ok())
        })
    });
}

fn benches(c: &mut Criterion) {
    bench_problem(c, "hs071", solver_common::Hs071::default());
    for horizon in [15, 30, 60, 120, 240] {
        bench_problem(
            c,
            &format!("unicycle_ocp_N{horizon}"),
            UnicycleTracking::new(horizon),
        );
    }
}

criterion_group! {
    name = solver;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = benches
}
criterion_main!(solver);
