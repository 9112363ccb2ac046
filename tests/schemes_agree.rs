//! Consistency of the schemes: two different cold starts reach the same optimum, and the
//! robust NMPC at `Lambda = 0` equals the nominal NMPC up to the smoothing constant
//! `m(sigma) sqrt(eps)` of the guarded root.

use rl_rnmpc::Scenario;
use rl_rnmpc::mpc::{build_ocp, closed_loop_settings};
use rnmpc_ocp::nlp::{Nlp, PivotPairs, Settings, Solver, WarmStart};
use rnmpc_ocp::ocp::Scheme;

fn window(s: &Scenario, k0: usize) -> (Vec<f64>, Vec<f64>) {
    let r = s.figure_eight();
    let n = s.horizon;
    let x: Vec<f64> = (k0..=k0 + n).flat_map(|k| r.state(k)).collect();
    let u: Vec<f64> = (k0..k0 + n).flat_map(|k| r.input(k)).collect();
    (x, u)
}

#[test]
fn two_cold_starts_reach_the_same_optimum() {
    let s = Scenario::paper().unwrap();
    let settings = Settings {
        tol: 1e-10,
        ..closed_loop_settings()
    };
    for k0 in [0, 100, 160] {
        let (x_ref, u_ref) = window(&s, k0);
        let state = s.figure_eight().state(k0);
        let state = [state[0] + 0.05, state[1] - 0.05, state[2] + 0.1];
        let mut ocp = build_ocp(&s, Scheme::Robust).unwrap();
        ocp.set_problem(&state, &x_ref, &u_ref).unwrap();
        let mut solver = Solver::new(&ocp, settings.clone()).unwrap();
        // Start 1: the reference window.
        let a = solver.solve(&mut ocp, None).unwrap().clone();
        assert!(a.status.is_success(), "k0 {k0}: {:?}", a.status);
        // Start 2: a straight line at the reference speed from the state, heading held.
        let n = s.horizon;
        let v = u_ref[0];
        let states: Vec<f64> = (0..=n)
            .flat_map(|k| {
                let t = 0.2 * k as f64;
                [
                    state[0] + v * t * state[2].cos(),
                    state[1] + v * t * state[2].sin(),
                    state[2],
                ]
            })
            .collect();
        let inputs: Vec<f64> = (0..n).flat_map(|_| [v, 0.0]).collect();
        let mut warm = WarmStart {
            x: vec![0.0; ocp.num_variables()],
            ..Default::default()
        };
        ocp.guess_from_trajectory(&states, &inputs, &mut warm.x);
        let b = solver.solve(&mut ocp, Some(&warm)).unwrap().clone();
        assert!(b.status.is_success(), "k0 {k0}: {:?}", b.status);
        assert!(
            (a.objective - b.objective).abs() < 1e-8 * a.objective.abs().max(1.0),
            "k0 {k0}: {} vs {}",
            a.objective,
            b.objective
        );
        let (ua, ub) = (
            ocp.first_input(&a.x).to_vec(),
            ocp.first_input(&b.x).to_vec(),
        );
        for i in 0..2 {
            assert!((ua[i] - ub[i]).abs() < 1e-6, "k0 {k0}: u0 {ua:?} vs {ub:?}");
        }
    }
}

#[test]
fn robust_at_zero_lambda_is_nominal_up_to_the_smoothing_constant() {
    let mut s = Scenario::paper().unwrap();
    s.theta.lambda = [0.0; 6];
    let settings = Settings {
        tol: 1e-10,
        ..closed_loop_settings()
    };
    let margin = (2.0 * s.theta.sigma[0]).sqrt() * s.robust.sqrt_eps.sqrt();
    // States whose tightened rows are inactive: where one is active, its multiplier times
    // the -6e11 curvature at Sigma = 0 defeats the interior-point method from any start
    // (measured at k0 = 28, 72), as the spec warns; the nominal scheme is its own NLP.
    for k0 in [0, 60, 100, 200] {
        let (x_ref, u_ref) = window(&s, k0);
        let state = s.figure_eight().state(k0);
        let mut nominal = build_ocp(&s, Scheme::Nominal).unwrap();
        nominal.set_problem(&state, &x_ref, &u_ref).unwrap();
        let mut ns = Solver::new(&nominal, settings.clone()).unwrap();
        let n = ns.solve(&mut nominal, None).unwrap().clone();
        assert!(n.status.is_success(), "k0 {k0}: nominal {:?}", n.status);
        // With Lambda = 0 every Sigma_k is 0, where the guarded root's curvature is
        // -m / (4 eps^1.5) ~ -6e11: any multiplier of a tightened row that is not tiny
        // makes the NLP violently non-convex, and a cold start fails (the spec warns of
        // it). Starting at the nominal optimum, primal and dual, keeps the inactive rows'
        // multipliers at their ~mu/s values.
        let mut robust = build_ocp(&s, Scheme::Robust).unwrap();
        robust.set_problem(&state, &x_ref, &u_ref).unwrap();
        let (mut st, mut inp) = (Vec::new(), Vec::new());
        nominal.trajectory(&n.x, &mut st, &mut inp);
        // Primal and dual values of the nominal optimum, mapped stage by stage; the
        // covariance rows get zero multipliers (Sigma = 0 solves them exactly).
        let (nl, rl) = (nominal.layout().clone(), robust.layout().clone());
        let mut warm = WarmStart {
            x: vec![0.0; rl.n],
            lambda: vec![0.0; rl.m],
            z_l: vec![0.0; rl.n],
            z_u: vec![0.0; rl.n],
        };
        robust.guess_from_trajectory(&st, &inp, &mut warm.x);
        for k in 0..=nl.horizon {
            let (a, b) = (&nl.variables[k], &rl.variables[k]);
            let mut map = |from: usize, to: usize, len: usize| {
                for i in 0..len {
                    warm.x[to + i] = n.x[from + i];
                    warm.z_l[to + i] = n.z_l[from + i];
                    warm.z_u[to + i] = n.z_u[from + i];
                }
            };
            map(a.x, b.x, nl.nx);
            if a.has_u {
                map(a.u, b.u, nl.nu);
            }
            map(a.zeta, b.zeta, nl.nh);
            let (ra, rb) = (&nl.rows[k], &rl.rows[k]);
            for j in 0..nl.nh {
                warm.lambda[rb.obstacles + j] = n.lambda[ra.obstacles + j];
            }
            if k < nl.horizon {
                for i in 0..nl.nx {
                    warm.lambda[rb.dynamics + i] = n.lambda[ra.dynamics + i];
                }
            }
            if k == 0 {
                for i in 0..nl.nx {
                    warm.lambda[rb.initial + i] = n.lambda[ra.initial + i];
                }
            }
        }
        let rset = Settings {
            warm_start_init_point: true,
            mu_init: 1e-9,
            warm_start_bound_push: 1e-9,
            warm_start_bound_frac: 1e-9,
            warm_start_mult_bound_push: 1e-12,
            // At Lambda = 0 every Sigma_k is 0 and every tightened row sits at the kink
            // of the smoothed root, whose Hessian is ~ eps^(-3/2) = 1e12 times its
            // multiplier: KKT entries up to 1e17, hundreds of eigenvalues below 1e-12 of
            // the largest. The inertia of an exact (delta_w = 0) factorisation means
            // nothing there; the structural regularisation (delta_w > 0 on every
            // iteration, the solver's behaviour without pivot pairs) solves it.
            pivot_pairs: PivotPairs::Off,
            ..settings.clone()
        };
        let mut rs = Solver::new(&robust, rset).unwrap();
        let r = rs.solve(&mut robust, Some(&warm)).unwrap().clone();
        assert!(r.status.is_success(), "k0 {k0}: robust {:?}", r.status);
        // Every Sigma_k stays 0.
        let l = robust.layout().clone();
        for k in 1..=l.horizon {
            assert!(
                l.sigma(&r.x, k).iter().all(|v| v.abs() < 1e-12),
                "Sigma_{k} != 0"
            );
        }
        // The robust rows are h + m sqrt(eps) <= zeta: a shift of every tightened row by
        // the constant, which changes V by at most (sum of their multipliers) * constant.
        let multipliers: f64 = (1..=l.horizon)
            .flat_map(|k| (0..l.nh).map(move |j| (k, j)))
            .map(|(k, j)| r.lambda[l.rows[k].obstacles + j].max(0.0))
            .sum();
        let bound = 1.5 * multipliers * margin + 1e-7;
        let diff = (n.objective - r.objective).abs();
        eprintln!(
            "k0 {k0}: V nominal {} robust {} diff {diff:.2e} bound {bound:.2e} iterations {}",
            n.objective, r.objective, r.statistics.iterations
        );
        assert!(
            diff <= bound,
            "k0 {k0}: V {} vs {} (bound {bound})",
            n.objective,
            r.objective
        );
    }
}
