//! `FinalSystem::solve_columns`: many right-hand sides of the final KKT system at once
//! agree with one-column solves and with the exact matrix, on HS071, a banded chain with
//! a fixed variable and a dense QP (a dense factor through the same row kernels); bad
//! lengths are errors. The Schur complement of sparse columns is `B'` times their
//! solution. One solve gives a parametric sensitivity that central differences confirm.

use rnmpc_ocp::nlp::{EvalResult, Nlp, Settings, Solver, SolverError, Status};
use rnmpc_ocp::test_problems::hand_coded::{Chain, Hs071};
use rnmpc_sens::FinalSystem;

/// `min 1/2 x' Q x - c' x  s.t.  sum x = 1, x >= 0`, `Q = I + 0.01 (1 1')` (dense).
struct DenseQp {
    n: usize,
}

impl DenseQp {
    fn c(&self, j: usize) -> f64 {
        ((j * 7 % 13) as f64 - 6.0) * 0.1
    }
}

impl Nlp for DenseQp {
    fn num_variables(&self) -> usize {
        self.n
    }
    fn num_constraints(&self) -> usize {
        1
    }
    fn bounds(&self, x_l: &mut [f64], x_u: &mut [f64], g_l: &mut [f64], g_u: &mut [f64]) {
        x_l.fill(0.0);
        x_u.fill(f64::INFINITY);
        g_l[0] = 1.0;
        g_u[0] = 1.0;
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.fill(1.0 / self.n as f64);
    }
    fn jacobian_nnz(&self) -> usize {
        self.n
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.fill(0);
        for (j, c) in cols.iter_mut().enumerate() {
            *c = j;
        }
    }
    fn hessian_nnz(&self) -> usize {
        self.n * (self.n + 1) / 2
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        let mut t = 0;
        for i in 0..self.n {
            for j in 0..=i {
                rows[t] = i;
                cols[t] = j;
                t += 1;
            }
        }
    }
    fn objective(&mut self, x: &[f64]) -> EvalResult<f64> {
        let s: f64 = x.iter().sum();
        let sq: f64 = x.iter().map(|v| v * v).sum();
        let lin: f64 = x.iter().enumerate().map(|(j, v)| self.c(j) * v).sum();
        Ok(0.5 * (sq + 0.01 * s * s) - lin)
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) -> EvalResult<()> {
        let s: f64 = x.iter().sum();
        for j in 0..self.n {
            grad[j] = x[j] + 0.01 * s - self.c(j);
        }
        Ok(())
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) -> EvalResult<()> {
        g[0] = x.iter().sum();
        Ok(())
    }
    fn jacobian_values(&mut self, _x: &[f64], values: &mut [f64]) -> EvalResult<()> {
        values.fill(1.0);
        Ok(())
    }
    fn hessian_values(
        &mut self,
        _x: &[f64],
        obj_factor: f64,
        _lambda: &[f64],
        values: &mut [f64],
    ) -> EvalResult<()> {
        let mut t = 0;
        for i in 0..self.n {
            for j in 0..=i {
                values[t] = obj_factor * (0.01 + if i == j { 1.0 } else { 0.0 });
                t += 1;
            }
        }
        Ok(())
    }
}

/// Solves `problem`, then `nc` right-hand sides at once and one by one; checks that they
/// agree and that `K v = b` with the exposed matrix. Returns the worst backward error.
fn check<P: Nlp>(name: &str, problem: &mut P, nc: usize) -> f64 {
    let mut fs = FinalSystem::new();
    let mut solver = Solver::new(&*problem, Settings::default()).unwrap();
    assert!(
        solver.solve(problem, None).unwrap().status.is_success(),
        "{name}"
    );
    let (n, m) = (problem.num_variables(), problem.num_constraints());
    let bx: Vec<f64> = (0..n * nc)
        .map(|t| ((t * 7 % 11) as f64 - 5.0) * 0.3)
        .collect();
    let bg: Vec<f64> = (0..m * nc)
        .map(|t| ((t * 5 % 13) as f64 - 6.0) * 0.1)
        .collect();
    let (mut x, mut g) = (bx.clone(), bg.clone());
    let worst = fs
        .solve_columns(&mut solver, &mut x, &mut g, nc, 1e-14)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(worst < 1e-12, "{name}: backward error {worst}");
    for c in 0..nc {
        let mut cx: Vec<f64> = (0..n).map(|j| bx[j * nc + c]).collect();
        let mut cg: Vec<f64> = (0..m).map(|i| bg[i * nc + c]).collect();
        let (b_x, b_g) = (cx.clone(), cg.clone());
        let e = fs.solve(&mut solver, &mut cx, &mut cg).unwrap();
        assert!(e < 1e-12, "{name}: column {c}: backward error {e}");
        let scale = cx.iter().chain(&cg).fold(1.0f64, |a, v| a.max(v.abs()));
        for j in 0..n {
            let d = (cx[j] - x[j * nc + c]).abs();
            assert!(d <= 1e-10 * scale, "{name}: dx[{j}] column {c}: {d}");
        }
        for i in 0..m {
            let d = (cg[i] - g[i * nc + c]).abs();
            assert!(d <= 1e-10 * scale, "{name}: dlambda[{i}] column {c}: {d}");
        }
        let k = solver.final_kkt().unwrap().matrix;
        let nf = k.free_variables.len();
        let mut v = vec![0.0; k.dim];
        let mut b = vec![0.0; k.dim];
        for (t, &j) in k.free_variables.iter().enumerate() {
            v[t] = cx[j];
            b[t] = b_x[j];
        }
        for (t, &i) in k.active_rows.iter().enumerate() {
            v[nf + t] = cg[i];
            b[nf + t] = b_g[i];
        }
        let mut kv = vec![0.0; k.dim];
        k.multiply(&v, &mut kv);
        let r = kv
            .iter()
            .zip(&b)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        let bn = b.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        assert!(r <= 1e-9 * bn.max(1.0), "{name}: ||K v - b|| = {r}");
    }
    eprintln!("{name}: {nc} columns, worst backward error {worst:.1e}");
    worst
}

#[test]
fn columns_agree_with_single_solves_and_the_matrix() {
    check("HS071", &mut Hs071::default(), 5);
    check("chain", &mut Chain { n: 60, x0: 0.5 }, 9);
    check("dense QP", &mut DenseQp { n: 260 }, 17);
}

#[test]
fn bad_lengths_and_zero_columns() {
    let mut p = Hs071::default();
    let mut fs = FinalSystem::new();
    let mut solver = Solver::new(&p, Settings::default()).unwrap();
    solver.solve(&mut p, None).unwrap();
    assert!(matches!(
        fs.solve_columns(&mut solver, &mut [0.0; 7], &mut [0.0; 4], 2, 1e-14),
        Err(SolverError::DimensionMismatch { what: "r_x", .. })
    ));
    assert!(matches!(
        fs.solve_columns(&mut solver, &mut [0.0; 8], &mut [0.0; 3], 2, 1e-14),
        Err(SolverError::DimensionMismatch { what: "r_g", .. })
    ));
    assert_eq!(
        fs.solve_columns(&mut solver, &mut [], &mut [], 0, 1e-14),
        Ok(0.0)
    );
    // a zero right-hand side has the zero solution
    let (mut x, mut g) = (vec![0.0; 8], vec![0.0; 4]);
    assert_eq!(
        fs.solve_columns(&mut solver, &mut x, &mut g, 2, 1e-14),
        Ok(0.0)
    );
    assert!(x.iter().chain(&g).all(|v| *v == 0.0));
    // refactorising changes nothing
    fs.factor(&mut solver).unwrap();
    let (mut x1, mut g1) = (vec![1.0; 4], vec![1.0; 2]);
    let (mut x2, mut g2) = (vec![1.0; 4], vec![1.0; 2]);
    fs.solve(&mut solver, &mut x1, &mut g1).unwrap();
    fs.factor(&mut solver).unwrap();
    fs.solve(&mut solver, &mut x2, &mut g2).unwrap();
    assert_eq!((x1, g1), (x2, g2));
}

/// `FinalSystem::schur_complement` is `B' X` with `X` the columns' solution, exactly
/// symmetric, with a small check; duplicates are summed.
fn check_schur<P: Nlp>(name: &str, problem: &mut P, nc: usize) {
    let mut fs = FinalSystem::new();
    let mut solver = Solver::new(&*problem, Settings::default()).unwrap();
    assert!(
        solver.solve(problem, None).unwrap().status.is_success(),
        "{name}"
    );
    let (n, m) = (problem.num_variables(), problem.num_constraints());
    // a sparse B: about a third of the entries, one of them stated twice
    let value = |t: usize| ((t * 7 % 11) as f64 - 5.0) * 0.3;
    let (mut bx, mut bg) = (vec![0.0; n * nc], vec![0.0; m * nc]);
    let (mut tx, mut tg) = (Vec::new(), Vec::new());
    for j in 0..n {
        for c in 0..nc {
            if (j + 2 * c) % 3 == 0 {
                bx[j * nc + c] += value(j * nc + c);
                tx.push((j, c, value(j * nc + c)));
            }
        }
    }
    for i in 0..m {
        for c in 0..nc {
            if (i + c) % 2 == 0 {
                bg[i * nc + c] += value(3 * i + c + 1);
                tg.push((i, c, value(3 * i + c + 1)));
            }
        }
    }
    bx[0] += 0.25;
    tx.push((0, 0, 0.25));
    let (mut x, mut g) = (bx.clone(), bg.clone());
    fs.solve_columns(&mut solver, &mut x, &mut g, nc, 1e-14)
        .unwrap();
    let mut reference = vec![0.0; nc * nc];
    for a in 0..nc {
        for b in 0..nc {
            reference[a * nc + b] = (0..n).map(|j| bx[j * nc + a] * x[j * nc + b]).sum::<f64>()
                + (0..m).map(|i| bg[i * nc + a] * g[i * nc + b]).sum::<f64>();
        }
    }
    // With a limit, the factor's growth may already say no (then `out` is untouched);
    // without one, the complement is computed.
    let mut out = vec![f64::NAN; nc * nc];
    let predicted = fs
        .schur_complement(&mut solver, &tx, &tg, nc, &mut out, 1e-10)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    if predicted > 1e-10 {
        assert!(out.iter().all(|v| v.is_nan()), "{name}: out written");
    }
    let check = fs
        .schur_complement(&mut solver, &tx, &tg, nc, &mut out, f64::INFINITY)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    eprintln!("{name}: growth route {predicted:.1e}, check {check:.1e}");
    // Where the growth passes, the check is small; where it does not (HS071's final
    // factor has tiny pivots: check 2.7e-8 unrefined), the check is what it routed on.
    if predicted <= 1e-10 {
        assert!(check < 1e-12, "{name}: check {check}");
    }
    let scale = reference.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let tol = 1e-10f64.max(100.0 * check);
    for a in 0..nc {
        for b in 0..nc {
            let d = (out[a * nc + b] - reference[a * nc + b]).abs();
            assert!(d <= tol * scale, "{name}: ({a}, {b}): {d}");
            assert_eq!(out[a * nc + b], out[b * nc + a], "{name}: symmetry");
        }
    }
}

#[test]
fn schur_complement_is_b_transpose_times_the_columns() {
    check_schur("HS071", &mut Hs071::default(), 5);
    check_schur("chain", &mut Chain { n: 60, x0: 0.5 }, 9);
    check_schur("dense QP", &mut DenseQp { n: 260 }, 17);
}

#[test]
fn schur_complement_rejects_bad_input() {
    let mut p = Hs071::default();
    let mut fs = FinalSystem::new();
    let mut solver = Solver::new(&p, Settings::default()).unwrap();
    solver.solve(&mut p, None).unwrap();
    let mut out = vec![0.0; 4];
    assert!(matches!(
        fs.schur_complement(&mut solver, &[], &[], 2, &mut [0.0; 3], 1e-10),
        Err(SolverError::DimensionMismatch { what: "out", .. })
    ));
    assert!(matches!(
        fs.schur_complement(&mut solver, &[(4, 0, 1.0)], &[], 2, &mut out, 1e-10),
        Err(SolverError::ColumnEntryOutOfRange {
            what: "b_x",
            entry: 0,
            row: 4,
            ..
        })
    ));
    assert!(matches!(
        fs.schur_complement(
            &mut solver,
            &[],
            &[(0, 0, 1.0), (1, 2, 1.0)],
            2,
            &mut out,
            1e-10
        ),
        Err(SolverError::ColumnEntryOutOfRange {
            what: "b_g",
            entry: 1,
            col: 2,
            ..
        })
    ));
    // no entries: the zero matrix; no columns: nothing
    let mut out = vec![f64::NAN; 4];
    assert_eq!(
        fs.schur_complement(&mut solver, &[], &[], 2, &mut out, f64::INFINITY),
        Ok(0.0)
    );
    assert!(out.iter().all(|v| *v == 0.0));
    assert_eq!(
        fs.schur_complement(&mut solver, &[], &[], 0, &mut [], 1e-10),
        Ok(0.0)
    );
}

#[test]
fn final_kkt_system_gives_parametric_sensitivities() {
    // d x*/d b of  sum x_i^2 = 40 + b  by one KKT solve, against central differences.
    let settings = Settings {
        tol: 1e-11,
        ..Settings::default()
    };
    let mut p = Hs071::default();
    let mut solver = Solver::new(&p, settings).unwrap();
    let mut fs = FinalSystem::new();
    solver.solve(&mut p, None).unwrap();
    let mut rx = vec![0.0; 4];
    let mut rg = vec![0.0, 1.0];
    let rel = fs.solve(&mut solver, &mut rx, &mut rg).unwrap();
    assert!(rel < 1e-13, "relative residual {rel}");
    // the exposed matrix reproduces the right-hand side
    {
        let k = solver.final_kkt().unwrap().matrix;
        assert_eq!(k.dim, 6);
        let mut v = vec![0.0; k.dim];
        for (t, &j) in k.free_variables.iter().enumerate() {
            v[t] = rx[j];
        }
        for (t, &i) in k.active_rows.iter().enumerate() {
            v[k.free_variables.len() + t] = rg[i];
        }
        let mut out = vec![0.0; k.dim];
        k.multiply(&v, &mut out);
        let expect = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        for t in 0..k.dim {
            assert!((out[t] - expect[t]).abs() < 1e-12, "K v = {out:?}");
        }
    }
    let h = 1e-5;
    let mut xs = [[0.0; 4]; 2];
    for (s, sign) in [(0, 1.0), (1, -1.0)] {
        p.eq_shift = sign * h;
        let sol = solver.solve(&mut p, None).unwrap();
        assert_eq!(sol.status, Status::Solved);
        xs[s].copy_from_slice(&sol.x);
    }
    for j in 0..4 {
        let fd = (xs[0][j] - xs[1][j]) / (2.0 * h);
        assert!((fd - rx[j]).abs() < 1e-4, "dx[{j}]: fd {fd} kkt {}", rx[j]);
    }
}
