//! The backends over stages of the Newton matrix (the stagewise blocks and the Riccati
//! recursion) on the OCPs that declare their stages: the same solutions as the sparse
//! backend to rounding, the choice of `Auto`, and the refusals.

use rnmpc_ocp::nlp::{LinearSolverKind, MuStrategy, Nlp, Settings, Solver, SolverError};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::UnicycleTracking;
use rnmpc_ocp::test_problems::robot::{robot_ocp, set_window};

fn settings(kind: LinearSolverKind) -> Settings {
    Settings {
        tol: 1e-8,
        mu_strategy: MuStrategy::Adaptive,
        linear_solver: kind,
        ..Settings::default()
    }
}

/// Cold solves of the robot's robust and nominal NMPC along the lap, each window on a
/// fresh workspace of each backend. Where a staged backend takes as many iterations as
/// the sparse one (the same path but for rounding) the primal and dual solutions agree
/// to 1e-6 of their scale; neither staged backend fails a window the sparse one solves.
#[test]
fn robot_windows_solve_alike_on_every_backend() {
    for kind in [LinearSolverKind::Stagewise, LinearSolverKind::Riccati] {
        for scheme in [Scheme::Robust, Scheme::Nominal] {
            robot_windows_against_sparse(kind, scheme);
        }
    }
}

fn robot_windows_against_sparse(kind: LinearSolverKind, scheme: Scheme) {
    let mut ocp = robot_ocp(scheme);
    let (mut same_path, mut windows, mut sparse_solved, mut staged_solved) = (0, 0, 0, 0);
    let (mut fallbacks, mut iterations) = (0, 0);
    for k0 in (0..320).step_by(16) {
        set_window(&mut ocp, k0);
        let mut sparse = Solver::new(&ocp, settings(LinearSolverKind::Sparse)).unwrap();
        let mut staged = Solver::new(&ocp, settings(kind)).unwrap();
        assert_eq!(staged.linear_solver_in_use(), kind);
        assert_eq!(sparse.linear_solver_in_use(), LinearSolverKind::Sparse);
        let a = sparse.solve(&mut ocp, None).unwrap().clone();
        let b = staged.solve(&mut ocp, None).unwrap().clone();
        fallbacks += staged.riccati_fallbacks();
        iterations += b.statistics.iterations;
        windows += 1;
        sparse_solved += usize::from(a.status.is_success());
        staged_solved += usize::from(b.status.is_success());
        assert!(
            b.status.is_success() || !a.status.is_success(),
            "{kind:?} {scheme:?} window {k0}: {:?}",
            b.status
        );
        if !(a.status.is_success() && b.status.is_success())
            || a.statistics.iterations != b.statistics.iterations
        {
            continue;
        }
        same_path += 1;
        let close = |u: &[f64], v: &[f64], what: &str| {
            let scale = u.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            for (i, (x, y)) in u.iter().zip(v).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-6 * scale,
                    "{kind:?} {scheme:?} window {k0} {what}[{i}]: {x} vs {y}"
                );
            }
        };
        close(&a.x, &b.x, "x");
        close(&a.lambda, &b.lambda, "lambda");
        assert!((a.objective - b.objective).abs() <= 1e-9 * a.objective.abs().max(1.0));
    }
    eprintln!(
        "{kind:?} {scheme:?}: {windows} windows, solved {sparse_solved} sparse / {staged_solved} \
         staged, {same_path} on the same path; {fallbacks} fallbacks in {iterations} iterations"
    );
    assert!(
        same_path * 2 >= windows,
        "{kind:?} {scheme:?}: {same_path} of {windows} on the same path"
    );
}

/// `Auto` takes the Riccati backend for a problem with an OCP's stages, the sparse one
/// for a problem without; `Stagewise` and `Riccati` refuse a problem without stages;
/// switching the backend in the settings keeps the solver's answers.
#[test]
fn auto_picks_the_backend_and_stagewise_needs_stages() {
    let ocp = robot_ocp(Scheme::Robust);
    let solver = Solver::new(&ocp, settings(LinearSolverKind::Auto)).unwrap();
    assert_eq!(solver.linear_solver_in_use(), LinearSolverKind::Riccati);
    // the sizes of the factors (docs/solver.md, "Linear solvers")
    let sparse = Solver::new(&ocp, settings(LinearSolverKind::Sparse)).unwrap();
    let staged = Solver::new(&ocp, settings(LinearSolverKind::Stagewise)).unwrap();
    eprintln!("robust OCP: Riccati {solver:?}, stagewise {staged:?}, sparse {sparse:?}");
    let plain = UnicycleTracking::new(20);
    assert!(plain.stages().is_none());
    let solver = Solver::new(&plain, settings(LinearSolverKind::Auto)).unwrap();
    assert!(!solver.uses_stagewise_backend());
    for kind in [LinearSolverKind::Stagewise, LinearSolverKind::Riccati] {
        let e = Solver::new(&plain, settings(kind)).unwrap_err();
        assert!(
            matches!(&e, SolverError::SymbolicFactorization(m) if m.contains("declares its stages")),
            "{e}"
        );
    }
    let mut solver = Solver::new(&plain, settings(LinearSolverKind::Sparse)).unwrap();
    assert!(
        solver
            .set_settings(settings(LinearSolverKind::Stagewise))
            .is_err()
    );

    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, 40);
    let mut solver = Solver::new(&ocp, settings(LinearSolverKind::Sparse)).unwrap();
    let a = solver.solve(&mut ocp, None).unwrap().clone();
    solver
        .set_settings(settings(LinearSolverKind::Stagewise))
        .unwrap();
    assert!(solver.uses_stagewise_backend());
    let b = solver.solve(&mut ocp, None).unwrap().clone();
    solver
        .set_settings(settings(LinearSolverKind::Sparse))
        .unwrap();
    assert!(!solver.uses_stagewise_backend());
    let c = solver.solve(&mut ocp, None).unwrap().clone();
    assert!(a.status.is_success() && b.status.is_success());
    assert_eq!(a.x, c.x, "switching back reuses the same workspace");
    for (x, y) in a.x.iter().zip(&b.x) {
        assert!((x - y).abs() <= 1e-6 * (1.0 + x.abs()));
    }
}

/// The stages declared by the robot's OCP: lengths, and every stage present.
#[test]
fn the_ocp_declares_one_stage_per_time_step() {
    let ocp = robot_ocp(Scheme::Robust);
    let st = ocp.stages().unwrap();
    assert_eq!(st.variable.len(), ocp.num_variables());
    assert_eq!(st.constraint.len(), ocp.num_constraints());
    let n = ocp.layout().horizon;
    for k in 0..=n {
        assert!(
            st.variable.contains(&k) && st.constraint.contains(&k),
            "stage {k}"
        );
    }
    assert_eq!(st.variable.iter().max(), Some(&n));
    // the first rows (x_0 = s) in stage 0, the dynamics rows of stage 0 in stage 1
    let l = ocp.layout();
    assert_eq!(st.constraint[l.rows[0].initial], 0);
    assert_eq!(st.constraint[l.rows[0].dynamics], 1);
    assert_eq!(st.constraint[l.rows[n - 1].covariance], n);
}
