//! Cold starts of the robot's robust NMPC NLP (spec sections 2-3, N = 15) along the
//! figure-eight, both barrier strategies, and the final KKT system at a converged point.
//!
//! `ROBUST_DEBUG=<k0>` prints the iteration log of that window (`ROBUST_ADAPTIVE=1` for
//! adaptive mu); `ROBUST_SWEEP=1` prints every window's status and iteration count.

use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use rnmpc_model::unicycle::DisturbedUnicycle;
use rnmpc_ocp::nlp::{BoundMultInitMethod, MuStrategy, PivotPairs, Settings, Solver, Status};
use rnmpc_ocp::ocp::{FeedbackGain, Margin, OcpConfig, OcpModel, RobustOcp, Scheme};

type RobotOcp =
    RobustOcp<DisturbedUnicycle, QuadraticTracking, QuadraticTerminal, EllipticObstacles>;

const HORIZON: usize = 15;
const TS: f64 = 0.2;

/// The spec's figure-eight reference at time `t`: `[px, py, psi]` and `[v, omega]`.
fn reference(t: f64) -> ([f64; 3], [f64; 2]) {
    let w = 2.0 * std::f64::consts::PI / 64.0;
    let px = -1.0 + 4.0 * (w * t).sin();
    let py = 2.0 + 1.5 * (2.0 * w * t).sin();
    let dpx = 4.0 * w * (w * t).cos();
    let dpy = 3.0 * w * (2.0 * w * t).cos();
    let ddpx = -4.0 * w * w * (w * t).sin();
    let ddpy = -6.0 * w * w * (2.0 * w * t).sin();
    let mut psi = dpy.atan2(dpx);
    if psi > std::f64::consts::FRAC_PI_2 {
        psi -= 2.0 * std::f64::consts::PI;
    }
    let v2 = dpx * dpx + dpy * dpy;
    let omega = (dpx * ddpy - dpy * ddpx) / v2;
    ([px, py, psi], [v2.sqrt(), omega])
}

fn robot_ocp(scheme: Scheme) -> RobotOcp {
    let model = OcpModel {
        dynamics: DisturbedUnicycle::new(TS),
        stage_cost: QuadraticTracking {
            state_weights: vec![10.0, 10.0, 1.0],
            input_weights: vec![1.0, 1.0],
        },
        terminal_cost: QuadraticTerminal {
            weights: vec![10.0, 10.0, 1.0],
        },
        constraints: EllipticObstacles {
            obstacles: vec![
                EllipticObstacle {
                    center: [3.26, 2.0],
                    radii: [0.25, 0.6],
                },
                EllipticObstacle {
                    center: [-5.24, 2.1],
                    radii: [0.22, 0.5],
                },
                EllipticObstacle {
                    center: [1.83, 3.6],
                    radii: [0.5, 0.25],
                },
            ],
        },
    };
    let config = OcpConfig {
        horizon: HORIZON,
        scheme,
        margin: Margin::Paper,
        sqrt_eps: 1e-8,
        discount: 0.99,
        slack_weights: vec![100.0; 3],
        terminal_slack_weights: vec![100.0; 3],
        input_lower: vec![0.0, -1.0],
        input_upper: vec![1.0, 1.0],
        feedback: FeedbackGain::Lqr {
            state_weights: vec![10.0, 10.0, 1.0],
            input_weights: vec![1.0, 1.0],
            terminal_weights: vec![10.0, 10.0, 1.0],
        },
    };
    let mut ocp = RobustOcp::new(model, config).unwrap();
    let tl = ocp.layout().theta;
    let mut theta = vec![0.0; tl.len()];
    if scheme == Scheme::Robust {
        theta[tl.lambda()..tl.lambda() + 6].copy_from_slice(&[0.04, 0.0, 0.0, 0.16, 0.0, 0.16]);
        for k in 1..=HORIZON {
            theta[tl.sigma(k)] = 2.65;
        }
    }
    ocp.set_theta(&theta).unwrap();
    ocp
}

/// Sets the window starting at reference index `k0`, the state being the reference's.
fn set_window(ocp: &mut RobotOcp, k0: usize) {
    let mut x_ref = Vec::with_capacity(3 * (HORIZON + 1));
    let mut u_ref = Vec::with_capacity(2 * HORIZON);
    for j in 0..=HORIZON {
        let (x, u) = reference((k0 + j) as f64 * TS);
        x_ref.extend_from_slice(&x);
        if j < HORIZON {
            u_ref.extend_from_slice(&u);
        }
    }
    let state = x_ref[..3].to_vec();
    ocp.set_problem(&state, &x_ref, &u_ref).unwrap();
}

fn settings(strategy: MuStrategy) -> Settings {
    let mut s = Settings {
        tol: 1e-8,
        mu_strategy: strategy,
        ..Settings::default()
    };
    // experiments: ROBUST_SET="constr_mult_init_max=0,mu_init=1"
    if let Ok(v) = std::env::var("ROBUST_SET") {
        for kv in v.split(',').filter(|t| !t.is_empty()) {
            let (k, v) = kv.split_once('=').expect("name=value");
            let v: f64 = v.parse().expect("number");
            match k {
                "constr_mult_init_max" => s.constr_mult_init_max = v,
                "mu_init" => s.mu_init = v,
                "bound_mult_init_val" => s.bound_mult_init_val = v,
                "bound_push" => s.bound_push = v,
                "bound_frac" => s.bound_frac = v,
                "max_soc" => s.max_soc = v as usize,
                "mu_based" => {
                    if v != 0.0 {
                        s.bound_mult_init_method = BoundMultInitMethod::MuBased;
                    }
                }
                _ => panic!("unknown setting {k}"),
            }
        }
    }
    s
}

/// Cold-solves every 8th window of the lap; returns the windows that failed.
fn sweep(scheme: Scheme, strategy: MuStrategy) -> (Vec<(usize, Status)>, usize) {
    sweep_with(scheme, strategy, PivotPairs::default())
}

/// [`sweep`] with the given pivot pairs.
fn sweep_with(
    scheme: Scheme,
    strategy: MuStrategy,
    pairs: PivotPairs,
) -> (Vec<(usize, Status)>, usize) {
    let print = std::env::var("ROBUST_SWEEP").is_ok();
    let mut ocp = robot_ocp(scheme);
    set_window(&mut ocp, 0);
    let s = Settings {
        pivot_pairs: pairs,
        ..settings(strategy)
    };
    let mut solver = Solver::new(&ocp, s).unwrap();
    let mut failures = Vec::new();
    let mut iterations = 0;
    for k0 in (0..320).step_by(8) {
        set_window(&mut ocp, k0);
        let sol = solver.solve(&mut ocp, None).unwrap();
        iterations += sol.statistics.iterations;
        if print {
            eprintln!(
                "{scheme:?} {strategy:?} k0 {k0:3}: {:?} in {} iterations ({} restoration)",
                sol.status, sol.statistics.iterations, sol.statistics.restoration_iterations
            );
        }
        if !sol.status.is_success() {
            failures.push((k0, sol.status));
        }
    }
    (failures, iterations)
}

#[test]
fn debug_log() {
    let Ok(k0) = std::env::var("ROBUST_DEBUG") else {
        return;
    };
    let k0: usize = k0.parse().expect("ROBUST_DEBUG=<k0>");
    let strategy = if std::env::var("ROBUST_ADAPTIVE").is_ok() {
        MuStrategy::Adaptive
    } else {
        MuStrategy::Monotone
    };
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, k0);
    let mut s = settings(strategy);
    s.print_level = 5;
    let mut solver = Solver::new(&ocp, s).unwrap();
    solver.set_log_writer(Some(Box::new(std::io::stderr())));
    let sol = solver.solve(&mut ocp, None).unwrap();
    eprintln!("{:?} {:?}", sol.status, sol.statistics);
}

#[test]
fn nominal_cold_starts_all_solve() {
    let (failures, _) = sweep(Scheme::Nominal, MuStrategy::Monotone);
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn robust_cold_starts_monotone() {
    let (failures, iterations) = sweep(Scheme::Robust, MuStrategy::Monotone);
    eprintln!("monotone: failures {failures:?}, {iterations} iterations");
    // Measured: 34 of 40 solve; fails at k0 = 32, 40, 80, 120, 232, 240 (docs/solver.md).
    assert!(40 - failures.len() >= 34, "{failures:?}");
}

/// Cold-solves with `bound_mult_init_method = mu-based`.
fn sweep_mu_based(strategy: MuStrategy) -> Vec<(usize, Status)> {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 0);
    let mut s = settings(strategy);
    s.bound_mult_init_method = BoundMultInitMethod::MuBased;
    let mut solver = Solver::new(&ocp, s).unwrap();
    let mut failures = Vec::new();
    for k0 in (0..320).step_by(8) {
        set_window(&mut ocp, k0);
        let sol = solver.solve(&mut ocp, None).unwrap();
        if !sol.status.is_success() {
            failures.push((k0, sol.status));
        }
    }
    failures
}

#[test]
fn robust_cold_starts_adaptive_mu_based_bound_multipliers() {
    let failures = sweep_mu_based(MuStrategy::Adaptive);
    eprintln!("adaptive, mu-based z0: failures {failures:?}");
    // Measured: 38 of 40 solve; fails at k0 = 32, 40 (docs/solver.md).
    assert!(40 - failures.len() >= 38, "{failures:?}");
}

#[test]
fn robust_cold_starts_adaptive() {
    let (failures, iterations) = sweep(Scheme::Robust, MuStrategy::Adaptive);
    eprintln!("adaptive: failures {failures:?}, {iterations} iterations");
    // Measured: 34 of 40 solve; fails at k0 = 24, 32, 40, 64, 72, 232 (docs/solver.md).
    assert!(40 - failures.len() >= 34, "{failures:?}");
}

#[test]
fn robust_cold_starts_adaptive_all_unbounded_pairs() {
    let (failures, iterations) =
        sweep_with(Scheme::Robust, MuStrategy::Adaptive, PivotPairs::Unbounded);
    eprintln!("adaptive, unbounded pairs: failures {failures:?}, {iterations} iterations");
    assert!(failures.is_empty(), "{failures:?}");
}

/// `ROBUST_DIAG=<k0>,<max_iter>`: the largest dual-residual components and the obstacle
/// rows' multipliers after `max_iter` iterations.
#[test]
fn diagnose() {
    use rnmpc_ocp::nlp::Nlp;
    let Ok(v) = std::env::var("ROBUST_DIAG") else {
        return;
    };
    let (k0, it) = v.split_once(',').unwrap();
    let (k0, it): (usize, usize) = (k0.parse().unwrap(), it.parse().unwrap());
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, k0);
    let mut s = settings(MuStrategy::Monotone);
    s.max_iter = it;
    let mut solver = Solver::new(&ocp, s).unwrap();
    let sol = solver.solve(&mut ocp, None).unwrap().clone();
    let (n, m) = (ocp.num_variables(), ocp.num_constraints());
    let mut grad = vec![0.0; n];
    ocp.gradient(&sol.x, &mut grad).unwrap();
    let mut rows = vec![0; ocp.jacobian_nnz()];
    let mut cols = vec![0; ocp.jacobian_nnz()];
    ocp.jacobian_structure(&mut rows, &mut cols);
    let mut jv = vec![0.0; ocp.jacobian_nnz()];
    ocp.jacobian_values(&sol.x, &mut jv).unwrap();
    let mut r: Vec<f64> = (0..n).map(|j| grad[j] - sol.z_l[j] + sol.z_u[j]).collect();
    for p in 0..jv.len() {
        r[cols[p]] += jv[p] * sol.lambda[rows[p]];
    }
    let l = ocp.layout().clone();
    let name = |j: usize| {
        for (k, v) in l.variables.iter().enumerate() {
            if j >= v.x && j < v.x + 3 {
                return format!("x{k}[{}]", j - v.x);
            }
            if v.has_u && j >= v.u && j < v.u + 2 {
                return format!("u{k}[{}]", j - v.u);
            }
            if v.has_sigma && j >= v.sigma && j < v.sigma + 6 {
                return format!("S{k}[{}]", j - v.sigma);
            }
            if j >= v.zeta && j < v.zeta + 3 {
                return format!("z{k}[{}]", j - v.zeta);
            }
        }
        "?".into()
    };
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|a, b| r[*b].abs().partial_cmp(&r[*a].abs()).unwrap());
    eprintln!(
        "{:?} after {} iterations, mu {}",
        sol.status, sol.statistics.iterations, sol.mu
    );
    for &j in &idx[..12] {
        eprintln!(
            "  {:8} r {:10.3e} x {:10.3e} g {:10.3e}",
            name(j),
            r[j],
            sol.x[j],
            grad[j]
        );
    }
    let mut g = vec![0.0; m];
    ocp.constraints(&sol.x, &mut g).unwrap();
    for k in 0..=HORIZON {
        let o = l.rows[k].obstacles;
        let st = l.state(&sol.x, k);
        eprintln!(
            "  k {k:2} x ({:6.3},{:6.3}) g {:?} y {:?} zeta {:?}",
            st[0],
            st[1],
            &g[o..o + 3]
                .iter()
                .map(|v| format!("{v:.2e}"))
                .collect::<Vec<_>>(),
            &sol.lambda[o..o + 3]
                .iter()
                .map(|v| format!("{v:.2e}"))
                .collect::<Vec<_>>(),
            &sol.x[l.variables[k].zeta..l.variables[k].zeta + 3]
                .iter()
                .map(|v| format!("{v:.2e}"))
                .collect::<Vec<_>>()
        );
        if k >= 1 {
            eprintln!(
                "       Sigma {:?}",
                l.sigma(&sol.x, k)
                    .iter()
                    .map(|v| format!("{v:.2e}"))
                    .collect::<Vec<_>>()
            );
        }
    }
}

/// IPOPT's `nlp_scaling_method = gradient-based` as a wrapper (experiment):
/// `s_f = min(1, g_max / ||grad f(x0)||_inf)`, `s_i = min(1, g_max / ||grad g_i(x0)||_inf)`.
struct Scaled<'a> {
    p: &'a mut RobotOcp,
    sf: f64,
    sg: Vec<f64>,
    rows: Vec<usize>,
    lam: Vec<f64>,
}

impl<'a> Scaled<'a> {
    fn new(p: &'a mut RobotOcp, gmax: f64) -> Self {
        use rnmpc_ocp::nlp::Nlp;
        let (n, m) = (p.num_variables(), p.num_constraints());
        let mut x = vec![0.0; n];
        p.initial_point(&mut x);
        let mut g = vec![0.0; n];
        p.gradient(&x, &mut g).unwrap();
        let gi = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let sf = (gmax / gi).min(1.0);
        let nj = p.jacobian_nnz();
        let (mut r, mut c) = (vec![0; nj], vec![0; nj]);
        p.jacobian_structure(&mut r, &mut c);
        let mut v = vec![0.0; nj];
        p.jacobian_values(&x, &mut v).unwrap();
        let mut rn = vec![0.0f64; m];
        for e in 0..nj {
            rn[r[e]] = rn[r[e]].max(v[e].abs());
        }
        let sg = rn
            .iter()
            .map(|&a| if a > 0.0 { (gmax / a).min(1.0) } else { 1.0 })
            .collect();
        Self {
            p,
            sf,
            sg,
            rows: r,
            lam: vec![0.0; m],
        }
    }
}

impl rnmpc_ocp::nlp::Nlp for Scaled<'_> {
    fn num_variables(&self) -> usize {
        self.p.num_variables()
    }
    fn num_constraints(&self) -> usize {
        self.p.num_constraints()
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        self.p.bounds(x_l, x_u, g_l, g_u);
        for i in 0..g_l.len() {
            g_l[i] *= self.sg[i];
            g_u[i] *= self.sg[i];
        }
    }
    fn initial_point(&self, x: &mut [f64]) {
        self.p.initial_point(x)
    }
    fn jacobian_nnz(&self) -> usize {
        self.p.jacobian_nnz()
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.p.jacobian_structure(rows, cols)
    }
    fn hessian_nnz(&self) -> usize {
        self.p.hessian_nnz()
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        self.p.hessian_structure(rows, cols)
    }
    fn objective(&mut self, x: &[f64]) -> rnmpc_ocp::nlp::EvalResult<f64> {
        Ok(self.sf * self.p.objective(x)?)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.p.gradient(x, grad)?;
        grad.iter_mut().for_each(|v| *v *= self.sf);
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.p.constraints(x, g)?;
        g.iter_mut().zip(&self.sg).for_each(|(v, s)| *v *= s);
        Ok(())
    }
    fn jacobian_values(&mut self, x: &[f64], values: &mut [f64]) -> rnmpc_ocp::nlp::EvalResult<()> {
        self.p.jacobian_values(x, values)?;
        for (v, &r) in values.iter_mut().zip(&self.rows) {
            *v *= self.sg[r];
        }
        Ok(())
    }
    fn hessian_values(
        &mut self,
        x: &[f64],
        obj_factor: f64,
        lambda: &[f64],
        values: &mut [f64],
    ) -> rnmpc_ocp::nlp::EvalResult<()> {
        for i in 0..lambda.len() {
            self.lam[i] = lambda[i] * self.sg[i];
        }
        self.p
            .hessian_values(x, obj_factor * self.sf, &self.lam, values)
    }
}

#[test]
fn scaled_sweep() {
    let Ok(gmax) = std::env::var("ROBUST_SCALED") else {
        return;
    };
    let gmax: f64 = gmax.parse().unwrap();
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        let mut ocp = robot_ocp(Scheme::Robust);
        set_window(&mut ocp, 0);
        let mut solver = Solver::new(&ocp, settings(strategy)).unwrap();
        let mut failures = Vec::new();
        let mut iterations = 0;
        for k0 in (0..320).step_by(8) {
            set_window(&mut ocp, k0);
            let mut sc = Scaled::new(&mut ocp, gmax);
            let sol = solver.solve(&mut sc, None).unwrap();
            iterations += sol.statistics.iterations;
            if !sol.status.is_success() {
                failures.push((k0, sol.status));
            }
        }
        eprintln!("scaled {gmax} {strategy:?}: {failures:?} {iterations} iterations");
    }
}

/// The final KKT system at converged robust OCP points: `solve_kkt` succeeds with a
/// relative residual below 1e-12 and its solution matches `K v` of `final_kkt_matrix`.
#[test]
fn final_kkt_system_is_solvable_at_converged_points() {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 0);
    let mut solver = Solver::new(&ocp, settings(MuStrategy::Monotone)).unwrap();
    let (n, m) = (
        rnmpc_ocp::nlp::Nlp::num_variables(&ocp),
        rnmpc_ocp::nlp::Nlp::num_constraints(&ocp),
    );
    let mut checked = 0;
    for k0 in [0, 8, 16, 48, 96, 160] {
        set_window(&mut ocp, k0);
        let status = solver.solve(&mut ocp, None).unwrap().status;
        if !status.is_success() {
            continue;
        }
        checked += 1;
        // a right-hand side with entries of different sizes
        let r_x0: Vec<f64> = (0..n).map(|j| ((j * 7 % 11) as f64 - 5.0) * 0.3).collect();
        let r_g0: Vec<f64> = (0..m).map(|i| ((i * 5 % 13) as f64 - 6.0) * 0.1).collect();
        let (mut r_x, mut r_g) = (r_x0.clone(), r_g0.clone());
        let rel = solver
            .solve_kkt(&mut r_x, &mut r_g)
            .unwrap_or_else(|e| panic!("k0 {k0}: {e}"));
        let k = solver.final_kkt_matrix().unwrap();
        let v: Vec<f64> = k
            .free_variables
            .iter()
            .map(|&j| r_x[j])
            .chain(k.active_rows.iter().map(|&i| r_g[i]))
            .collect();
        let b: Vec<f64> = k
            .free_variables
            .iter()
            .map(|&j| r_x0[j])
            .chain(k.active_rows.iter().map(|&i| r_g0[i]))
            .collect();
        let mut kv = vec![0.0; k.dim];
        k.multiply(&v, &mut kv);
        let k_norm = {
            let mut rs = vec![0.0f64; k.dim];
            for c in 0..k.dim {
                for p in k.col_ptr[c]..k.col_ptr[c + 1] {
                    let r = k.row_idx[p];
                    rs[r] += k.values[p].abs();
                    if r != c {
                        rs[c] += k.values[p].abs();
                    }
                }
            }
            rs.iter().fold(0.0f64, |a, &x| a.max(x))
        };
        let inf = |x: &[f64]| x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let r: Vec<f64> = b.iter().zip(&kv).map(|(b, kv)| b - kv).collect();
        let normwise = inf(&r) / (inf(&b) + k_norm * inf(&v));
        let plain = inf(&r) / inf(&b);
        eprintln!(
            "k0 {k0}: solve_kkt backward error {rel:.2e}, normwise {normwise:.2e}, \
             ||b - Kv|| / ||b|| {plain:.2e}, ||K|| {k_norm:.2e}"
        );
        assert!(plain < 1e-10, "k0 {k0}: {plain}");
        assert!(rel < 1e-12, "k0 {k0}: {rel}");
        assert!(normwise < 1e-12, "k0 {k0}: {normwise}");
    }
    assert!(checked >= 4);
}

/// `ROBUST_HS_MU_BASED=1`: how many HS problems solve with mu-based bound multipliers.
#[test]
fn hs_with_mu_based_bound_multipliers() {
    if std::env::var("ROBUST_HS_MU_BASED").is_err() {
        return;
    }
    for strategy in [MuStrategy::Monotone, MuStrategy::Adaptive] {
        for method in [BoundMultInitMethod::Constant, BoundMultInitMethod::MuBased] {
            let (mut ok, mut total, mut iters) = (0, 0, 0);
            for mut p in rnmpc_ocp::test_problems::hock_schittkowski() {
                let s = Settings {
                    mu_strategy: strategy,
                    bound_mult_init_method: method,
                    ..Settings::default()
                };
                let mut solver = Solver::new(&*p.problem, s).unwrap();
                let sol = solver.solve(&mut *p.problem, None).unwrap();
                total += 1;
                iters += sol.statistics.iterations;
                if sol.status.is_success() {
                    ok += 1;
                }
            }
            eprintln!("HS {strategy:?} {method:?}: {ok}/{total} solved, {iters} iterations");
        }
    }
}
