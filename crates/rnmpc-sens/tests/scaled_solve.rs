//! Sensitivities after a solve on a scaled problem (`Settings::nlp_scaling_method`,
//! `obj_scaling_factor`): the solver hands out the final KKT system of the problem
//! itself, so the value, the gradient, the exact Hessian and `dz*/dtheta` of the robot's
//! robust NMPC agree with those of an unscaled solve of the same window (both solves
//! converge to `tol = 1e-10`, so the two points differ by the tolerance, not more).

use rnmpc_ocp::nlp::{MuStrategy, NlpScalingMethod, Settings, Solver};
use rnmpc_ocp::ocp::Scheme;
use rnmpc_ocp::test_problems::robot::{robot_ocp, set_window};
use rnmpc_sens::{SensitivityOptions, SensitivityResult, compute};

/// `max |a - b| / max(1, max |b|)`.
fn max_rel(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn sensitivities(k0: usize, settings: Settings) -> Option<SensitivityResult> {
    let mut ocp = robot_ocp(Scheme::Robust);
    set_window(&mut ocp, k0);
    let mut solver = Solver::new(&ocp, settings).unwrap();
    let status = solver.solve(&mut ocp, None).unwrap().status;
    if !status.is_success() {
        return None;
    }
    Some(compute(&mut solver, &mut ocp, SensitivityOptions::default()).unwrap())
}

#[test]
fn sensitivities_of_a_scaled_solve_match_the_unscaled_ones() {
    let base = Settings {
        tol: 1e-10,
        mu_strategy: MuStrategy::Monotone,
        ..Settings::default()
    };
    // the gradient-based factors (the robot's objective gradient is above 100 at some
    // starts), a small gradient limit that scales every row, and an objective factor
    let scalings = [
        (NlpScalingMethod::GradientBased, 100.0, 1.0),
        (NlpScalingMethod::GradientBased, 1.0, 1.0),
        (NlpScalingMethod::None, 100.0, 0.05),
    ];
    let mut compared = 0;
    for k0 in [0, 40, 96] {
        let Some(plain) = sensitivities(k0, base.clone()) else {
            continue;
        };
        for (method, max_gradient, factor) in scalings {
            let settings = Settings {
                nlp_scaling_method: method,
                nlp_scaling_max_gradient: max_gradient,
                obj_scaling_factor: factor,
                ..base.clone()
            };
            let Some(scaled) = sensitivities(k0, settings) else {
                continue;
            };
            compared += 1;
            let what = format!("k0 {k0}, {method:?}, max gradient {max_gradient}, factor {factor}");
            let dv = (scaled.value - plain.value).abs() / plain.value.abs().max(1.0);
            let dg = max_rel(&scaled.gradient, &plain.gradient);
            let dh = max_rel(&scaled.exact_hessian, &plain.exact_hessian);
            let dx = max_rel(&scaled.dx_dtheta, &plain.dx_dtheta);
            let dl = max_rel(&scaled.dlambda_dtheta, &plain.dlambda_dtheta);
            eprintln!(
                "{what}: value {dv:.1e}, gradient {dg:.1e}, exact Hessian {dh:.1e}, \
                 dx/dtheta {dx:.1e}, dlambda/dtheta {dl:.1e}; residual {:.1e}",
                scaled.kkt_residual
            );
            assert!(dv < 1e-7, "{what}: value {dv}");
            assert!(dg < 1e-6, "{what}: gradient {dg}");
            assert!(dh < 1e-4, "{what}: exact Hessian {dh}");
            assert!(dx < 1e-4, "{what}: dx/dtheta {dx}");
            assert!(dl < 1e-4, "{what}: dlambda/dtheta {dl}");
        }
    }
    assert!(compared >= 6, "only {compared} pairs solved");
}
