//! Test problems with published or known solutions, for the NLP solver's tests and
//! benchmarks.
//!
//! Every problem here is an [`Nlp`]:
//!
//! ```text
//!     min_x  f(x)   s.t.   g_l <= g(x) <= g_u,   x_l <= x <= x_u.
//! ```
//!
//! - [`hock_schittkowski`]: problems of the Hock-Schittkowski collection with their
//!   published starting points and optima, differentiated by the dense
//!   automatic-differentiation adapter [`DenseAd`] (module [`ad`]).
//! - [`outcome`]: problems whose expected outcome is not a plain success: infeasible,
//!   unbounded, degenerate, started far from feasibility, undefined in part of the space,
//!   with fixed variables, with equality and range constraint bounds.
//! - [`ocp`]: a scalable discretised optimal-control problem ([`UnicycleTracking`]) with
//!   hand-coded sparse derivatives and a banded KKT structure, for benchmarks.
//! - [`robot`]: the robot's robust NMPC NLP along its figure-eight (the shipped
//!   scenario's data), for the cold-start tests.
//! - [`hand_coded`]: HS071 and a banded chain with hand-coded derivatives, free of
//!   allocations (warm starts, allocation counts, the final KKT system).
//! - [`check`]: finite-difference and structure checks of any [`Nlp`].
//!
//! Nothing here depends on the solver. Built only with the crate's `test-support` feature.

pub mod ad;
pub mod check;
pub mod hand_coded;
pub mod hs;
pub mod ocp;
pub mod outcome;
pub mod robot;

pub use ad::{AdProblem, DenseAd, Scalar};
pub use hs::HockSchittkowski;
pub use ocp::UnicycleTracking;

use crate::nlp::Nlp;

/// One Hock-Schittkowski problem as an [`Nlp`] together with its published solution.
pub struct HsProblem {
    /// The problem's name, e.g. `"HS071"`.
    pub name: &'static str,
    /// The problem's type in one line (objective, constraints, bounds).
    pub kind: &'static str,
    /// The published optimal objective value `f*`.
    pub f_opt: f64,
    /// The published optimal point `x*` (refined to double precision), where there is one.
    pub x_opt: Option<Vec<f64>>,
    /// Objective values of other local minima (or stationary points) that a local method
    /// may reach from the published start; a solver ending at one of them has not failed.
    pub other_local_minima: Vec<f64>,
    /// The problem, with dense automatic derivatives.
    pub problem: Box<dyn Nlp + Send>,
}

impl std::fmt::Debug for HsProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HsProblem")
            .field("name", &self.name)
            .field("kind", &self.kind)
            .field("f_opt", &self.f_opt)
            .field("x_opt", &self.x_opt)
            .field("other_local_minima", &self.other_local_minima)
            .finish_non_exhaustive()
    }
}

impl HsProblem {
    /// Builds the entry of one Hock-Schittkowski problem.
    pub fn of<P: HockSchittkowski + Send + 'static>(problem: P) -> Self {
        Self {
            name: P::NAME,
            kind: P::KIND,
            f_opt: P::f_opt(),
            x_opt: P::x_opt(),
            other_local_minima: P::other_local_minima(),
            problem: Box::new(DenseAd::new(problem)),
        }
    }
}

/// All Hock-Schittkowski problems of this collection, in the book's order.
///
/// Each call builds fresh problems (with their own scratch); the order and the content
/// are fixed.
pub fn hock_schittkowski() -> Vec<HsProblem> {
    use hs::*;
    vec![
        HsProblem::of(Hs001),
        HsProblem::of(Hs002),
        HsProblem::of(Hs003),
        HsProblem::of(Hs004),
        HsProblem::of(Hs005),
        HsProblem::of(Hs006),
        HsProblem::of(Hs007),
        HsProblem::of(Hs008),
        HsProblem::of(Hs009),
        HsProblem::of(Hs010),
        HsProblem::of(Hs011),
        HsProblem::of(Hs012),
        HsProblem::of(Hs014),
        HsProblem::of(Hs015),
        HsProblem::of(Hs016),
        HsProblem::of(Hs017),
        HsProblem::of(Hs018),
        HsProblem::of(Hs019),
        HsProblem::of(Hs020),
        HsProblem::of(Hs021),
        HsProblem::of(Hs022),
        HsProblem::of(Hs023),
        HsProblem::of(Hs024),
        HsProblem::of(Hs026),
        HsProblem::of(Hs027),
        HsProblem::of(Hs028),
        HsProblem::of(Hs029),
        HsProblem::of(Hs030),
        HsProblem::of(Hs031),
        HsProblem::of(Hs032),
        HsProblem::of(Hs033),
        HsProblem::of(Hs034),
        HsProblem::of(Hs035),
        HsProblem::of(Hs036),
        HsProblem::of(Hs037),
        HsProblem::of(Hs038),
        HsProblem::of(Hs039),
        HsProblem::of(Hs040),
        HsProblem::of(Hs041),
        HsProblem::of(Hs042),
        HsProblem::of(Hs043),
        HsProblem::of(Hs045),
        HsProblem::of(Hs046),
        HsProblem::of(Hs047),
        HsProblem::of(Hs048),
        HsProblem::of(Hs049),
        HsProblem::of(Hs050),
        HsProblem::of(Hs051),
        HsProblem::of(Hs052),
        HsProblem::of(Hs053),
        HsProblem::of(Hs055),
        HsProblem::of(Hs060),
        HsProblem::of(Hs061),
        HsProblem::of(Hs063),
        HsProblem::of(Hs064),
        HsProblem::of(Hs065),
        HsProblem::of(Hs066),
        HsProblem::of(Hs071),
        HsProblem::of(Hs072),
        HsProblem::of(Hs073),
        HsProblem::of(Hs074),
        HsProblem::of(Hs076),
        HsProblem::of(Hs077),
        HsProblem::of(Hs078),
        HsProblem::of(Hs079),
        HsProblem::of(Hs080),
        HsProblem::of(Hs081),
        HsProblem::of(Hs083),
        HsProblem::of(Hs100),
        HsProblem::of(Hs106),
        HsProblem::of(Hs110),
        HsProblem::of(Hs113),
    ]
}

/// The Hock-Schittkowski problem called `name` (e.g. `"HS071"`), if this collection has it.
pub fn hock_schittkowski_by_name(name: &str) -> Option<HsProblem> {
    hock_schittkowski()
        .into_iter()
        .find(|p| p.name.eq_ignore_ascii_case(name))
}
