//! The robot of the shipped scenario: its plant-side sections, read from
//! `scenarios/wmr_paper.ron` (the other sections of the file are skipped).
#![allow(dead_code)]

use serde::Deserialize;
use wmr_sim::closed_loop::Track;
use wmr_sim::cost::BaselineCost;
use wmr_sim::plant::Plant;
use wmr_sim::reference::FigureEight;
use wmr_sim::scenario::{CostSpec, InputBounds, NoiseSpec, ObstacleSpec, ReferenceSpec, Seeds};

/// The plant-side sections of a scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(rename = "Scenario")]
pub struct Robot {
    pub sampling_time: f64,
    pub initial_state: [f64; 3],
    pub reference: ReferenceSpec,
    pub obstacles: Vec<ObstacleSpec>,
    pub input_bounds: InputBounds,
    pub cost: CostSpec,
    pub noise: NoiseSpec,
    pub seeds: Seeds,
}

impl Robot {
    /// The shipped scenario's robot.
    pub fn paper() -> Self {
        ron::from_str(include_str!("../../scenarios/wmr_paper.ron"))
            .expect("the shipped scenario parses")
    }

    pub fn figure_eight(&self) -> FigureEight {
        self.reference.figure_eight(self.sampling_time)
    }

    pub fn baseline_cost(&self) -> BaselineCost {
        self.cost
            .baseline_cost(wmr_sim::scenario::obstacles(&self.obstacles))
    }

    pub fn plant(&self) -> Plant {
        Plant::new(self.sampling_time, self.noise.levels(), self.seeds.base)
    }

    pub fn track(&self) -> Track {
        Track {
            plant: self.plant(),
            reference: self.figure_eight(),
            cost: self.baseline_cost(),
            initial_state: self.initial_state,
        }
    }
}
