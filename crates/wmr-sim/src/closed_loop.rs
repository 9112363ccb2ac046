//! Closed-loop simulation of the plant under any controller.
//!
//! At step `k` (reference index `k`, time `k Ts`) the controller sees the measured state
//! `s_k` and returns `a_k`; the plant draws its disturbance and moves to `s_{k+1}`; the
//! baseline cost `L(s_k, a_k)` at the step's reference is recorded, and laps are closed
//! every `lap_steps` steps. The controller is a closure, so an MPC, a learner or the
//! [`crate::controller::KanayamaController`] all drive the same loop with common random
//! numbers (the same seed gives the same disturbance sequence whatever the controller).

use crate::cost::BaselineCost;
use crate::laps::{LapRecorder, LapSummary};
use crate::plant::Plant;
use crate::reference::FigureEight;

/// The most steps a run may have: a run keeps every step in memory (a
/// [`StepRecord`] and, in the application, its solve statistics: about 100 bytes a step,
/// so 5 GB at this limit). Longer runs are refused with an error naming the count.
pub const MAX_RUN_STEPS: usize = 50_000_000;

/// The capacity reserved up front for a run of `steps` steps: at most a lap's worth
/// of thousands, so that a long run grows its buffers as it goes rather than asking for
/// all its memory at the start.
pub fn initial_capacity(steps: usize) -> usize {
    steps.min(1 << 16)
}

/// One simulated step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Step index `k`.
    pub step: usize,
    /// State `s_k`.
    pub state: [f64; 3],
    /// Applied input `a_k`.
    pub input: [f64; 2],
    /// The plant's disturbance `(d1, d2)` drawn at this step.
    pub disturbance: [f64; 2],
    /// Baseline cost `L(s_k, a_k)`.
    pub cost: f64,
    /// `max_j h_j(s_k)`: positive inside some obstacle.
    pub worst_constraint: f64,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRun {
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// The final state `s_K`.
    pub final_state: [f64; 3],
    /// Completed laps.
    pub laps: Vec<LapSummary>,
}

/// What a closed loop runs on: the plant (seeded), the reference and the baseline cost
/// the steps are judged by (laps of the reference's `lap_steps`), and the initial state.
#[derive(Debug, Clone)]
pub struct Track {
    /// The real plant, at the start of its disturbance stream.
    pub plant: Plant,
    /// The reference path.
    pub reference: FigureEight,
    /// The baseline cost `L`.
    pub cost: BaselineCost,
    /// The initial state `s_0`.
    pub initial_state: [f64; 3],
}

/// Runs `steps` steps of the track's plant (a copy, from the start of its stream) from its
/// initial state under `controller`, which is called as `controller(k, &s_k)`.
pub fn run<C>(track: &Track, steps: usize, mut controller: C) -> ClosedLoopRun
where
    C: FnMut(usize, &[f64; 3]) -> [f64; 2],
{
    let reference = &track.reference;
    let cost = &track.cost;
    let mut plant = track.plant.clone();
    let mut laps = LapRecorder::new(reference.lap_steps);
    let mut x = track.initial_state;
    let mut records = Vec::with_capacity(initial_capacity(steps));
    for k in 0..steps {
        let a = controller(k, &x);
        let (x_ref, u_ref) = (reference.state(k), reference.input(k));
        let l = cost.eval(&x, &a, &x_ref, &u_ref);
        let h = cost.constraint_values(&x);
        laps.record(l, &h);
        let (next, d) = plant.step(&x, &a);
        records.push(StepRecord {
            step: k,
            state: x,
            input: a,
            disturbance: d,
            cost: l,
            worst_constraint: h.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        });
        x = next;
    }
    ClosedLoopRun {
        steps: records,
        final_state: x,
        laps: laps.laps().to_vec(),
    }
}
