//! `wmr-sim`: the wheeled mobile robot of the reproduction, as a simulator.
//!
//! * [`reference`]: the figure-eight (lemniscate of Gerono) with its continuous heading,
//!   speed and turn rate, all analytic;
//! * [`plant`]: the real system `x+ = f_d(x, u + v (d1, d2)) + Ts v (0, 0, d2)` with
//!   Gaussian `d1, d2` drawn from a seeded ChaCha stream ([`noise`]);
//! * [`cost`]: the RL baseline cost `L(s, a) = l(s, a) + w' max(0, h(s))`, and [`laps`]:
//!   per-lap bookkeeping (320 steps a lap);
//! * [`closed_loop`]: the plant run under any controller closure, with laps recorded;
//! * [`controller`]: a hand-written kinematic tracking law to drive the simulator;
//! * [`scenario`]: the plant-side sections of a scenario file (reference, obstacles,
//!   input bounds, costs, noise, seeds), each with its checks, and the limits of every
//!   value; the shipped study's file is `scenarios/wmr_paper.ron`, read whole by the
//!   application layer.
//!
//! The robot's model itself (the unicycle with disturbances, the tracking cost, the
//! obstacles) lives in `rnmpc-model`, so that an MPC can use it without the simulator.
#![deny(missing_docs)]

pub mod closed_loop;
pub mod controller;
pub mod cost;
pub mod laps;
pub mod noise;
pub mod plant;
pub mod reference;
pub mod scenario;

pub use scenario::InvalidField;
