//! The application layer of RL-tuned approximate robust NMPC: it joins the five library
//! crates (the robot's simulator, the model, the solver and OCP, the sensitivities and the
//! learner) into runs that a user starts from the `rl-rnmpc` command line.
#![deny(missing_docs)]

pub mod checkpoint;
pub mod closed_loop;
pub mod closed_loop_cli;
pub mod evaluate;
pub mod features;
pub mod learn;
pub mod mpc;
pub mod policy_gradient;
pub mod scenario;
pub mod simulate;
pub mod solve;
pub mod stats;
pub mod study;

pub use scenario::{Scenario, ScenarioError};

/// Errors of the application layer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AppError {
    /// The scenario could not be loaded.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// An output file could not be written.
    #[error("cannot write `{path}`: {source}")]
    Write {
        /// The path.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A file could not be read.
    #[error("cannot read `{path}`: {source}")]
    Read {
        /// The path.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A theta file is malformed.
    #[error("invalid theta file `{path}`: {reason}")]
    Theta {
        /// The path.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The MPC layer rejected the data.
    #[error(transparent)]
    Mpc(#[from] mpc::MpcError),
    /// A checkpoint file is malformed (e.g. truncated).
    #[error("invalid checkpoint `{path}`: {reason}")]
    Checkpoint {
        /// The path.
        path: String,
        /// What is wrong (the parser's message, with its position).
        reason: String,
    },
    /// A checkpoint does not fit the run that is to resume from it.
    #[error("cannot resume from the checkpoint: `{field}`: {reason}")]
    Resume {
        /// The checkpoint's field.
        field: String,
        /// What differs.
        reason: String,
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

/// The scenario of a command: the file at `path`, or without one the shipped scenario
/// compiled into the binary ([`Scenario::PAPER_RON`]), so that it runs from any folder.
///
/// # Errors
/// [`AppError::Scenario`] for a file that cannot be read, parsed or validated.
pub fn load_scenario(path: Option<&std::path::Path>) -> Result<Scenario, AppError> {
    Ok(match path {
        Some(path) => Scenario::load(path)?,
        None => Scenario::paper()?,
    })
}
