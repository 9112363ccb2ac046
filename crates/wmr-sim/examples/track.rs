//! `wmr-sim` alone: the disturbed robot driven around the figure-eight by hand-written
//! controllers, no optimiser involved.
//!
//! Two controllers run on the same plant with the same seed (common random numbers: the
//! disturbance sequence does not depend on the controller):
//!
//! * `feedforward`: the reference input `u_ref(k)` alone, open loop, so the disturbances
//!   accumulate;
//! * `kanayama`: the crate's kinematic tracking law, `KanayamaController`, clipped to the
//!   scenario's input bounds (it ignores the obstacles).
//!
//! For each, one line per lap: the closed-loop cost `J` (sum of the baseline cost `L`),
//! the steps inside an obstacle, the largest `h_j(s)` and the minimum clearance
//! `min_k min_j -h_j(s_k)`.
//!
//! ```text
//! cargo run -p wmr-sim --example track --release -- [--laps N] [--seed S] [--scenario FILE.ron]
//! ```
//!
//! Without `--scenario` the study's scenario compiled into the example
//! (`scenarios/wmr_paper.ron`) is used. Of a scenario file it reads the plant-side
//! sections, typed in `wmr_sim::scenario`, and skips the others (the MPC's and the
//! learners').

use serde::Deserialize;
use wmr_sim::closed_loop::{ClosedLoopRun, Track, run};
use wmr_sim::controller::KanayamaController;
use wmr_sim::plant::Plant;
use wmr_sim::scenario::{CostSpec, InputBounds, NoiseSpec, ObstacleSpec, ReferenceSpec, Seeds};

/// The plant-side sections of a scenario file.
#[derive(Debug, Deserialize)]
#[serde(rename = "Scenario")]
struct Robot {
    name: String,
    sampling_time: f64,
    initial_state: [f64; 3],
    reference: ReferenceSpec,
    obstacles: Vec<ObstacleSpec>,
    input_bounds: InputBounds,
    cost: CostSpec,
    noise: NoiseSpec,
    seeds: Seeds,
}

impl Robot {
    /// Reads and checks the plant-side sections of the scenario file `text`.
    fn from_ron_str(text: &str) -> Result<Self, Box<dyn std::error::Error>> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let robot: Robot = ron::from_str(text)?;
        wmr_sim::scenario::validate_sampling_time(robot.sampling_time)?;
        robot.reference.validate()?;
        wmr_sim::scenario::validate_obstacles(&robot.obstacles)?;
        robot.input_bounds.validate()?;
        robot.cost.validate(robot.obstacles.len())?;
        robot.noise.validate()?;
        Ok(robot)
    }

    /// The plant, the reference, the baseline cost and the initial state of a run.
    fn track(&self) -> Track {
        Track {
            plant: Plant::new(self.sampling_time, self.noise.levels(), self.seeds.base),
            reference: self.reference.figure_eight(self.sampling_time),
            cost: self
                .cost
                .baseline_cost(wmr_sim::scenario::obstacles(&self.obstacles)),
            initial_state: self.initial_state,
        }
    }
}

fn report(name: &str, out: &ClosedLoopRun) {
    println!("{name}:");
    println!("  lap          J  violating steps    max h  min clearance");
    for lap in &out.laps {
        println!(
            "  {:>3} {:>10.3} {:>16} {:>8.3} {:>14.3}",
            lap.lap, lap.cost, lap.violation_steps, lap.max_violation, lap.min_clearance
        );
    }
    let mean = out.laps.iter().map(|l| l.cost).sum::<f64>() / out.laps.len().max(1) as f64;
    println!(
        "  mean J per lap {mean:.3}, final state {:.3?}",
        out.final_state
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut laps, mut seed, mut path) = (3usize, None::<u64>, None::<String>);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--laps" => laps = value()?.parse()?,
            "--seed" => seed = Some(value()?.parse()?),
            "--scenario" => path = Some(value()?),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let text = match &path {
        Some(p) => std::fs::read_to_string(p)?,
        None => include_str!("../scenarios/wmr_paper.ron").to_string(),
    };
    let mut scenario = Robot::from_ron_str(&text)?;
    if let Some(s) = seed {
        scenario.seeds.base = s;
    }
    let laps = laps.max(1);
    let steps = laps.saturating_mul(scenario.reference.lap_steps);
    println!(
        "scenario `{}`: {} obstacles, Ts = {} s, {} laps of {} steps, seed {}",
        scenario.name,
        scenario.obstacles.len(),
        scenario.sampling_time,
        laps,
        scenario.reference.lap_steps,
        scenario.seeds.base
    );

    // The controller is any closure `(k, &s_k) -> a_k`.
    let track = scenario.track();
    let reference = track.reference;
    let open_loop = run(&track, steps, |k, _x| reference.input(k));
    report("feedforward (u_ref only)", &open_loop);

    let (lower, upper) = (scenario.input_bounds.lower, scenario.input_bounds.upper);
    let kanayama = KanayamaController::new(lower, upper);
    let tracked = run(&track, steps, |k, x| {
        kanayama.control(x, &reference.state(k), &reference.input(k))
    });
    report("kanayama (k_x = 1, k_y = 10, k_psi = 3)", &tracked);

    // Common random numbers: both runs saw the same disturbances.
    assert!(
        open_loop
            .steps
            .iter()
            .zip(&tracked.steps)
            .all(|(a, b)| a.disturbance == b.disturbance)
    );
    Ok(())
}
