//! `rl-rnmpc solve`: one `V(s)` or `Q(s, a)` of the robust (or nominal) NMPC, with its
//! gradient in `theta` and, on request, a Hessian, printed as one JSON object.
//!
//! The defaults solve tightly (`tol = 1e-10`, barrier driven to zero: the value is good
//! to about 1e-8 relative). `theta` is read from a RON file holding either the plain
//! sequence of the canonical entries or the structured form the learner writes
//! (`ThetaSpec`); without `--theta` the scenario's is used.

use std::path::PathBuf;

use rl_lstdq::HessianKind;
use rnmpc_ocp::nlp::Settings;
use rnmpc_ocp::ocp::Margin;
use rnmpc_ocp::ocp::Scheme;
use rnmpc_sens::SensitivityOptions;
use serde::Serialize;

use crate::scenario::ThetaSpec;

use crate::AppError;
use crate::mpc::{MpcController, scenario_settings};

/// Options of `rl-rnmpc solve`.
#[derive(Debug, Clone)]
pub struct SolveOptions {
    /// Scenario file.
    pub scenario: Option<PathBuf>,
    /// State `(px, py, psi)`.
    pub state: [f64; 3],
    /// Reference index of the first stage.
    pub k0: usize,
    /// `theta` file (RON), or the scenario's.
    pub theta: Option<PathBuf>,
    /// The action of `Q(s, a)`; `V(s)` without it.
    pub action: Option<[f64; 2]>,
    /// Robust or nominal.
    pub scheme: Scheme,
    /// Margin override.
    pub margin: Option<Margin>,
    /// Requested Hessian: [`HessianKind::Exact`], the total second derivative
    /// (`L_tt - B' K^-1 B`, the Schur complement of the final KKT system,
    /// `rnmpc_sens::SensitivityOptions::HESSIAN`), or [`HessianKind::Approximate`], the
    /// paper's `d2L/dtheta2` at the primal-dual solution.
    pub hessian: Option<HessianKind>,
}

/// The JSON output. Values of a solve that did not converge are `null`: a failed solve
/// has no value, input or derivatives to report.
#[derive(Debug, Clone, Serialize)]
pub struct SolveReport {
    /// Solver status (IPOPT-like name).
    pub status: String,
    /// `V(s)` or `Q(s, a)`.
    pub value: Option<f64>,
    /// `u_0*`.
    pub u0: Option<[f64; 2]>,
    /// Solver iterations (all attempts).
    pub iterations: usize,
    /// Wall time of the solves [s].
    pub solve_time_s: f64,
    /// `dV/dtheta` in canonical order.
    pub gradient: Option<Vec<f64>>,
    /// `d pi / d theta` (2 rows of the canonical entries) of a converged `V` solve.
    pub dpi_dtheta: Option<Vec<Vec<f64>>>,
    /// `d pi / d s` (2 rows of 3) of a converged `V` solve.
    pub dpi_ds: Option<Vec<Vec<f64>>>,
    /// The requested Hessian, row-major rows, canonical order.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hessian: Option<Vec<Vec<f64>>>,
    /// Which Hessian.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hessian_kind: Option<&'static str>,
    /// Names of the theta entries, in order.
    pub theta_names: Vec<String>,
}

/// Reads `theta` from RON: a plain sequence of numbers or a structured `ThetaSpec`.
///
/// # Errors
/// [`AppError::Theta`] naming the file, with RON's position, or a wrong length.
pub fn read_theta(path: &std::path::Path, horizon: usize) -> Result<Vec<f64>, AppError> {
    let text = std::fs::read_to_string(path).map_err(|source| AppError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
    let theta = match ron::from_str::<Vec<f64>>(text) {
        Ok(v) => v,
        Err(plain) => match ron::from_str::<ThetaSpec>(text) {
            // The structured form is checked part by part (`theta.sigma` has 14 entries;
            // the horizon needs 15).
            Ok(spec) => {
                spec.validate(horizon).map_err(|e| theta_error(path, e))?;
                spec.to_canonical()
            }
            Err(structured) => {
                return Err(AppError::Theta {
                    path: path.display().to_string(),
                    reason: format!(
                        "neither a sequence of numbers ({plain}) nor a structured theta \
                         ({}:{}: {})",
                        structured.span.start.line, structured.span.start.col, structured.code
                    ),
                });
            }
        },
    };
    let want = ThetaSpec::canonical_len(horizon);
    if theta.len() != want {
        return Err(AppError::Theta {
            path: path.display().to_string(),
            reason: format!(
                "has {} entries; horizon {horizon} needs {want}",
                theta.len()
            ),
        });
    }
    ThetaSpec::from_canonical(horizon, &theta)
        .and_then(|spec| spec.validate(horizon))
        .map_err(|e| theta_error(path, e))?;
    Ok(theta)
}

/// A theta file's validation error, naming the entry (`theta.sigma[3]`).
fn theta_error(path: &std::path::Path, e: crate::ScenarioError) -> AppError {
    AppError::Theta {
        path: path.display().to_string(),
        reason: match e {
            crate::ScenarioError::Invalid { field, reason } => format!("`{field}` {reason}"),
            other => other.to_string(),
        },
    }
}

/// Runs the solve.
///
/// # Errors
/// [`AppError`] for a bad scenario, theta file, state or action.
pub fn solve(options: &SolveOptions) -> Result<SolveReport, AppError> {
    let mut scenario = crate::load_scenario(options.scenario.as_deref())?;
    if let Some(m) = options.margin {
        scenario.robust.margin = m;
    }
    if options.state.iter().any(|v| !v.is_finite()) {
        return Err(AppError::Argument {
            argument: "--state".into(),
            reason: "entries must be finite".into(),
        });
    }
    let theta = match &options.theta {
        Some(path) => read_theta(path, scenario.horizon)?,
        None => scenario.theta.to_canonical(),
    };
    let settings = Settings {
        tol: 1e-10,
        ..scenario_settings(&scenario)
    };
    let mut controller = MpcController::new(&scenario, options.scheme, &settings)?;
    controller.set_theta(&theta)?;
    let sens = SensitivityOptions {
        paper_hessian: options.hessian.is_some(),
        primal_dual: false,
        exact_hessian: options.hessian == Some(HessianKind::Exact),
        rows: options.action.is_none(),
    };
    let e = controller.evaluate_one_off(
        &options.state,
        options.k0,
        options.action.as_ref(),
        Some(sens),
    )?;
    let names = controller.ocp().layout().theta;
    let p = names.len();
    let converged = e.status.is_success();
    let (gradient, hessian) = match (&e.sensitivities, converged) {
        (Some(s), true) => {
            let h = match options.hessian {
                Some(HessianKind::Exact) => Some(&s.exact_hessian),
                Some(HessianKind::Approximate) => Some(&s.paper_hessian),
                None => None,
            };
            (
                Some(s.gradient.clone()),
                h.map(|h| h.chunks(p).map(<[f64]>::to_vec).collect()),
            )
        }
        _ => (None, None),
    };
    let (dpi_dtheta, dpi_ds) = match (&e.policy_sensitivities, converged) {
        (Some(r), true) => (
            Some(r.dx_dtheta.chunks(p).map(<[f64]>::to_vec).collect()),
            Some(r.dx_drhs.chunks(3).map(<[f64]>::to_vec).collect()),
        ),
        _ => (None, None),
    };
    Ok(SolveReport {
        status: format!("{:?}", e.status),
        value: converged.then_some(e.value),
        u0: converged.then_some(e.u0),
        iterations: e.iterations,
        solve_time_s: e.solve_time,
        gradient,
        dpi_dtheta,
        dpi_ds,
        hessian,
        hessian_kind: options.hessian.map(|h| match h {
            HessianKind::Exact => "exact",
            HessianKind::Approximate => "paper",
        }),
        theta_names: (0..p).map(|i| names.name(i)).collect(),
    })
}
