//! The final KKT system of the robot's robust NMPC NLP (the shipped scenario's data,
//! N = 15) at converged points along the figure-eight, against the solver's exact matrix.

use rnmpc_ocp::nlp::{MuStrategy, Settings, Solver};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::robot::{robot_ocp, set_window};
use rnmpc_sens::FinalSystem;

/// The final KKT system at converged robust OCP points: `FinalSystem::solve` succeeds
/// with a backward error below 1e-12 and its solution matches `K v` of the solver's exact
/// matrix (`Solver::final_kkt`).
#[test]
fn final_kkt_system_is_solvable_at_converged_points() {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 0);
    let settings = Settings {
        tol: 1e-8,
        mu_strategy: MuStrategy::Monotone,
        ..Settings::default()
    };
    let mut solver = Solver::new(&ocp, settings).unwrap();
    let mut system = FinalSystem::new();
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
        let rel = system
            .solve(&mut solver, &mut r_x, &mut r_g)
            .unwrap_or_else(|e| panic!("k0 {k0}: {e}"));
        let k = solver.final_kkt().unwrap().matrix;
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
            "k0 {k0}: backward error {rel:.2e}, normwise {normwise:.2e}, \
             ||b - Kv|| / ||b|| {plain:.2e}, ||K|| {k_norm:.2e}"
        );
        assert!(plain < 1e-10, "k0 {k0}: {plain}");
        assert!(rel < 1e-12, "k0 {k0}: {rel}");
        assert!(normwise < 1e-12, "k0 {k0}: {normwise}");
    }
    assert!(checked >= 4);
}
