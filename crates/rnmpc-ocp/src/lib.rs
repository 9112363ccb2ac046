//! `rnmpc-ocp`: a sparse primal-dual interior-point NLP solver on faer ([`nlp`]), and
//! (later) the transcription of the approximate robust OCP into that NLP.
#![deny(missing_docs)]

pub mod nlp;
pub mod test_problems;
