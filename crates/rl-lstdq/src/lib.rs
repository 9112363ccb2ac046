//! `rl-lstdq`: second-order least-squares temporal-difference Q-learning.
//!
//! For a parameterised action-value function `Q_theta` and transitions
//! `(s_i, a_i, L_i, s_{i+1})`, the temporal-difference error and its gradient are
//!
//! ```text
//!   delta_i      = L_i + gamma V_theta(s_{i+1}) - Q_theta(s_i, a_i),
//!   grad delta_i = gamma grad V_theta(s_{i+1}) - grad Q_theta(s_i, a_i),
//! ```
//!
//! and a batch gives the Newton system of `E[delta grad Q] = 0`:
//!
//! ```text
//!   A = mean(delta_i H(Q_i) + grad Q_i grad delta_i'),   b = mean(delta_i grad Q_i),
//!   theta <- theta - alpha A^-1 b.
//! ```
//!
//! [`batch::BatchStatistics`] accumulates `A` and `b`. This crate knows nothing of robots
//! or of MPC: it learns through whatever approximator supplies `Q`, `V` and their
//! derivatives.
#![deny(missing_docs)]

pub mod batch;
