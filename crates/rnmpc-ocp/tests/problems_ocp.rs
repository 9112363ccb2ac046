//! The scalable unicycle OCP: structure, banded pattern, exact sparse derivatives against
//! finite differences, and the dynamics against an independent simulation.

use rnmpc_ocp::nlp::Nlp;
use rnmpc_ocp::test_problems::UnicycleTracking;
use rnmpc_ocp::test_problems::check::{
    bounds_of, check_structure, derivative_errors, initial_point_of, max_violation,
};

/// SplitMix64: a small seeded generator, enough for test points.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

#[test]
fn sizes_and_structure_for_the_benchmark_horizons() {
    for n_stages in [1, 2, 15, 30, 60, 120, 240] {
        let nlp = UnicycleTracking::new(n_stages);
        assert_eq!(nlp.num_variables(), 5 * n_stages + 3);
        assert_eq!(nlp.num_constraints(), 4 * n_stages + 3);
        assert_eq!(nlp.jacobian_nnz(), 15 * n_stages + 3);
        assert_eq!(nlp.hessian_nnz(), 8 * n_stages + 3);
        check_structure(&nlp).unwrap();
    }
}

#[test]
fn patterns_are_banded_and_without_duplicates() {
    let nlp = UnicycleTracking::new(20);
    let nj = nlp.jacobian_nnz();
    let (mut r, mut c) = (vec![0; nj], vec![0; nj]);
    nlp.jacobian_structure(&mut r, &mut c);
    let mut pairs: Vec<_> = r.iter().zip(&c).collect();
    pairs.sort();
    pairs.dedup();
    assert_eq!(pairs.len(), nj, "duplicate Jacobian entries");
    for k in 0..nj {
        // Row r belongs to stage (r - 3) / 4 (or the initial condition); its columns lie in
        // that stage's block and the next one.
        let stage = r[k].saturating_sub(3) / 4;
        assert!(
            c[k] >= 5 * stage && c[k] < 5 * (stage + 2),
            "entry ({}, {})",
            r[k],
            c[k]
        );
    }
    let nh = nlp.hessian_nnz();
    let (mut r, mut c) = (vec![0; nh], vec![0; nh]);
    nlp.hessian_structure(&mut r, &mut c);
    let mut pairs: Vec<_> = r.iter().zip(&c).collect();
    pairs.sort();
    pairs.dedup();
    assert_eq!(pairs.len(), nh, "duplicate Hessian entries");
    for k in 0..nh {
        assert!(
            r[k] - c[k] <= 2,
            "Hessian entry ({}, {}) outside the band",
            r[k],
            c[k]
        );
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let mut rng = Rng(0xDEC0DE);
    for n_stages in [1, 3, 8] {
        let mut nlp = UnicycleTracking::new(n_stages);
        let (n, m) = (nlp.num_variables(), nlp.num_constraints());
        let x0 = initial_point_of(&nlp);
        let mut points = vec![x0.clone()];
        for _ in 0..5 {
            points.push((0..n).map(|_| 2.0 * rng.sym()).collect());
        }
        for x in points {
            for obj_factor in [0.0, 1.0, 0.3 + rng.sym().abs()] {
                let lambda: Vec<f64> = (0..m).map(|_| 3.0 * rng.sym()).collect();
                let e = derivative_errors(&mut nlp, &x, obj_factor, &lambda, 1e-6).unwrap();
                assert!(e.max() <= 1e-6, "N = {n_stages}: {e:?}");
            }
        }
    }
}

#[test]
fn dynamics_rows_vanish_on_a_simulated_trajectory() {
    let n_stages = 25;
    let mut nlp = UnicycleTracking::new(n_stages);
    let p = *nlp.params();
    let h = p.dt;
    let mut x = vec![0.0; nlp.num_variables()];
    let mut s = p.x_init;
    for k in 0..n_stages {
        let is = nlp.state_index(k);
        x[is..is + 3].copy_from_slice(&s);
        let (v, w) = (1.0 + 0.2 * (k as f64).sin(), 0.5 * (0.3 * k as f64).cos());
        let iu = nlp.input_index(k);
        x[iu] = v;
        x[iu + 1] = w;
        // Midpoint-heading step, written independently of the problem's code.
        let phi = s[2] + 0.5 * h * w;
        s = [
            s[0] + h * v * phi.cos(),
            s[1] + h * v * phi.sin(),
            s[2] + h * w,
        ];
    }
    let is = nlp.state_index(n_stages);
    x[is..is + 3].copy_from_slice(&s);
    let mut g = vec![0.0; nlp.num_constraints()];
    nlp.constraints(&x, &mut g).unwrap();
    for k in 0..n_stages {
        let row = nlp.dynamics_row(k);
        for i in 0..3 {
            assert!(
                g[row + i].abs() < 1e-13,
                "stage {k} row {i}: {}",
                g[row + i]
            );
        }
    }
    assert!(g[..3].iter().all(|v| v.abs() < 1e-15));
}

#[test]
fn initial_point_is_within_bounds_and_clear_of_the_obstacle() {
    let mut nlp = UnicycleTracking::new(30);
    let x0 = initial_point_of(&nlp);
    let (x_l, x_u, g_l, _) = bounds_of(&nlp);
    for j in 0..x0.len() {
        assert!(x_l[j] <= x0[j] && x0[j] <= x_u[j]);
    }
    let mut g = vec![0.0; nlp.num_constraints()];
    nlp.constraints(&x0, &mut g).unwrap();
    for k in 0..30 {
        let obstacle_row = nlp.dynamics_row(k) + 3;
        assert!(g[obstacle_row] > g_l[obstacle_row]);
    }
    // The dynamics are violated at the start (inputs move, states do not).
    assert!(max_violation(&mut nlp, &x0).unwrap() > 1e-3);
}

#[test]
fn reference_runs_through_the_obstacle() {
    // The straight reference at speed v_ref enters the obstacle, so the obstacle
    // constraint binds at the solution.
    let nlp = UnicycleTracking::new(15);
    let p = nlp.params();
    let inside = (0..=15).any(|k| {
        let rx = p.v_ref * p.dt * k as f64;
        let (dx, dy) = (rx - p.obstacle[0], -p.obstacle[1]);
        dx * dx + dy * dy < p.radius * p.radius
    });
    assert!(inside);
}
