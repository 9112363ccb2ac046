//! The outcome problems: structure, derivatives against finite differences, and the stated
//! answers (solutions feasible and optimal, infeasibility and unboundedness real).

use rnmpc_ocp::nlp::Nlp;
use rnmpc_ocp::test_problems::DenseAd;
use rnmpc_ocp::test_problems::check::{
    bounds_of, check_structure, derivative_errors, initial_point_of, max_violation,
};
use rnmpc_ocp::test_problems::outcome::{
    DomainFailure, DuplicatedEquality, EqualityAndRangeBounds, Expected, FailureMode,
    FixedVariables, InfeasibleDiskHalfplane, InfeasibleQuadratic, Unbounded, WaechterBiegler,
    outcome_problems,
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
fn structures_are_valid() {
    let problems = outcome_problems();
    assert!(problems.len() >= 8);
    for p in problems {
        check_structure(&*p.problem).unwrap_or_else(|e| panic!("{}: {e}", p.name));
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let mut rng = Rng(0x0C0FFEE);
    for mut p in outcome_problems() {
        let nlp = &mut *p.problem;
        let m = nlp.num_constraints();
        let x0 = initial_point_of(nlp);
        let mut points = vec![x0.clone()];
        if let Expected::Solved { x_opt: Some(x), .. } = &p.expected {
            points.push(x.clone());
        }
        for _ in 0..4 {
            // Random points around the start, kept where every problem is defined (x1 > 0).
            let mut x: Vec<f64> = x0
                .iter()
                .map(|&b| b + 0.5 * (1.0 + b.abs()) * rng.sym())
                .collect();
            x[0] = x[0].abs() + 0.1;
            points.push(x);
        }
        for x in points {
            let lambda: Vec<f64> = (0..m).map(|_| rng.sym()).collect();
            let e = derivative_errors(nlp, &x, 1.0 + 0.5 * rng.sym(), &lambda, 1e-6)
                .unwrap_or_else(|_| panic!("{}: evaluation failed at {x:?}", p.name));
            assert!(e.max() <= 1e-6, "{} at {x:?}: {e:?}", p.name);
        }
    }
}

#[test]
fn stated_solutions_are_feasible_and_attain_f_opt() {
    for mut p in outcome_problems() {
        if let Expected::Solved {
            f_opt,
            x_opt: Some(x),
        } = &p.expected
        {
            let viol = max_violation(&mut *p.problem, x).unwrap();
            assert!(viol <= 1e-12, "{}: violation {viol:e}", p.name);
            let f = p.problem.objective(x).unwrap();
            assert!(
                (f - f_opt).abs() <= 1e-12 * f_opt.abs().max(1.0),
                "{}: {f} vs {f_opt}",
                p.name
            );
        }
    }
}

/// Stationarity at the stated solutions with multipliers worked out by hand.
#[test]
fn stated_solutions_are_kkt_points() {
    // grad f + J' lambda - z_l + z_u = 0 with IPOPT's signs.
    fn residual<P: Nlp>(nlp: &mut P, x: &[f64], lambda: &[f64], z: &[f64]) -> f64 {
        let n = x.len();
        let mut grad = vec![0.0; n];
        nlp.gradient(x, &mut grad).unwrap();
        let jac = rnmpc_ocp::test_problems::check::dense_jacobian(nlp, x).unwrap();
        (0..n)
            .map(|j| {
                let jl: f64 = jac.iter().zip(lambda).map(|(row, l)| row[j] * l).sum();
                (grad[j] + jl - z[j]).abs()
            })
            .fold(0.0, f64::max)
    }
    // Waechter-Biegler at (1, 0, 1/2): lambda_1 = -1/2 times ... solve: grad f = (1, 0, 0);
    // J = [[2 x1, -1, 0], [1, 0, -1]]; with lambda = (l1, l2), z = (0, z2, 0):
    // 1 + 2 l1 + l2 = 0, -l1 - z2 = 0, -l2 = 0  =>  l1 = -1/2, z2 = 1/2 >= 0.
    let r = residual(
        &mut DenseAd::new(WaechterBiegler),
        &[1.0, 0.0, 0.5],
        &[-0.5, 0.0],
        &[0.0, 0.5, 0.0],
    );
    assert!(r < 1e-14, "{r}");
    // Duplicated equality: any (l1, l2) with l1 + 2 l2 = l, 2 (x - 2) + 2 l x = 0 at
    // x = 1/sqrt 2: l = (2 - x) / x = 2 sqrt 2 - 1.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let l = 2.0 * 2f64.sqrt() - 1.0;
    for (l1, l2) in [(l, 0.0), (0.0, l / 2.0), (l / 3.0, l / 3.0)] {
        let r = residual(
            &mut DenseAd::new(DuplicatedEquality),
            &[s, s],
            &[l1, l2],
            &[0.0, 0.0],
        );
        assert!(r < 1e-14, "{r}");
    }
    // Fixed variables: x2 is fixed, so its row is free (absorbed by z2 of either sign);
    // rows 1 and 3: 2 (x1 - 1) + x2 + l = 0, 2 (x3 - 3) + l = 0  =>  l = 9/4 >= 0 (upper
    // bound of g active, IPOPT's sign: lambda >= 0 for an active upper bound).
    let x = [-0.375, 0.5, 1.875];
    let mut grad = [0.0; 3];
    DenseAd::new(FixedVariables)
        .gradient(&x, &mut grad)
        .unwrap();
    let z2 = grad[1] + 2.25;
    let r = residual(
        &mut DenseAd::new(FixedVariables),
        &x,
        &[2.25],
        &[0.0, z2, 0.0],
    );
    assert!(r < 1e-14, "{r}");
    // Equality and ranges: 2 x + l1 a1 + l2 a2 = 0 with a1 = (1, 2, 3), a2 = (1, 0, -1):
    // l1 = -11/12, l2 = -5/12 (negative: the range is active at its lower end).
    let x = [2.0 / 3.0, 11.0 / 12.0, 7.0 / 6.0];
    let r = residual(
        &mut DenseAd::new(EqualityAndRangeBounds),
        &x,
        &[-11.0 / 12.0, -5.0 / 12.0, 0.0],
        &[0.0; 3],
    );
    assert!(r < 1e-14, "{r}");
    // Domain failure: unconstrained minimum, constraint inactive.
    let r = residual(
        &mut DomainFailure::new(FailureMode::ReturnError),
        &[1.0, 1.0],
        &[0.0],
        &[0.0, 0.0],
    );
    assert!(r < 1e-14, "{r}");
}

#[test]
fn infeasible_problems_are_infeasible_everywhere_sampled() {
    let mut rng = Rng(7);
    let mut quad = DenseAd::new(InfeasibleQuadratic);
    let mut disk = DenseAd::new(InfeasibleDiskHalfplane);
    for _ in 0..10_000 {
        let x = [10.0 * rng.sym(), 10.0 * rng.sym()];
        assert!(max_violation(&mut quad, &x[..1]).unwrap() >= 1.0);
        // x1 + x2 >= 3 and |x|^2 <= 1 cannot hold together: the larger of the two
        // violations is smallest, 1, at (1, 1).
        let v = max_violation(&mut disk, &x).unwrap();
        assert!(v >= 1.0 - 1e-12, "{x:?}: {v}");
    }
}

#[test]
fn unbounded_problem_decreases_along_a_feasible_ray() {
    let mut nlp = DenseAd::new(Unbounded);
    let (x_l, _, _, _) = bounds_of(&nlp);
    assert_eq!(x_l, [0.0]);
    let mut last = f64::INFINITY;
    for t in [1.0, 1e3, 1e6, 1e12] {
        let f = nlp.objective(&[t]).unwrap();
        assert!(f < last);
        last = f;
    }
}

#[test]
fn domain_failure_fails_as_stated() {
    let mut nan = DomainFailure::new(FailureMode::ReturnNan);
    let mut err = DomainFailure::new(FailureMode::ReturnError);
    let outside = [-1.0, 0.0];
    assert!(nan.objective(&outside).unwrap().is_nan());
    let mut grad = [0.0; 2];
    nan.gradient(&outside, &mut grad).unwrap();
    assert!(grad[0].is_nan());
    assert!(err.objective(&outside).is_err());
    assert!(err.gradient(&outside, &mut grad).is_err());
    let mut h = [0.0; 2];
    assert!(err.hessian_values(&outside, 1.0, &[0.0], &mut h).is_err());
    // The constraint is defined everywhere.
    let mut g = [0.0];
    assert!(err.constraints(&outside, &mut g).is_ok());
    // The pure Newton step on the objective from the start leaves the domain.
    let x0 = initial_point_of(&nan);
    nan.gradient(&x0, &mut grad).unwrap();
    nan.hessian_values(&x0, 1.0, &[0.0], &mut h).unwrap();
    assert!(x0[0] - grad[0] / h[0] < 0.0);
}

#[test]
fn fixed_and_equality_bounds_are_stated() {
    let (x_l, x_u, _, _) = bounds_of(&DenseAd::new(FixedVariables));
    assert_eq!(x_l[1], x_u[1]);
    let x0 = initial_point_of(&DenseAd::new(FixedVariables));
    assert_eq!(x0[1], x_l[1]);
    let (x_l, x_u, g_l, g_u) = bounds_of(&DenseAd::new(EqualityAndRangeBounds));
    assert!(x_l[0].is_finite() && x_u[0].is_finite() && x_l[0] < x_u[0]);
    assert_eq!(g_l[0], g_u[0]);
    assert!(g_l[0] != 0.0);
    assert!(g_l[1].is_finite() && g_u[1].is_finite() && g_l[1] < g_u[1]);
    // Waechter-Biegler's start violates its equalities.
    let mut wb = DenseAd::new(WaechterBiegler);
    let x0 = initial_point_of(&wb);
    assert!(max_violation(&mut wb, &x0).unwrap() >= 1.0);
}
