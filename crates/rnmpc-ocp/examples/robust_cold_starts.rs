//! The cold-start lab of the robot's robust NMPC NLP (the test problem
//! `test_problems::robot`): every 8th window of the lap cold-solved with its outcome, one
//! window's iteration log, a diagnosis of the dual residual and the obstacle rows'
//! multipliers after a number of iterations, the windows through IPOPT's gradient-based
//! NLP scaling as a wrapper, and the HS collection with mu-based bound multipliers.
//!
//! ```text
//! cargo run --release -p rnmpc-ocp --example robust_cold_starts -- sweep [--adaptive] [--nominal] [--unbounded]
//! cargo run --release -p rnmpc-ocp --example robust_cold_starts -- log K0 [--adaptive]
//! cargo run --release -p rnmpc-ocp --example robust_cold_starts -- diagnose K0 ITERATIONS
//! cargo run --release -p rnmpc-ocp --example robust_cold_starts -- scaled GMAX
//! cargo run --release -p rnmpc-ocp --example robust_cold_starts -- hs-mu-based
//! ```

use std::process::ExitCode;

use rnmpc_ocp::nlp::{BoundMultInitMethod, MuStrategy, PivotPairs, Settings, Solver, Status};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::robot::{HORIZON, RobotOcp, robot_ocp, set_window};

fn settings(strategy: MuStrategy) -> Settings {
    Settings {
        tol: 1e-8,
        mu_strategy: strategy,
        ..Settings::default()
    }
}

/// Cold-solves every 8th window of the lap, printing each outcome; returns the windows
/// that failed and the iterations in all.
fn sweep_with(
    scheme: Scheme,
    strategy: MuStrategy,
    pairs: PivotPairs,
) -> (Vec<(usize, Status)>, usize) {
    let print = true;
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

/// The iteration log of the cold solve of window `k0`.
fn log(k0: usize, strategy: MuStrategy) {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, k0);
    let mut s = settings(strategy);
    s.print_level = 5;
    let mut solver = Solver::new(&ocp, s).unwrap();
    solver.set_log_writer(Some(Box::new(std::io::stderr())));
    let sol = solver.solve(&mut ocp, None).unwrap();
    eprintln!("{:?} {:?}", sol.status, sol.statistics);
}

/// The largest dual-residual components and the obstacle
/// rows' multipliers after `max_iter` iterations.
fn diagnose(k0: usize, it: usize) {
    use rnmpc_ocp::nlp::Nlp;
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

/// IPOPT's `nlp_scaling_method = gradient-based` as a wrapper of the NLP:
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

/// Every 8th window cold-solved through [`Scaled`].
fn scaled_sweep(gmax: f64) {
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

/// How many HS problems solve with constant and with mu-based bound multipliers.
fn hs_mu_based() {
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

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |f: &str| args.iter().any(|a| a == f);
    let number = |i: usize| args.get(i).and_then(|v| v.parse::<usize>().ok());
    let strategy = if flag("--adaptive") {
        MuStrategy::Adaptive
    } else {
        MuStrategy::Monotone
    };
    match args.first().map(String::as_str) {
        Some("sweep") => {
            let scheme = if flag("--nominal") {
                Scheme::Nominal
            } else {
                Scheme::Robust
            };
            let pairs = if flag("--unbounded") {
                PivotPairs::Unbounded
            } else {
                PivotPairs::default()
            };
            let (failures, iterations) = sweep_with(scheme, strategy, pairs);
            println!(
                "{scheme:?} {strategy:?} {pairs:?}: {} of 40 solve, {iterations} iterations; \
                 failed: {failures:?}",
                40 - failures.len()
            );
        }
        Some("log") => match number(1) {
            Some(k0) => log(k0, strategy),
            None => return usage(),
        },
        Some("diagnose") => match (number(1), number(2)) {
            (Some(k0), Some(it)) => diagnose(k0, it),
            _ => return usage(),
        },
        Some("scaled") => match args.get(1).and_then(|v| v.parse::<f64>().ok()) {
            Some(gmax) if gmax > 0.0 => scaled_sweep(gmax),
            _ => return usage(),
        },
        Some("hs-mu-based") => hs_mu_based(),
        _ => return usage(),
    }
    ExitCode::SUCCESS
}

fn usage() -> ExitCode {
    eprintln!(
        "usage: robust_cold_starts sweep [--adaptive] [--nominal] [--unbounded] | log K0 \
         [--adaptive] | diagnose K0 ITERATIONS | scaled GMAX | hs-mu-based"
    );
    ExitCode::from(2)
}
