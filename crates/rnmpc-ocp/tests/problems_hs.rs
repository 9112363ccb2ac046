//! The Hock-Schittkowski collection: structure, published solutions, and the dense AD
//! adapter's derivatives against central finite differences.

use rnmpc_ocp::nlp::Nlp;
use rnmpc_ocp::test_problems::check::{
    bounds_of, check_structure, derivative_errors, initial_point_of, max_violation,
};
use rnmpc_ocp::test_problems::{DenseAd, hock_schittkowski, hock_schittkowski_by_name, hs};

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
fn collection_has_at_least_32_distinct_problems_including_hs071() {
    let problems = hock_schittkowski();
    assert!(problems.len() >= 32, "only {} problems", problems.len());
    let mut names: Vec<_> = problems.iter().map(|p| p.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), problems.len(), "duplicate names");
    let hs071 = hock_schittkowski_by_name("hs071").expect("HS071 is in the collection");
    assert_eq!(hs071.f_opt, 17.0140172891551);
    for p in &problems {
        assert!(!p.kind.is_empty(), "{} has no kind", p.name);
        assert!(p.f_opt.is_finite(), "{}", p.name);
    }
}

#[test]
fn structures_are_valid() {
    for p in hock_schittkowski() {
        let nlp = &*p.problem;
        check_structure(nlp).unwrap_or_else(|e| panic!("{}: {e}", p.name));
        let (n, m) = (nlp.num_variables(), nlp.num_constraints());
        assert_eq!(nlp.jacobian_nnz(), n * m, "{}", p.name);
        assert_eq!(nlp.hessian_nnz(), n * (n + 1) / 2, "{}", p.name);
        if let Some(x) = &p.x_opt {
            assert_eq!(x.len(), n, "{}", p.name);
        }
    }
}

#[test]
fn published_solutions_are_feasible_and_attain_f_opt() {
    for mut p in hock_schittkowski() {
        let Some(x) = p.x_opt.clone() else { continue };
        let viol = max_violation(&mut *p.problem, &x).unwrap();
        assert!(viol <= 1e-6, "{}: violation {viol:e} at x*", p.name);
        let f = p.problem.objective(&x).unwrap();
        let rel = (f - p.f_opt).abs() / p.f_opt.abs().max(1.0);
        assert!(
            rel <= 1e-6,
            "{}: f(x*) = {f}, f* = {}, relative error {rel:e}",
            p.name,
            p.f_opt
        );
    }
}

/// A first-order KKT check at the published solution: the least-squares multipliers of
/// the active constraints and bounds make the Lagrangian gradient vanish, with the right
/// signs. This catches a wrong formula whose x* is feasible by accident.
#[test]
fn published_solutions_are_kkt_points() {
    for mut p in hock_schittkowski() {
        let Some(x) = p.x_opt.clone() else { continue };
        let nlp = &mut *p.problem;
        let (n, m) = (nlp.num_variables(), nlp.num_constraints());
        let (x_l, x_u, g_l, g_u) = bounds_of(nlp);
        let mut grad = vec![0.0; n];
        nlp.gradient(&x, &mut grad).unwrap();
        let mut g = vec![0.0; m];
        nlp.constraints(&x, &mut g).unwrap();
        let jac = rnmpc_ocp::test_problems::check::dense_jacobian(nlp, &x).unwrap();
        // Active set: (gradient row, sign) where sign = +1 for a lower bound (multiplier
        // >= 0 in grad f = sum mu_i grad c_i), -1 for an upper bound, 0 for an equality.
        let tol = 1e-6;
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for i in 0..m {
            let scale = 1f64.max(g[i].abs());
            if g_l[i] == g_u[i] {
                rows.push((jac[i].clone(), 0.0));
            } else if (g[i] - g_l[i]).abs() <= tol * scale {
                rows.push((jac[i].clone(), 1.0));
            } else if (g[i] - g_u[i]).abs() <= tol * scale {
                rows.push((jac[i].clone(), -1.0));
            }
        }
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            if x_l[j] == x_u[j] {
                rows.push((e, 0.0));
            } else if (x[j] - x_l[j]).abs() <= tol * 1f64.max(x[j].abs()) {
                rows.push((e, 1.0));
            } else if (x[j] - x_u[j]).abs() <= tol * 1f64.max(x[j].abs()) {
                rows.push((e, -1.0));
            }
        }
        let (mu, residual, sign_violation) = least_squares_multipliers(&rows, &grad);
        let scale = grad.iter().fold(1f64, |a, v| a.max(v.abs()));
        assert!(
            residual <= 1e-5 * scale && sign_violation <= 1e-5 * scale,
            "{}: stationarity residual {residual:e}, sign violation {sign_violation:e} \
             (|grad f| = {scale:e}), multipliers {mu:?}",
            p.name
        );
    }
}

/// Least-squares multipliers: solves `(A A' + eps I) mu = A b` by Gaussian elimination
/// with partial pivoting (`A`'s rows are the active gradients), and returns
/// `(mu, max |A' mu - b|, worst sign violation)`, where the sign of a multiplier must
/// match the row's sign (`+1` lower bound, `-1` upper bound, `0` equality: free).
fn least_squares_multipliers(rows: &[(Vec<f64>, f64)], b: &[f64]) -> (Vec<f64>, f64, f64) {
    let k = rows.len();
    let dot = |a: &[f64], c: &[f64]| a.iter().zip(c).map(|(x, y)| x * y).sum::<f64>();
    let mut mat: Vec<Vec<f64>> = (0..k)
        .map(|i| {
            let mut row: Vec<f64> = (0..k).map(|j| dot(&rows[i].0, &rows[j].0)).collect();
            row[i] += 1e-13 * row[i] + f64::MIN_POSITIVE;
            row.push(dot(&rows[i].0, b));
            row
        })
        .collect();
    for col in 0..k {
        let piv = (col..k)
            .max_by(|&a, &c| mat[a][col].abs().total_cmp(&mat[c][col].abs()))
            .unwrap();
        mat.swap(col, piv);
        for r in col + 1..k {
            let factor = mat[r][col] / mat[col][col];
            for c2 in col..=k {
                mat[r][c2] -= factor * mat[col][c2];
            }
        }
    }
    let mut mu = vec![0.0; k];
    for r in (0..k).rev() {
        let s: f64 = (r + 1..k).map(|c2| mat[r][c2] * mu[c2]).sum();
        mu[r] = (mat[r][k] - s) / mat[r][r];
    }
    let mut residual = 0f64;
    for (j, bj) in b.iter().enumerate() {
        let v: f64 = rows.iter().zip(&mu).map(|(row, m)| row.0[j] * m).sum();
        residual = residual.max((v - bj).abs());
    }
    let sign_violation = rows
        .iter()
        .zip(&mu)
        .fold(0f64, |a, (row, m)| a.max(-(row.1 * m)));
    (mu, residual, sign_violation)
}

fn test_points(p: &mut rnmpc_ocp::test_problems::HsProblem, rng: &mut Rng) -> Vec<Vec<f64>> {
    let nlp = &*p.problem;
    let (x_l, x_u, _, _) = bounds_of(nlp);
    let x0 = initial_point_of(nlp);
    let mut bases = vec![x0];
    if let Some(x) = &p.x_opt {
        bases.push(x.clone());
    }
    let mut points = Vec::new();
    for base in bases {
        points.push(base.clone());
        for _ in 0..3 {
            let x: Vec<f64> = base
                .iter()
                .enumerate()
                .map(|(j, &b)| {
                    let v = b + 0.1 * (1.0 + b.abs()) * rng.sym();
                    // Keep the point inside finite bounds, with room for the FD step.
                    let lo = x_l[j] + 1e-2 * (1.0 + x_l[j].abs());
                    let hi = x_u[j] - 1e-2 * (1.0 + x_u[j].abs());
                    if lo < hi { v.clamp(lo, hi) } else { v }
                })
                .collect();
            points.push(x);
        }
    }
    points
}

#[test]
fn ad_derivatives_match_finite_differences() {
    let mut rng = Rng(0x5EED_0071);
    for mut p in hock_schittkowski() {
        let m = p.problem.num_constraints();
        for x in test_points(&mut p, &mut rng) {
            let lambda: Vec<f64> = (0..m).map(|_| rng.sym()).collect();
            let obj_factor = 1.0 + 0.5 * rng.sym();
            match derivative_errors(&mut *p.problem, &x, obj_factor, &lambda, 1e-6) {
                Ok(e) => assert!(e.max() <= 1e-5, "{} at {x:?}: {e:?}", p.name),
                Err(_) => panic!("{}: evaluation failed at {x:?}", p.name),
            }
        }
    }
}

#[test]
fn generic_code_agrees_in_f64_and_dual_numbers() {
    // The f64 path (objective, constraints) and the dual path (gradient's real parts are not
    // exposed, so compare the objective with a one-sided expansion) describe one function.
    let mut nlp = DenseAd::new(hs::Hs071);
    let x = [1.2, 4.5, 3.9, 1.4];
    let f = nlp.objective(&x).unwrap();
    let mut grad = [0.0; 4];
    nlp.gradient(&x, &mut grad).unwrap();
    // Analytic gradient of HS071's objective x1 x4 (x1 + x2 + x3) + x3.
    let expected = [
        x[3] * (2.0 * x[0] + x[1] + x[2]),
        x[0] * x[3],
        x[0] * x[3] + 1.0,
        x[0] * (x[0] + x[1] + x[2]),
    ];
    for j in 0..4 {
        assert!((grad[j] - expected[j]).abs() < 1e-12);
    }
    assert!((f - (x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2])).abs() < 1e-12);
}

#[test]
fn hs071_hessian_matches_ipopt_example() {
    // IPOPT's hs071 example states the same Lagrangian Hessian by hand.
    let mut nlp = DenseAd::new(hs::Hs071);
    let x = [1.1, 4.7, 3.8, 1.3];
    let (sigma, l) = (0.7, [0.3, -1.2]);
    let mut v = vec![0.0; 10];
    nlp.hessian_values(&x, sigma, &l, &mut v).unwrap();
    let expected = [
        sigma * 2.0 * x[3] + l[1] * 2.0,                         // (0,0)
        sigma * x[3] + l[0] * x[2] * x[3],                       // (1,0)
        l[1] * 2.0,                                              // (1,1)
        sigma * x[3] + l[0] * x[1] * x[3],                       // (2,0)
        l[0] * x[0] * x[3],                                      // (2,1)
        l[1] * 2.0,                                              // (2,2)
        sigma * (2.0 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2], // (3,0)
        sigma * x[0] + l[0] * x[0] * x[2],                       // (3,1)
        sigma * x[0] + l[0] * x[0] * x[1],                       // (3,2)
        l[1] * 2.0,                                              // (3,3)
    ];
    for k in 0..10 {
        assert!(
            (v[k] - expected[k]).abs() < 1e-12,
            "entry {k}: {} vs {}",
            v[k],
            expected[k]
        );
    }
}
