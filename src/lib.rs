//! The application layer of RL-tuned approximate robust NMPC: it joins the five library
//! crates (the robot's simulator, the model, the solver and OCP, the sensitivities and the
//! learner) into runs that a user starts from the `rl-rnmpc` command line.
#![deny(missing_docs)]

pub mod closed_loop;
pub mod mpc;
pub mod simulate;

/// Errors of the application layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AppError {
    /// The scenario could not be loaded.
    #[error(transparent)]
    Scenario(#[from] wmr_sim::ScenarioError),
    /// An output file could not be written.
    #[error("cannot write `{path}`: {source}")]
    Write {
        /// The path.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A command-line value is out of its domain.
    #[error("invalid argument `{argument}`: {reason}")]
    Argument {
        /// The argument.
        argument: String,
        /// What is wrong.
        reason: String,
    },
}
