//! The transcription of the approximate robust NMPC (and of the nominal NMPC) into an
//! [`crate::nlp::Nlp`], built from `rnmpc-model` traits: any model with its dimensions
//! works, nothing here knows about the robot.
//!
//! * [`config`]: schemes, margins, feedback gains, options;
//! * [`layout`]: the stage-major variable and row layout, and the canonical `theta`;
//! * [`lqr`]: time-varying LQR gains along the reference window;
//! * [`transcription`]: [`RobustOcp`], the NLP itself, with warm starts and the
//!   parameter derivatives that sensitivity analysis needs.

pub mod config;
pub mod layout;
pub mod lqr;
pub mod transcription;

pub use config::{FeedbackGain, Margin, OcpConfig, OcpError, Scheme};
pub use layout::{Layout, StageParameters, ThetaLayout};
pub use transcription::{OcpModel, RobustOcp, StageParameterDerivatives, ThetaDerivativesMut};
