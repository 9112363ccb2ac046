//! The plant-side sections of a study's scenario file, with their checks.
//!
//! A scenario file (RON, `scenarios/wmr_paper.ron`) is read by the application layer
//! (`rl_rnmpc::Scenario`); the sections that describe the robot and its world are typed
//! here: the figure-eight ([`ReferenceSpec`]), the obstacles ([`ObstacleSpec`]), the
//! input bounds ([`InputBounds`]), the costs ([`CostSpec`]), the plant's disturbances
//! ([`NoiseSpec`]) and the seeds ([`Seeds`]). Each has a `validate` that names the
//! offending field by its dotted path in the file ([`InvalidField`]), builders of the
//! simulator's objects ([`ReferenceSpec::figure_eight`], [`obstacles`],
//! [`CostSpec::baseline_cost`], [`NoiseSpec::levels`]), and the limits every value of a
//! scenario is held to ([`MAX_MAGNITUDE`], [`MAX_WEIGHT`], [`SAMPLING_TIME_RANGE`],
//! [`MIN_OBSTACLE_RADIUS`], [`MIN_LAP_STEPS`]). The checks ([`finite`], [`positive`],
//! [`non_negative`], [`at_most`], [`length`]) are public so that the other sections of a
//! scenario are judged by the same rules and messages.

use rnmpc_model::obstacles::{EllipticObstacle, EllipticObstacles};
use rnmpc_model::tracking::{QuadraticTerminal, QuadraticTracking};
use serde::{Deserialize, Serialize};

use crate::cost::BaselineCost;
use crate::noise::NoiseLevels;
use crate::reference::FigureEight;

/// A value of a scenario out of its domain.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid scenario: `{field}` {reason}")]
pub struct InvalidField {
    /// Dotted path of the field, e.g. `obstacles[1].radii[0]`.
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

/// An [`InvalidField`] for `field`.
pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> InvalidField {
    InvalidField {
        field: field.into(),
        reason: reason.into(),
    }
}

/// The figure-eight reference.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    /// Centre `(cx, cy)` [m].
    pub center: [f64; 2],
    /// Amplitudes `(a, b)` [m] of `px = cx + a sin(w0 t)`, `py = cy + b sin(2 w0 t)`.
    pub amplitude: [f64; 2],
    /// Samples per lap.
    pub lap_steps: usize,
}

/// An elliptic obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Centre [m].
    pub center: [f64; 2],
    /// Semi-axes [m], positive.
    pub radii: [f64; 2],
}

/// Hard input bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputBounds {
    /// Lower bounds `(v, omega)`.
    pub lower: [f64; 2],
    /// Upper bounds `(v, omega)`.
    pub upper: [f64; 2],
}

/// Quadratic tracking weights (diagonals) and the discount.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostSpec {
    /// Diagonal of `Q`.
    pub state_weights: [f64; 3],
    /// Diagonal of `R`.
    pub input_weights: [f64; 2],
    /// Diagonal of `Q_f`.
    pub terminal_weights: [f64; 3],
    /// Discount `gamma` in `(0, 1]`, in the MPC cost and the TD target.
    pub discount: f64,
    /// RL baseline violation weights `w` (one per obstacle).
    pub violation_weights: Vec<f64>,
    /// MPC l1 slack weights on stages `0..N-1` (one per obstacle).
    pub slack_weights: Vec<f64>,
    /// MPC l1 slack weights on the terminal stage (one per obstacle).
    pub terminal_slack_weights: Vec<f64>,
}

/// The plant's disturbances `d1 ~ N(mean_d1, std_d1^2)`, `d2 ~ N(mean_d2, std_d2^2)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Standard deviation of `d1` (speed).
    pub std_d1: f64,
    /// Standard deviation of `d2` (heading).
    pub std_d2: f64,
    /// Mean of `d1` (default 0; e.g. `-0.1`: the robot runs 10 % slower than commanded).
    #[serde(default)]
    pub mean_d1: f64,
    /// Mean of `d2` (default 0).
    #[serde(default)]
    pub mean_d2: f64,
}

/// Seeds of every random draw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Seeds {
    /// The plant's disturbances (ChaCha stream 0) and exploration (stream 1).
    pub base: u64,
}

/// Each value finite.
///
/// # Errors
/// [`InvalidField`] naming the first offending entry (`field[i]` for a sequence).
pub fn finite(field: &str, values: &[f64]) -> Result<(), InvalidField> {
    for (i, v) in values.iter().enumerate() {
        if !v.is_finite() {
            let name = if values.len() == 1 {
                field.to_string()
            } else {
                format!("{field}[{i}]")
            };
            return Err(invalid(name, format!("must be finite, got {v}")));
        }
    }
    Ok(())
}

/// Each value finite and positive.
///
/// # Errors
/// [`InvalidField`] naming the first offending entry.
pub fn positive(field: &str, values: &[f64]) -> Result<(), InvalidField> {
    finite(field, values)?;
    for (i, v) in values.iter().enumerate() {
        if *v <= 0.0 {
            let name = if values.len() == 1 {
                field.to_string()
            } else {
                format!("{field}[{i}]")
            };
            return Err(invalid(name, format!("must be positive, got {v}")));
        }
    }
    Ok(())
}

/// Each value finite and non-negative.
///
/// # Errors
/// [`InvalidField`] naming the first offending entry.
pub fn non_negative(field: &str, values: &[f64]) -> Result<(), InvalidField> {
    finite(field, values)?;
    for (i, v) in values.iter().enumerate() {
        if *v < 0.0 {
            let name = if values.len() == 1 {
                field.to_string()
            } else {
                format!("{field}[{i}]")
            };
            return Err(invalid(name, format!("must be non-negative, got {v}")));
        }
    }
    Ok(())
}

/// The largest magnitude of a position, length, speed, rate, noise level or theta entry
/// a scenario may hold (m, rad, m/s, rad/s). A wheeled robot's scenario lives many orders
/// of magnitude below; the bound keeps every square and product of the transcription and
/// of the stage cost finite (a value of `1e308` would overflow to `inf` and then `NaN`).
pub const MAX_MAGNITUDE: f64 = 1e6;

/// The largest cost weight a scenario may hold: with [`MAX_MAGNITUDE`] a weighted square
/// stays below `1e24`.
pub const MAX_WEIGHT: f64 = 1e12;

/// The sampling time's range (s): below it the reference's angular rate `2 pi / (lap_steps
/// Ts)` and its accelerations leave the range of finite products; above it no plant of
/// the model's kind is meant.
pub const SAMPLING_TIME_RANGE: [f64; 2] = [1e-6, 1e6];

/// The smallest obstacle radius (m): the constraint `1 - ((p - c) / r)^2` stays finite for
/// positions within [`MAX_MAGNITUDE`].
pub const MIN_OBSTACLE_RADIUS: f64 = 1e-6;

/// The fewest samples of a lap: the path's `y` component turns twice a lap, so a lap of
/// fewer than 5 samples samples it at or below its Nyquist rate (a lap of 2 samples sees a
/// straight line).
pub const MIN_LAP_STEPS: usize = 5;

/// Each value at most `max` in magnitude (and finite).
///
/// # Errors
/// [`InvalidField`] naming the first offending entry.
pub fn at_most(field: &str, values: &[f64], max: f64) -> Result<(), InvalidField> {
    finite(field, values)?;
    for (i, v) in values.iter().enumerate() {
        if v.abs() > max {
            let name = if values.len() == 1 {
                field.to_string()
            } else {
                format!("{field}[{i}]")
            };
            return Err(invalid(
                name,
                format!("must be at most {max:e} in magnitude, got {v:e}"),
            ));
        }
    }
    Ok(())
}

/// A sequence of `want` entries (`why` says what asks for that many).
///
/// # Errors
/// [`InvalidField`] naming `field`.
pub fn length(field: &str, len: usize, want: usize, why: &str) -> Result<(), InvalidField> {
    if len == want {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("has {len} entries; {why} needs {want}"),
        ))
    }
}

/// Checks the sampling time: positive and in [`SAMPLING_TIME_RANGE`].
///
/// # Errors
/// [`InvalidField`] naming `sampling_time`.
pub fn validate_sampling_time(sampling_time: f64) -> Result<(), InvalidField> {
    positive("sampling_time", &[sampling_time])?;
    let [ts_min, ts_max] = SAMPLING_TIME_RANGE;
    if !(ts_min..=ts_max).contains(&sampling_time) {
        return Err(invalid(
            "sampling_time",
            format!("must be in [{ts_min:e}, {ts_max:e}] s, got {sampling_time:e}"),
        ));
    }
    Ok(())
}

impl ReferenceSpec {
    /// Checks the centre and the amplitudes (finite, within [`MAX_MAGNITUDE`], positive
    /// amplitudes) and a lap of at least [`MIN_LAP_STEPS`] samples.
    ///
    /// # Errors
    /// [`InvalidField`] naming the first offending field (`reference.amplitude[1]`).
    pub fn validate(&self) -> Result<(), InvalidField> {
        at_most("reference.center", &self.center, MAX_MAGNITUDE)?;
        positive("reference.amplitude", &self.amplitude)?;
        at_most("reference.amplitude", &self.amplitude, MAX_MAGNITUDE)?;
        if self.lap_steps < MIN_LAP_STEPS {
            return Err(invalid(
                "reference.lap_steps",
                format!(
                    "must be at least {MIN_LAP_STEPS} (the path turns twice a lap), got {}",
                    self.lap_steps
                ),
            ));
        }
        Ok(())
    }

    /// The reference path sampled every `sampling_time` seconds.
    pub fn figure_eight(&self, sampling_time: f64) -> FigureEight {
        FigureEight {
            center: self.center,
            amplitude: self.amplitude,
            lap_steps: self.lap_steps,
            sampling_time,
        }
    }
}

/// Checks the obstacles: at least one, each centre within [`MAX_MAGNITUDE`], each radius
/// positive, at least [`MIN_OBSTACLE_RADIUS`] and within [`MAX_MAGNITUDE`].
///
/// # Errors
/// [`InvalidField`] naming the first offending field (`obstacles[1].radii[0]`).
pub fn validate_obstacles(obstacles: &[ObstacleSpec]) -> Result<(), InvalidField> {
    if obstacles.is_empty() {
        return Err(invalid("obstacles", "must hold at least one obstacle"));
    }
    for (j, ob) in obstacles.iter().enumerate() {
        at_most(&format!("obstacles[{j}].center"), &ob.center, MAX_MAGNITUDE)?;
        positive(&format!("obstacles[{j}].radii"), &ob.radii)?;
        at_most(&format!("obstacles[{j}].radii"), &ob.radii, MAX_MAGNITUDE)?;
        for (i, r) in ob.radii.iter().enumerate() {
            if *r < MIN_OBSTACLE_RADIUS {
                return Err(invalid(
                    format!("obstacles[{j}].radii[{i}]"),
                    format!("must be at least {MIN_OBSTACLE_RADIUS:e} m, got {r:e}"),
                ));
            }
        }
    }
    Ok(())
}

/// The obstacle constraints `h_j(s) <= 0` of `obstacles`.
pub fn obstacles(obstacles: &[ObstacleSpec]) -> EllipticObstacles {
    EllipticObstacles {
        obstacles: obstacles
            .iter()
            .map(|o| EllipticObstacle {
                center: o.center,
                radii: o.radii,
            })
            .collect(),
    }
}

impl InputBounds {
    /// Checks both bounds (finite, within [`MAX_MAGNITUDE`]) and `lower <= upper`.
    ///
    /// # Errors
    /// [`InvalidField`] naming the first offending field (`input_bounds.lower[0]`).
    pub fn validate(&self) -> Result<(), InvalidField> {
        at_most("input_bounds.lower", &self.lower, MAX_MAGNITUDE)?;
        at_most("input_bounds.upper", &self.upper, MAX_MAGNITUDE)?;
        for i in 0..2 {
            if self.lower[i] > self.upper[i] {
                return Err(invalid(
                    format!("input_bounds.lower[{i}]"),
                    format!(
                        "exceeds input_bounds.upper[{i}] ({} > {})",
                        self.lower[i], self.upper[i]
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl CostSpec {
    /// Checks the weights (non-negative, at most [`MAX_WEIGHT`]; the per-obstacle ones
    /// `obstacles` long) and the discount (in `(0, 1]`).
    ///
    /// # Errors
    /// [`InvalidField`] naming the first offending field (`cost.slack_weights[1]`).
    pub fn validate(&self, obstacles: usize) -> Result<(), InvalidField> {
        let c = self;
        non_negative("cost.state_weights", &c.state_weights)?;
        at_most("cost.state_weights", &c.state_weights, MAX_WEIGHT)?;
        non_negative("cost.input_weights", &c.input_weights)?;
        at_most("cost.input_weights", &c.input_weights, MAX_WEIGHT)?;
        non_negative("cost.terminal_weights", &c.terminal_weights)?;
        at_most("cost.terminal_weights", &c.terminal_weights, MAX_WEIGHT)?;
        positive("cost.discount", &[c.discount])?;
        if c.discount > 1.0 {
            return Err(invalid(
                "cost.discount",
                format!("must be in (0, 1], got {}", c.discount),
            ));
        }
        for (field, weights) in [
            ("cost.violation_weights", &c.violation_weights),
            ("cost.slack_weights", &c.slack_weights),
            ("cost.terminal_slack_weights", &c.terminal_slack_weights),
        ] {
            length(field, weights.len(), obstacles, "one per obstacle")?;
            non_negative(field, weights)?;
            at_most(field, weights, MAX_WEIGHT)?;
        }
        Ok(())
    }

    /// The stage cost `l`.
    pub fn tracking_cost(&self) -> QuadraticTracking {
        QuadraticTracking {
            state_weights: self.state_weights.to_vec(),
            input_weights: self.input_weights.to_vec(),
        }
    }

    /// The terminal cost `T`.
    pub fn terminal_cost(&self) -> QuadraticTerminal {
        QuadraticTerminal {
            weights: self.terminal_weights.to_vec(),
        }
    }

    /// The RL baseline cost `L` among `obstacles`.
    pub fn baseline_cost(&self, obstacles: EllipticObstacles) -> BaselineCost {
        BaselineCost {
            tracking: self.tracking_cost(),
            obstacles,
            violation_weights: self.violation_weights.clone(),
        }
    }
}

impl NoiseSpec {
    /// Checks the standard deviations (non-negative) and the means, all within
    /// [`MAX_MAGNITUDE`].
    ///
    /// # Errors
    /// [`InvalidField`] naming the first offending field (`noise.std_d1`).
    pub fn validate(&self) -> Result<(), InvalidField> {
        non_negative("noise.std_d1", &[self.std_d1])?;
        non_negative("noise.std_d2", &[self.std_d2])?;
        at_most("noise.std_d1", &[self.std_d1], MAX_MAGNITUDE)?;
        at_most("noise.std_d2", &[self.std_d2], MAX_MAGNITUDE)?;
        at_most("noise.mean_d1", &[self.mean_d1], MAX_MAGNITUDE)?;
        at_most("noise.mean_d2", &[self.mean_d2], MAX_MAGNITUDE)?;
        Ok(())
    }

    /// The plant's noise levels.
    pub fn levels(&self) -> NoiseLevels {
        NoiseLevels {
            std_d1: self.std_d1,
            std_d2: self.std_d2,
            mean_d1: self.mean_d1,
            mean_d2: self.mean_d2,
        }
    }
}
