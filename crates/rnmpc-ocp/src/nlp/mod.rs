//! A general sparse primal-dual interior-point NLP solver (IPOPT's class).
//!
//! Nothing here knows about MPC: [`Nlp`] is the problem, the solver works on any
//! implementation of it. The solver treats
//!
//! ```text
//!     min f(x)  s.t.  g_l <= g(x) <= g_u,  x_l <= x <= x_u
//! ```
//!
//! with the primal-dual barrier method and filter line search of Waechter and Biegler
//! (2006), IPOPT's defaults: see the module docs of the iteration (`ipm`), of the KKT
//! linear algebra (`kkt`), of the restoration phase (`resto`) and of [`Solver`] (the
//! final KKT system offered for sensitivity analysis, [`FinalKkt`], with the
//! factorisation [`PivotPairLdlt`] to factorise it).
//!
//! ```no_run
//! # fn demo<P: rnmpc_ocp::nlp::Nlp>(problem: &mut P) -> Result<(), rnmpc_ocp::nlp::SolverError> {
//! use rnmpc_ocp::nlp::{Settings, Solver};
//! let mut solver = Solver::new(&*problem, Settings::default())?;
//! let sol = solver.solve(problem, None)?;
//! println!("{:?} f = {}", sol.status, sol.objective);
//! # Ok(()) }
//! ```

mod ipm;
mod kkt;
mod ldlt;
mod linear_solver;
pub mod problem;
mod resto;
mod riccati;
mod settings;
mod solver;
mod stagewise;
mod types;

pub use kkt::PivotPairLdlt;
pub use ldlt::FactorParts;
pub use problem::{EvalError, EvalResult, INFINITE_BOUND, Nlp, Stages};
pub use settings::{
    AdaptiveMuOracle, BoundMultInitMethod, LinearSolverKind, MuStrategy, NlpScalingMethod,
    PivotPairs, Settings,
};
pub use solver::{FinalKkt, HessianDegeneracy, KktMatrixRef, NOT_IN_SYSTEM, Solver, SolverMemory};
pub use types::{
    IterationInfo, IterationObserver, Solution, SolverError, Statistics, Status, WarmStart,
};
