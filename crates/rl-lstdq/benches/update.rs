//! The learner's own share of one update at the robot's size (`p = 75`, `A` of rank 71,
//! a 3 x 3 `Lambda` block and 10 non-negative `sigma`): accumulating 100 transitions, the
//! regularised Newton step (SVD of `A`) and the SDP projection. The `Q`/`V` solves of the
//! approximator are not included.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::StandardNormal;
use rl_lstdq::batch::{BatchStatistics, TransitionTerms};
use rl_lstdq::{
    ProjectionSettings, PsdBlock, Regularisation, StepConstraints, newton_step, project_step,
};

const P: usize = 75;

/// `(delta, grad Q, H(Q), grad V(s+))`.
type Terms = (f64, Vec<f64>, Vec<f64>, Vec<f64>);

fn gauss(r: &mut ChaCha20Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| r.sample::<f64, _>(StandardNormal)).collect()
}

fn bench(c: &mut Criterion) {
    let mut r = ChaCha20Rng::seed_from_u64(3);
    // 100 transitions whose gradients live in a 71-dimensional subspace.
    let basis = gauss(&mut r, 71 * P);
    let project = |v: &[f64]| -> Vec<f64> {
        (0..P)
            .map(|j| (0..71).map(|k| v[k] * basis[k * P + j]).sum())
            .collect()
    };
    let terms: Vec<Terms> = (0..100)
        .map(|_| {
            let gq = project(&gauss(&mut r, 71));
            let gv = project(&gauss(&mut r, 71));
            let h = vec![0.0; P * P];
            (r.sample::<f64, _>(StandardNormal), gq, h, gv)
        })
        .collect();
    let accumulate = || {
        let mut s = BatchStatistics::new(P, 0.99);
        for (d, gq, h, gv) in &terms {
            s.add(&TransitionTerms {
                td_error: *d,
                grad_q: gq,
                hess_q: h,
                grad_v_next: gv,
            })
            .unwrap();
        }
        s
    };
    c.bench_function("accumulate 100 transitions, p = 75", |b| b.iter(accumulate));
    let s = accumulate();
    let (a, bb) = (s.a().unwrap(), s.b().unwrap());
    let reg = Regularisation::default();
    c.bench_function("newton step (SVD), p = 75, rank 71", |b| {
        b.iter(|| newton_step(&a, &bb, 1.0, &reg).unwrap())
    });
    let f = newton_step(&a, &bb, 1.0, &reg).unwrap().step;
    let mut theta = vec![0.5; P];
    // Lambda = 0.1 I at entries 40..46, sigma at 60..70.
    for (k, v) in [0.1, 0.0, 0.0, 0.1, 0.0, 0.1].iter().enumerate() {
        theta[40 + k] = *v;
    }
    let constraints = StepConstraints {
        psd_blocks: vec![PsdBlock::contiguous(3, 40)],
        nonnegative: (60..70).collect(),
    };
    let settings = ProjectionSettings::default();
    let rep = project_step(&theta, &f, &constraints, &settings).unwrap();
    println!(
        "projection outcome: {:?} / {:?}",
        rep.outcome, rep.sdp_status
    );
    c.bench_function("SDP projection, 3x3 block + 10 sigma", |b| {
        b.iter(|| project_step(&theta, &f, &constraints, &settings).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
