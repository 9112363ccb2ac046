//! `Solver::memory` / `Solver::restore_memory`: a fresh workspace given another's memory
//! (the degeneracy verdicts) solves the next problems bit for bit as that one. The final
//! KKT system's memory is `rnmpc-sens`'s (its `tests/final_system_memory.rs`).

mod solver_common;

use rnmpc_ocp::nlp::{HessianDegeneracy, Nlp, Settings, Solver};
use solver_common::{Chain, Hs071};

/// Solves `problem`; the bits of the solution and its multipliers.
fn solve_bits<P: Nlp>(solver: &mut Solver, problem: &mut P) -> Vec<u64> {
    let sol = solver.solve(problem, None).unwrap();
    assert!(sol.status.is_success());
    sol.x
        .iter()
        .chain(&sol.lambda)
        .chain(&sol.z_l)
        .chain(&sol.z_u)
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn a_restored_memory_continues_bit_for_bit() {
    for (name, first, second) in [
        ("HS071", Hs071::default(), Hs071 { eq_shift: 0.5 }),
        ("HS071 shifted", Hs071 { eq_shift: -1.0 }, Hs071::default()),
    ] {
        let (mut a_first, mut second_a, mut second_b) = (first.clone(), second.clone(), second);
        let mut a = Solver::new(&a_first, Settings::default()).unwrap();
        solve_bits(&mut a, &mut a_first);
        let memory = a.memory();
        let mut b = Solver::new(&second_b, Settings::default()).unwrap();
        b.restore_memory(&memory);
        assert_eq!(b.memory(), memory, "{name}");
        assert_eq!(
            solve_bits(&mut a, &mut second_a),
            solve_bits(&mut b, &mut second_b),
            "{name}"
        );
        assert_eq!(a.memory(), b.memory(), "{name}");
    }
    // A chain with a fixed variable: not structurally degenerate.
    let mut c = Chain { n: 40, x0: 0.5 };
    let mut a = Solver::new(&c, Settings::default()).unwrap();
    solve_bits(&mut a, &mut c);
    assert_ne!(a.memory().degeneracy, HessianDegeneracy::Degenerate);
}
