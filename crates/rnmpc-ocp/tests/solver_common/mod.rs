//! Hand-coded, allocation-free test problems shared by the solver tests.
#![allow(unused_imports)]

pub use rnmpc_ocp::test_problems::hand_coded::{Chain, HS071_F, Hs071};
