//! IPOPT's gradient-based NLP scaling on the Hock-Schittkowski collection, against no
//! scaling, with adaptive mu (the settings of `hs_ipopt_compare.rs`): what it changes
//! per problem (printed with `--nocapture`), that it finds HS016's global minimum
//! `f* = 0.25` from the published start as IPOPT does (without scaling both end at the
//! other vertex, `f = 23.1447`), and that the solution it returns is the unscaled one.
//!
//! ```text
//! cargo test -p rnmpc-ocp --release --test hs_nlp_scaling -- --nocapture
//! ```

use rnmpc_ocp::nlp::{MuStrategy, NlpScalingMethod, Settings, Solver, WarmStart};
use rnmpc_ocp::test_problems::hock_schittkowski;

fn settings(method: NlpScalingMethod) -> Settings {
    Settings {
        mu_strategy: MuStrategy::Adaptive,
        nlp_scaling_method: method,
        ..Settings::default()
    }
}

#[test]
fn gradient_based_scaling_on_the_hs_collection() {
    let mut rows = Vec::new();
    let (mut it_none, mut it_grad, mut ok_none, mut ok_grad, mut changed) = (0, 0, 0, 0, 0);
    let mut hs016 = None;
    for mut p in hock_schittkowski() {
        let mut a = Solver::new(&*p.problem, settings(NlpScalingMethod::None)).unwrap();
        let sa = a.solve(&mut *p.problem, None).unwrap().clone();
        let mut b = Solver::new(&*p.problem, settings(NlpScalingMethod::GradientBased)).unwrap();
        let sb = b.solve(&mut *p.problem, None).unwrap().clone();
        it_none += sa.statistics.iterations;
        it_grad += sb.statistics.iterations;
        ok_none += usize::from(sa.status.is_success());
        ok_grad += usize::from(sb.status.is_success());
        let differs = sa.statistics.iterations != sb.statistics.iterations;
        changed += usize::from(differs);
        if differs || (sa.objective - sb.objective).abs() > 1e-6 * sa.objective.abs().max(1.0) {
            rows.push(format!(
                "| {} | {} {:?} | {:.8} | {} {:?} | {:.8} |",
                p.name,
                sa.statistics.iterations,
                sa.status,
                sa.objective,
                sb.statistics.iterations,
                sb.status,
                sb.objective
            ));
        }
        if p.name == "HS016" {
            hs016 = Some((sa.objective, sb.objective));
        }
    }
    eprintln!(
        "| problem | none: iterations, status | f | gradient-based: iterations, status | f |"
    );
    eprintln!("| --- | --- | --- | --- | --- |");
    for r in &rows {
        eprintln!("{r}");
    }
    eprintln!(
        "none: {ok_none} solved, {it_none} iterations; gradient-based: {ok_grad} solved, {it_grad} iterations; {changed} problems change"
    );
    let (f_none, f_grad) = hs016.expect("HS016 in the collection");
    assert!(
        (f_none - 23.144_660_1).abs() < 1e-4,
        "HS016 unscaled: {f_none}"
    );
    assert!((f_grad - 0.25).abs() < 1e-6, "HS016 scaled: {f_grad}");
    assert!(
        ok_grad + 2 >= ok_none,
        "{ok_grad} solved with scaling, {ok_none} without"
    );
}

/// A scaled solve returns the problem's own solution: the objective, the constraint
/// values and the multipliers satisfy the unscaled stationarity `grad f + J' lambda -
/// z_l + z_u = 0`; the final KKT system is the unscaled problem's; a warm start from it
/// converges at once; `obj_scaling_factor` alone scales too.
#[test]
fn a_scaled_solve_returns_the_unscaled_solution() {
    let mut problems = hock_schittkowski();
    let p = problems
        .iter_mut()
        .find(|p| p.name == "HS071")
        .expect("HS071");
    let nlp = &mut *p.problem;
    let mut plain = Solver::new(&*nlp, settings(NlpScalingMethod::None)).unwrap();
    let a = plain.solve(nlp, None).unwrap().clone();
    for (method, factor) in [
        (NlpScalingMethod::GradientBased, 1.0),
        (NlpScalingMethod::None, 0.01),
        (NlpScalingMethod::GradientBased, 7.0),
    ] {
        let s = Settings {
            obj_scaling_factor: factor,
            nlp_scaling_max_gradient: 1.0,
            ..settings(method)
        };
        let mut scaled = Solver::new(&*nlp, s.clone()).unwrap();
        let b = scaled.solve(nlp, None).unwrap().clone();
        assert!(b.status.is_success(), "{method:?} {factor}: {:?}", b.status);
        assert!(
            (a.objective - b.objective).abs() < 1e-6,
            "{} vs {}",
            a.objective,
            b.objective
        );
        for (x, y) in a.g.iter().zip(&b.g) {
            assert!((x - y).abs() < 1e-6, "g: {x} vs {y}");
        }
        for (x, y) in a.lambda.iter().zip(&b.lambda) {
            assert!((x - y).abs() < 1e-5 * (1.0 + x.abs()), "lambda: {x} vs {y}");
        }
        for (x, y) in a.z_l.iter().zip(&b.z_l) {
            assert!((x - y).abs() < 1e-5 * (1.0 + x.abs()), "z_l: {x} vs {y}");
        }
        // the final KKT system is the problem's own: its entries are those of the
        // unscaled solve's (but for the barrier terms of active bounds, which grow as the
        // final mu shrinks and differ between the two runs)
        {
            let k_a = plain.final_kkt().unwrap().matrix;
            let k_b = scaled.final_kkt().unwrap().matrix;
            assert_eq!(k_a.col_ptr, k_b.col_ptr);
            assert_eq!(k_a.row_idx, k_b.row_idx);
            let mut compared = 0;
            for (x, y) in k_a.values.iter().zip(k_b.values) {
                if x.abs().max(y.abs()) < 1e3 {
                    compared += 1;
                    assert!(
                        (x - y).abs() < 1e-5 * (1.0 + x.abs()),
                        "{method:?} {factor}: final KKT entry {x} vs {y}"
                    );
                }
            }
            assert!(
                compared >= k_a.values.len() / 2,
                "{compared} entries compared"
            );
        }
        // a warm start from the unscaled solution is a solution of the scaled problem
        let warm = WarmStart::from_solution(&b);
        scaled
            .set_settings(Settings {
                warm_start_init_point: true,
                mu_init: 1e-9,
                ..s
            })
            .unwrap();
        let c = scaled.solve(nlp, Some(&warm)).unwrap();
        assert!(
            c.status.is_success() && c.statistics.iterations <= 3,
            "{:?}",
            c.statistics
        );
        assert!((c.objective - a.objective).abs() < 1e-6);
    }
    let bad = Settings {
        obj_scaling_factor: 0.0,
        ..Settings::default()
    };
    assert!(Solver::new(&*nlp, bad).is_err());
}
