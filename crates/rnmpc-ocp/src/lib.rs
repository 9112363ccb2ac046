//! `rnmpc-ocp`: a sparse primal-dual interior-point NLP solver on faer ([`nlp`]), and
//! the transcription of the approximate robust OCP into that NLP ([`ocp`]).
#![deny(missing_docs)]

pub mod nlp;
pub mod ocp;
/// Test problems with published solutions (the Hock-Schittkowski collection, problems with
/// known outcomes, a scalable OCP) and derivative checks, for this crate's tests,
/// benchmarks and examples: built only with the `test-support` feature, so that users
/// of the solver do not compile them.
#[cfg(feature = "test-support")]
pub mod test_problems;
