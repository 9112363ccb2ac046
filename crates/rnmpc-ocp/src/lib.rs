//! `rnmpc-ocp`: a sparse primal-dual interior-point NLP solver on faer ([`nlp`]), and
//! the transcription of the approximate robust OCP into that NLP ([`ocp`]).
#![deny(missing_docs)]

pub mod nlp;
pub mod ocp;
pub mod test_problems;
