//! The memory of a solver and of its final KKT system (`Solver::memory`,
//! `FinalSystem::equilibration` and their restores): a fresh pair given another's memory
//! solves and factorises the next problems bit for bit as that one (the equilibration of
//! the final KKT system starts from the previous call's Ruiz iterate, the degeneracy
//! verdicts carry over); bad memories are errors and change nothing.

use rnmpc_ocp::nlp::{HessianDegeneracy, Nlp, Settings, Solver, SolverError, SolverMemory};
use rnmpc_ocp::test_problems::hand_coded::{Chain, Hs071};
use rnmpc_sens::FinalSystem;

/// Both memories.
fn memory(solver: &Solver, system: &mut FinalSystem) -> (SolverMemory, Vec<f64>) {
    (solver.memory(), system.equilibration(solver))
}

/// Solves `problem` and one right-hand side of its final KKT system; the bits of the
/// solution, the KKT solve and its backward error.
fn solve_and_kkt<P: Nlp>(
    solver: &mut Solver,
    system: &mut FinalSystem,
    problem: &mut P,
) -> Vec<u64> {
    let sol = solver.solve(problem, None).unwrap();
    assert!(sol.status.is_success());
    let mut out: Vec<u64> = sol.x.iter().map(|v| v.to_bits()).collect();
    let (n, m) = (problem.num_variables(), problem.num_constraints());
    let mut rx: Vec<f64> = (0..n).map(|j| ((j * 7 % 11) as f64 - 5.0) * 0.3).collect();
    let mut rg: Vec<f64> = (0..m).map(|i| ((i * 5 % 13) as f64 - 6.0) * 0.1).collect();
    let e = system.solve(solver, &mut rx, &mut rg).unwrap();
    out.extend(rx.iter().chain(&rg).map(|v| v.to_bits()));
    out.push(e.to_bits());
    out
}

#[test]
fn a_restored_memory_continues_bit_for_bit() {
    for (name, first, second) in [
        ("HS071", Hs071::default(), Hs071 { eq_shift: 0.5 }),
        ("HS071 shifted", Hs071 { eq_shift: -1.0 }, Hs071::default()),
    ] {
        let (mut a_first, mut second_a, mut second_b) = (first.clone(), second.clone(), second);
        let mut a = Solver::new(&a_first, Settings::default()).unwrap();
        let mut sa = FinalSystem::new();
        solve_and_kkt(&mut a, &mut sa, &mut a_first);
        let saved = memory(&a, &mut sa);
        assert_eq!(saved.1.len(), 4 + 2, "{name}");
        assert!(
            saved.1.iter().any(|&v| v != 1.0),
            "{name}: no equilibration yet"
        );
        let mut b = Solver::new(&second_b, Settings::default()).unwrap();
        let mut sb = FinalSystem::new();
        b.restore_memory(&saved.0);
        sb.restore_equilibration(&b, &saved.1).unwrap();
        assert_eq!(memory(&b, &mut sb), saved, "{name}");
        assert_eq!(
            solve_and_kkt(&mut a, &mut sa, &mut second_a),
            solve_and_kkt(&mut b, &mut sb, &mut second_b),
            "{name}"
        );
        assert_eq!(memory(&a, &mut sa), memory(&b, &mut sb), "{name}");
    }
    // A chain with a fixed variable: the memory has the reduced system's dimension.
    let mut c = Chain { n: 40, x0: 0.5 };
    let mut a = Solver::new(&c, Settings::default()).unwrap();
    let mut sa = FinalSystem::new();
    solve_and_kkt(&mut a, &mut sa, &mut c);
    let (m, e) = memory(&a, &mut sa);
    assert_eq!(e.len(), 39 + 39);
    assert_ne!(m.degeneracy, HessianDegeneracy::Degenerate);
}

#[test]
fn an_equilibration_that_does_not_fit_is_refused_and_changes_nothing() {
    let mut p = Hs071::default();
    let mut a = Solver::new(&p, Settings::default()).unwrap();
    let mut sa = FinalSystem::new();
    solve_and_kkt(&mut a, &mut sa, &mut p);
    let before = memory(&a, &mut sa);
    let mut bad = before.1.clone();
    bad.push(1.0);
    assert!(matches!(
        sa.restore_equilibration(&a, &bad),
        Err(SolverError::DimensionMismatch {
            what: "equilibration",
            ..
        })
    ));
    let mut bad = before.1.clone();
    bad[2] = 0.0;
    assert!(matches!(
        sa.restore_equilibration(&a, &bad),
        Err(SolverError::InvalidSetting {
            field: "equilibration",
            ..
        })
    ));
    bad[2] = f64::NAN;
    assert!(sa.restore_equilibration(&a, &bad).is_err());
    assert_eq!(memory(&a, &mut sa), before);
}
