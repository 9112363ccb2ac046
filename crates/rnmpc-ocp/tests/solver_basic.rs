//! HS071 and small problems: results, multiplier signs, settings validation, input
//! errors, warm start, `mu_target`, both barrier strategies, the final KKT system, the
//! log and the observer.

mod solver_common;

use std::sync::{Arc, Mutex};

use rnmpc_ocp::nlp::{
    IterationInfo, MuStrategy, Nlp, Settings, Solver, SolverError, Status, WarmStart,
};
use solver_common::{Chain, HS071_F, Hs071};

fn stationarity_residual<P: Nlp>(p: &mut P, sol: &rnmpc_ocp::nlp::Solution) -> f64 {
    let n = p.num_variables();
    let nj = p.jacobian_nnz();
    let mut grad = vec![0.0; n];
    p.gradient(&sol.x, &mut grad).unwrap();
    let (mut r, mut c) = (vec![0; nj], vec![0; nj]);
    p.jacobian_structure(&mut r, &mut c);
    let mut v = vec![0.0; nj];
    p.jacobian_values(&sol.x, &mut v).unwrap();
    for k in 0..nj {
        grad[c[k]] += v[k] * sol.lambda[r[k]];
    }
    (0..n)
        .map(|j| (grad[j] - sol.z_l[j] + sol.z_u[j]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn hs071_solves_with_ipopt_signs() {
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let mut p = Hs071::default();
        let mut solver = Solver::new(
            &p,
            Settings {
                mu_strategy: strategy,
                ..Settings::default()
            },
        )
        .unwrap();
        let sol = solver.solve(&mut p, None).unwrap().clone();
        eprintln!(
            "HS071 {strategy:?}: {:?} in {} iterations, f = {:.15}, stats {:?}",
            sol.status, sol.statistics.iterations, sol.objective, sol.statistics
        );
        assert_eq!(sol.status, Status::Solved);
        assert!((sol.objective - HS071_F).abs() <= 1e-8 * HS071_F);
        let x_ref = [1.0, 4.742_999_637_2, 3.821_149_977_2, 1.379_408_291_3];
        for j in 0..4 {
            assert!((sol.x[j] - x_ref[j]).abs() < 1e-6, "x = {:?}", sol.x);
        }
        // IPOPT's published multipliers: lambda = (-0.55229366, 0.16146857), z_l[0] = 1.08787121
        assert!(
            (sol.lambda[0] + 0.552_293_66).abs() < 1e-6,
            "lambda {:?}",
            sol.lambda
        );
        assert!(
            (sol.lambda[1] - 0.161_468_57).abs() < 1e-6,
            "lambda {:?}",
            sol.lambda
        );
        assert!(
            (sol.z_l[0] - 1.087_871_21).abs() < 1e-6,
            "z_l {:?}",
            sol.z_l
        );
        assert!(stationarity_residual(&mut p, &sol) < 1e-7);
        assert!(sol.constr_viol < 1e-8);
        assert!(sol.statistics.iterations <= 15);
    }
}

#[test]
fn chain_with_fixed_variable_solves_in_both_modes() {
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let mut p = Chain { n: 50, x0: 0.5 };
        let mut solver = Solver::new(
            &p,
            Settings {
                mu_strategy: strategy,
                ..Settings::default()
            },
        )
        .unwrap();
        let sol = solver.solve(&mut p, None).unwrap().clone();
        eprintln!(
            "chain {strategy:?}: {:?} {} iterations",
            sol.status, sol.statistics.iterations
        );
        assert_eq!(sol.status, Status::Solved);
        assert_eq!(sol.x[0], 0.5);
        assert!(sol.constr_viol < 1e-8);
        assert!(stationarity_residual(&mut p, &sol) < 1e-6);
    }
}

#[test]
fn settings_validation_names_the_field() {
    assert!(Settings::default().validate().is_ok());
    let cases: Vec<(Settings, &str)> = vec![
        (
            Settings {
                tol: -1.0,
                ..Settings::default()
            },
            "tol",
        ),
        (
            Settings {
                tol: f64::NAN,
                ..Settings::default()
            },
            "tol",
        ),
        (
            Settings {
                max_iter: 0,
                ..Settings::default()
            },
            "max_iter",
        ),
        (
            Settings {
                mu_init: 0.0,
                ..Settings::default()
            },
            "mu_init",
        ),
        (
            Settings {
                bound_frac: 0.7,
                ..Settings::default()
            },
            "bound_frac",
        ),
        (
            Settings {
                mu_target: 1.0,
                ..Settings::default()
            },
            "mu_target",
        ),
        (
            Settings {
                kappa_mu: 1.5,
                ..Settings::default()
            },
            "kappa_mu",
        ),
        (
            Settings {
                constr_viol_tol: 0.0,
                ..Settings::default()
            },
            "constr_viol_tol",
        ),
    ];
    for (s, field) in cases {
        match s.validate() {
            Err(SolverError::InvalidSetting { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
        assert!(matches!(
            Solver::new(&Hs071::default(), s),
            Err(SolverError::InvalidSetting { .. })
        ));
    }
}

/// HS071 with a modifiable structure/bounds to provoke input errors.
struct Broken {
    inner: Hs071,
    upper_hessian: bool,
    jac_out_of_range: bool,
    bad_bounds: bool,
}

impl Nlp for Broken {
    fn num_variables(&self) -> usize {
        4
    }
    fn num_constraints(&self) -> usize {
        2
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        self.inner.bounds(x_l, x_u, g_l, g_u);
        if self.bad_bounds {
            x_l[2] = 6.0;
        }
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.inner.initial_point(x)
    }
    fn jacobian_nnz(&self) -> usize {
        8
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.inner.jacobian_structure(rows, cols);
        if self.jac_out_of_range {
            rows[3] = 2;
        }
    }
    fn hessian_nnz(&self) -> usize {
        10
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.inner.hessian_structure(rows, cols);
        if self.upper_hessian {
            rows[1] = 0;
            cols[1] = 1;
        }
    }
    fn objective(&mut self, x: &[f64]) -> rnmpc_ocp::nlp::EvalResult<f64> {
        self.inner.objective(x)
    }
    fn gradient(&mut self, x: &[f64], g: &mut [f64]) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.inner.gradient(x, g)
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.inner.constraints(x, g)
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.inner.jacobian_values(x, v)
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        s: f64,
        l: &[f64],
        v: &mut [f64],
    ) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.inner.hessian_values(x, s, l, v)
    }
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let b = |u, j, bb| Broken {
        inner: Hs071::default(),
        upper_hessian: u,
        jac_out_of_range: j,
        bad_bounds: bb,
    };
    assert!(matches!(
        Solver::new(&b(true, false, false), Settings::default()),
        Err(SolverError::HessianUpperTriangle { entry: 1, .. })
    ));
    assert!(matches!(
        Solver::new(&b(false, true, false), Settings::default()),
        Err(SolverError::JacobianIndexOutOfRange { entry: 3, .. })
    ));
    assert!(matches!(
        Solver::new(&b(false, false, true), Settings::default()),
        Err(SolverError::InconsistentVariableBounds { index: 2, .. })
    ));
    // bounds checked again at solve time
    let mut good = b(false, false, false);
    let mut solver = Solver::new(&good, Settings::default()).unwrap();
    good.bad_bounds = true;
    assert!(matches!(
        solver.solve(&mut good, None),
        Err(SolverError::InconsistentVariableBounds { .. })
    ));
    good.bad_bounds = false;
    // wrong warm-start lengths
    let ws = WarmStart {
        x: vec![1.0; 3],
        ..WarmStart::default()
    };
    assert!(matches!(
        solver.solve(&mut good, Some(&ws)),
        Err(SolverError::WarmStartLength { field: "x", .. })
    ));
    // another structure
    let mut chain = Chain { n: 4, x0: 0.0 };
    assert!(matches!(
        solver.solve(&mut chain, None),
        Err(SolverError::DimensionMismatch { .. })
    ));
    // still usable
    assert_eq!(
        solver.solve(&mut good, None).unwrap().status,
        Status::Solved
    );
    // no final KKT system before a solve
    let mut fresh = Solver::new(&Hs071::default(), Settings::default()).unwrap();
    assert!(matches!(
        fresh.final_kkt(),
        Err(SolverError::KktUnavailable(_))
    ));
    // nor after a solve that did not ask for it, which says so; the same solution
    let no_kkt = Settings {
        final_kkt: false,
        ..Settings::default()
    };
    let mut p = Hs071::default();
    let mut lean = Solver::new(&p, no_kkt).unwrap();
    let x_lean = lean.solve(&mut p, None).unwrap().x.clone();
    match lean.final_kkt().map(|k| k.version) {
        Err(SolverError::KktUnavailable(why)) => assert!(why.contains("final_kkt"), "{why}"),
        other => panic!("expected KktUnavailable, got {other:?}"),
    }
    let x_full = solver.solve(&mut p, None).unwrap().x.clone();
    assert_eq!(x_lean, x_full);
}

#[test]
fn warm_start_after_small_perturbation_takes_few_iterations() {
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let mut p = Hs071::default();
        let mut solver = Solver::new(
            &p,
            Settings {
                mu_strategy: strategy,
                ..Settings::default()
            },
        )
        .unwrap();
        let cold = solver.solve(&mut p, None).unwrap().clone();
        let warm = WarmStart::from_solution(&cold);
        p.eq_shift = 0.05;
        let cold_perturbed = solver.solve(&mut p, None).unwrap().statistics.iterations;
        solver
            .set_settings(Settings {
                mu_strategy: strategy,
                warm_start_init_point: true,
                mu_init: 1e-6,
                ..Settings::default()
            })
            .unwrap();
        let sol = solver.solve(&mut p, Some(&warm)).unwrap();
        eprintln!(
            "HS071 {strategy:?}: perturbed problem cold {} iterations, warm {} iterations ({:?})",
            cold_perturbed, sol.statistics.iterations, sol.status
        );
        assert_eq!(sol.status, Status::Solved);
        assert!(
            sol.statistics.iterations <= 5,
            "warm start took {}",
            sol.statistics.iterations
        );
        assert!(sol.statistics.iterations < cold_perturbed);
        assert!((sol.g[1] - 40.05).abs() < 1e-8);
    }
}

#[test]
fn mu_target_keeps_the_barrier() {
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let mut p = Hs071::default();
        let target = 1e-4;
        let mut solver = Solver::new(
            &p,
            Settings {
                mu_strategy: strategy,
                mu_target: target,
                ..Settings::default()
            },
        )
        .unwrap();
        let sol = solver.solve(&mut p, None).unwrap().clone();
        eprintln!(
            "HS071 mu_target {strategy:?}: {:?} {} iterations mu {}",
            sol.status, sol.statistics.iterations, sol.mu
        );
        assert_eq!(sol.status, Status::Solved);
        assert_eq!(sol.mu, target);
        // complementarity of the active lower bound x1 >= 1 is mu_target, not 0
        let c = (sol.x[0] - 1.0) * sol.z_l[0];
        assert!((c - target).abs() < 1e-8, "x1 z_l1 = {c}");
        // the perturbed solution differs from the exact one by O(mu_target)
        assert!((sol.objective - HS071_F).abs() > 1e-7 && (sol.objective - HS071_F).abs() < 1e-2);
    }
}

#[test]
fn log_and_observer() {
    let mut p = Hs071::default();
    let mut solver = Solver::new(&p, Settings::default()).unwrap();
    let buf = SharedBuf::default();
    solver.set_log_writer(Some(Box::new(buf.clone())));
    let seen: Arc<Mutex<Vec<IterationInfo>>> = Arc::default();
    let seen2 = seen.clone();
    solver.set_observer(Some(Box::new(move |i: &IterationInfo| {
        seen2.lock().unwrap().push(*i)
    })));
    // silent by default
    let iters = solver.solve(&mut p, None).unwrap().statistics.iterations;
    assert!(buf.0.lock().unwrap().is_empty());
    assert_eq!(seen.lock().unwrap().len(), iters + 1);
    assert!(
        seen.lock()
            .unwrap()
            .windows(2)
            .all(|w| w[1].iter == w[0].iter + 1)
    );
    let mut s = solver.settings().clone();
    s.print_level = 5;
    solver.set_settings(s).unwrap();
    solver.solve(&mut p, None).unwrap();
    let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
    eprintln!("{text}");
    assert!(text.starts_with(
        "iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) alpha_du alpha_pr  ls"
    ));
    assert_eq!(text.lines().count(), iters + 2);
}

#[derive(Clone, Default)]
struct SharedBuf(Arc<Mutex<Vec<u8>>>);

impl std::io::Write for SharedBuf {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
