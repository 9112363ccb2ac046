//! Solver options, with IPOPT's names and defaults.
//!
//! Every tolerance refers to the quantities of Waechter and Biegler (2006): the scaled
//! overall optimality error
//!
//! ```text
//!     E_0 = max( ||grad L||_inf / s_d,  ||c(x)||_inf,  ||X Z e - mu_target e||_inf / s_c ),
//!     s_d = max(s_max, (||y||_1 + ||z||_1) / (m + n_z)) / s_max,
//!     s_c = max(s_max, ||z||_1 / n_z) / s_max,          s_max = 100,
//! ```
//!
//! is compared with `tol`, and the unscaled dual infeasibility, constraint violation and
//! complementarity with `dual_inf_tol`, `constr_viol_tol` and `compl_inf_tol`.

use super::types::SolverError;

/// How the barrier parameter `mu` is updated (IPOPT's `mu_strategy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MuStrategy {
    /// Fiacco-McCormick: `mu` stays fixed until the barrier problem is solved to
    /// `kappa_epsilon * mu`, then `mu <- max(tol/10, min(kappa_mu mu, mu^theta_mu))`.
    #[default]
    Monotone,
    /// Nocedal, Waechter and Waltz (2009): each iteration `mu = sigma * avg(compl)` with
    /// `sigma` from the [`AdaptiveMuOracle`], globalised by IPOPT's `kkt-error` progress
    /// test (the KKT error must fall below 0.9999 times one of the last 4 reference
    /// values) that falls back to monotone mode on insufficient progress.
    Adaptive,
}

/// How the adaptive strategy chooses `mu` in its free mode (IPOPT's `mu_oracle`).
///
/// The default here is [`AdaptiveMuOracle::Probing`], unlike IPOPT (whose default is
/// the quality function): on this crate's Hock-Schittkowski set probing solved all 72
/// problems in 768 iterations, the quality function 71 in 799 (HS055, whose Jacobian is
/// rank-deficient, ends `RestorationFailed` after the oracle drops `mu` to 1e-8 at
/// iteration 3); on the unicycle OCP the quality function needs fewer iterations
/// (392 against 798 over the horizons 15..240). See `docs/solver.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdaptiveMuOracle {
    /// Minimise a quality function (a model of the optimality error after the step)
    /// over `sigma` in `mu = sigma * avg(compl)` by golden-section search (IPOPT's
    /// `quality-function`, its default; `IpQualityFunctionMuOracle.cpp`).
    QualityFunction,
    /// Mehrotra's probing heuristic: `sigma = (mu_aff / avg(compl))^3` from the
    /// affine-scaling step, capped at 100 (IPOPT's `probing`).
    #[default]
    Probing,
}

/// How the bound multipliers of a cold start are initialised (IPOPT
/// `bound_mult_init_method`).
///
/// On the robot's robust NMPC NLP (`tests/solver_robust_ocp.rs`, 40 cold starts along the
/// figure-eight) `MuBased` solved 38 with adaptive mu against 34 with `Constant`, and 34
/// with monotone mu (in 1899 iterations against 4267); `Constant` stays the default, as in
/// IPOPT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BoundMultInitMethod {
    /// Every bound multiplier starts at `bound_mult_init_val` (IPOPT `constant`).
    #[default]
    Constant,
    /// Each bound multiplier starts at `mu_init / slack` (IPOPT `mu-based`).
    MuBased,
}

/// Which free variables the Newton matrix's factorisation pivots together with an
/// equality row ([`Settings::pivot_pairs`], `docs/solver.md`, "Pivot pairs").
///
/// Each paired variable without bounds sits next to the lowest-numbered equality row
/// through it that is not yet taken, and the pair's Schur block is pivoted as two 1x1
/// pivots or one 2x2 block (Bunch and Kaufman's test). On the robot's robust NMPC, with
/// `Unbounded` 95 of 96 one-off solves off the reference succeeded where `ZeroDiagonal`
/// managed 73 (a robot that stops has `Sigma_1 = 0`, where the tightened rows' Hessian
/// in `Sigma` is about `-1e11` times their multipliers, and a 1x1 pivot on it spoils the
/// factorisation); its factor has more fill (8 % more instructions per warm lap).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PivotPairs {
    /// No pairs: a pivot-free `L D L^T`. A structurally zero diagonal then forces
    /// `delta_w > 0` in every iteration (IPOPT's `hess_degenerate` path), which can be
    /// the more robust one on extremely ill-conditioned matrices.
    Off,
    /// Pair the variables whose diagonal is structurally zero (no bounds, no Hessian
    /// diagonal entry): the exact zero pivots of a pivot-free factorisation.
    #[default]
    ZeroDiagonal,
    /// Pair every variable without bounds that has an equality row through it.
    Unbounded,
}

/// Which backend factorises the Newton matrix ([`Settings::linear_solver`],
/// `docs/solver.md`, "Linear solvers").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum LinearSolverKind {
    /// The sparse `L D L^T` on a constrained AMD ordering, for any structure.
    #[default]
    Sparse,
    /// The block-tridiagonal `L D L^T` over the stages the problem declares
    /// ([`super::Nlp::stages`]), eliminated from the last stage to the first; a problem
    /// without stages, or whose structure does not fit (an entry of the Newton matrix
    /// between stages that are not adjacent, a pivot pair across stages), is refused
    /// when the solver is built.
    Stagewise,
    /// The Riccati recursion over the stages the problem declares: states defined by
    /// rows from the previous stage, inputs, leaf rows and leaf variables (the OCP
    /// transcription's structure), factorised stage by stage on small dense blocks, with
    /// the sparse backend as the fallback of a factorisation the recursion cannot take
    /// (a zero pivot, a regularised equality row); a problem without stages, or whose
    /// structure does not fit, is refused when the solver is built.
    Riccati,
    /// The Riccati backend where the problem's stages fit it, else the stagewise backend
    /// where they fit that, else the sparse backend.
    Auto,
}

/// How the solver scales the problem before iterating ([`Settings::nlp_scaling_method`],
/// IPOPT's `nlp_scaling_method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NlpScalingMethod {
    /// No scaling but [`Settings::obj_scaling_factor`] (IPOPT `none`).
    #[default]
    None,
    /// IPOPT's `gradient-based`: at the starting point of each solve, the objective is
    /// scaled by `s_f = max(min_value, min(1, max_gradient / ||grad f(x_0)||_inf))` and
    /// each constraint row `i` by `d_i = max(min_value, min(1, max_gradient /
    /// ||grad c_i(x_0)||_inf))` ([`Settings::nlp_scaling_max_gradient`],
    /// [`Settings::nlp_scaling_min_value`]): only gradients larger than
    /// `max_gradient` are scaled down.
    GradientBased,
}

/// Options of the interior-point solver. IPOPT's option names and defaults where IPOPT
/// has the option.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Desired scaled optimality error `E_0` (IPOPT `tol`, 1e-8).
    pub tol: f64,
    /// Scaled optimality error accepted after `acceptable_iter` consecutive iterations
    /// (IPOPT `acceptable_tol`, 1e-6).
    pub acceptable_tol: f64,
    /// Consecutive acceptable iterations before `SolvedToAcceptableLevel`; 0 disables
    /// the acceptable-level test (IPOPT `acceptable_iter`, 15).
    pub acceptable_iter: usize,
    /// Acceptable constraint violation (IPOPT `acceptable_constr_viol_tol`, 1e-2).
    pub acceptable_constr_viol_tol: f64,
    /// Acceptable unscaled dual infeasibility (IPOPT `acceptable_dual_inf_tol`, 1e10).
    pub acceptable_dual_inf_tol: f64,
    /// Acceptable complementarity (IPOPT `acceptable_compl_inf_tol`, 1e-2).
    pub acceptable_compl_inf_tol: f64,
    /// Absolute tolerance on the unscaled constraint violation (IPOPT
    /// `constr_viol_tol`, 1e-4).
    pub constr_viol_tol: f64,
    /// Absolute tolerance on the unscaled dual infeasibility (IPOPT `dual_inf_tol`, 1).
    pub dual_inf_tol: f64,
    /// Absolute tolerance on the unscaled complementarity (IPOPT `compl_inf_tol`, 1e-4).
    pub compl_inf_tol: f64,
    /// Maximum number of iterations, restoration iterations included (IPOPT
    /// `max_iter`, 3000).
    pub max_iter: usize,
    /// Maximum wall-clock time of one solve, in seconds (IPOPT `max_wall_time`, 1e20).
    pub max_wall_time: f64,
    /// Iterates with `||x||_inf` above this are declared diverging (IPOPT
    /// `diverging_iterates_tol`, 1e20).
    pub diverging_iterates_tol: f64,
    /// Initial barrier parameter (IPOPT `mu_init`, 0.1).
    pub mu_init: f64,
    /// Barrier update strategy (IPOPT `mu_strategy`, default monotone).
    pub mu_strategy: MuStrategy,
    /// Oracle of the adaptive strategy's free mode (IPOPT `mu_oracle`; default here
    /// probing, IPOPT's is quality-function: see [`AdaptiveMuOracle`]).
    pub adaptive_mu_oracle: AdaptiveMuOracle,
    /// Final barrier parameter; with `mu_target > 0` the barrier never goes below it and
    /// the termination tests use `X Z e - mu_target e` (IPOPT `mu_target`, 0).
    pub mu_target: f64,
    /// Monotone decrease factor (IPOPT `mu_linear_decrease_factor`, 0.2).
    pub kappa_mu: f64,
    /// Monotone superlinear exponent (IPOPT `mu_superlinear_decrease_power`, 1.5).
    pub theta_mu: f64,
    /// Barrier subproblem tolerance factor (IPOPT `barrier_tol_factor`, 10).
    pub kappa_epsilon: f64,
    /// Lower bound on the fraction-to-the-boundary parameter (IPOPT `tau_min`, 0.99).
    pub tau_min: f64,
    /// Absolute push of the initial point from its bounds (IPOPT `bound_push`, 1e-2).
    pub bound_push: f64,
    /// Relative push of the initial point inside two-sided bounds (IPOPT
    /// `bound_frac`, 1e-2).
    pub bound_frac: f64,
    /// Initial value of the bound multipliers (IPOPT `bound_mult_init_val`, 1).
    pub bound_mult_init_val: f64,
    /// Initialisation of the bound multipliers of a cold start (IPOPT
    /// `bound_mult_init_method`, constant).
    pub bound_mult_init_method: BoundMultInitMethod,
    /// Least-squares constraint multipliers larger than this are discarded (set to 0)
    /// (IPOPT `constr_mult_init_max`, 1e3; 0 means always start from 0).
    pub constr_mult_init_max: f64,
    /// Use the primal and dual values of a [`super::WarmStart`] as the initial point
    /// (IPOPT `warm_start_init_point`, false). When false a warm start supplies only `x`.
    pub warm_start_init_point: bool,
    /// Absolute bound push of a warm-started primal point (IPOPT
    /// `warm_start_bound_push`, 1e-3).
    pub warm_start_bound_push: f64,
    /// Relative bound push of a warm-started primal point (IPOPT
    /// `warm_start_bound_frac`, 1e-3).
    pub warm_start_bound_frac: f64,
    /// Lower bound on warm-started bound multipliers (IPOPT
    /// `warm_start_mult_bound_push`, 1e-3).
    pub warm_start_mult_bound_push: f64,
    /// Warm-started multipliers are clipped to `[-max, max]` (IPOPT
    /// `warm_start_mult_init_max`, 1e6).
    pub warm_start_mult_init_max: f64,
    /// Safeguard of the bound multipliers, `z in [mu/(kappa_sigma s), kappa_sigma mu/s]`
    /// after each step (IPOPT `kappa_sigma`, 1e10).
    pub kappa_sigma: f64,
    /// Maximum number of second-order corrections per line search (IPOPT `max_soc`, 4).
    pub max_soc: usize,
    /// Maximal number of iterative refinement steps per linear solve (IPOPT
    /// `max_refinement_steps`, 10).
    pub max_refinement_steps: usize,
    /// Which variables are factorised together with an equality row, as one
    /// Bunch-Kaufman 1x1-or-2x2 pivot (no IPOPT option; default
    /// [`PivotPairs::ZeroDiagonal`]). A pivot-free `L D L^T` meets an exact zero pivot
    /// on a variable with a structurally zero diagonal in any ordering, which otherwise
    /// forces `delta_w > 0` in every iteration and perturbs every Newton step
    /// (`docs/solver.md`). Changing it rebuilds the workspace's symbolic analysis (the
    /// solver's memory is kept).
    pub pivot_pairs: PivotPairs,
    /// The backend of the Newton matrix's factorisation (IPOPT's `linear_solver` picks
    /// among sparse codes; default [`LinearSolverKind::Sparse`]). Where several
    /// factorise, they give the same inertia and solutions equal to rounding; the
    /// backends over stages also pivot an input that acts only through the dynamics,
    /// where the sparse order meets a zero pivot, and the Riccati one is the cheapest on
    /// an OCP (`docs/solver.md`, "Linear solvers", with the measured costs). Changing it rebuilds the outer workspace's symbolic analysis, like
    /// [`Settings::pivot_pairs`] (the previous workspace is kept, so that switching back
    /// does not rebuild; the solver's memory is kept).
    pub linear_solver: LinearSolverKind,
    /// The problem's scaling (IPOPT `nlp_scaling_method`; IPOPT's default is
    /// `gradient-based`, this solver's [`NlpScalingMethod::None`], chosen on the
    /// measurements of `docs/solver.md`, "NLP scaling"). The iteration, its tolerances
    /// and its log are those of the scaled problem; the [`super::Solution`] is unscaled
    /// (objective, constraint values, multipliers); a warm start is given and returned
    /// unscaled, and so is the final KKT system ([`super::Solver::final_kkt`]: that of
    /// the problem itself, so that sensitivities do not see the scaling).
    pub nlp_scaling_method: NlpScalingMethod,
    /// Gradients above this max-norm are scaled down to it (IPOPT
    /// `nlp_scaling_max_gradient`, 100).
    pub nlp_scaling_max_gradient: f64,
    /// Smallest gradient-based scaling factor (IPOPT `nlp_scaling_min_value`, 1e-8).
    pub nlp_scaling_min_value: f64,
    /// Factor of the objective on top of the gradient-based one (IPOPT
    /// `obj_scaling_factor`, 1; a negative factor maximises).
    pub obj_scaling_factor: f64,
    /// Evaluate the Lagrangian Hessian at the final iterate so that the final KKT system
    /// ([`super::Solver::final_kkt`], used by sensitivities) is available after the solve
    /// (no IPOPT option; default `true`). `false` saves one Hessian evaluation per solve; the final system is then
    /// unavailable (`SolverError::KktUnavailable`).
    pub final_kkt: bool,
    /// Restoration phase penalty `rho` of the l1 infeasibility (IPOPT
    /// `resto_penalty_parameter`, 1000).
    pub resto_penalty_parameter: f64,
    /// Required reduction of the infeasibility before the restoration phase returns
    /// (IPOPT `required_infeasibility_reduction`, 0.9).
    pub required_infeasibility_reduction: f64,
    /// After the restoration phase the bound multipliers are updated by a Newton step for
    /// complementarity and all reset to 1 when the largest exceeds this (IPOPT
    /// `bound_mult_reset_threshold`, 1e3).
    pub bound_mult_reset_threshold: f64,
    /// After the restoration phase the constraint multipliers are the least-squares
    /// estimate when its max-norm is at most this, else 0; 0 always resets them to 0
    /// (IPOPT `constr_mult_reset_threshold`, 0).
    pub constr_mult_reset_threshold: f64,
    /// Verbosity of the iteration log: 0 is silent; 1 or more writes one line per
    /// iteration to the log writer installed with [`super::Solver::set_log_writer`].
    pub print_level: u8,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            tol: 1e-8,
            acceptable_tol: 1e-6,
            acceptable_iter: 15,
            acceptable_constr_viol_tol: 1e-2,
            acceptable_dual_inf_tol: 1e10,
            acceptable_compl_inf_tol: 1e-2,
            constr_viol_tol: 1e-4,
            dual_inf_tol: 1.0,
            compl_inf_tol: 1e-4,
            max_iter: 3000,
            max_wall_time: 1e20,
            diverging_iterates_tol: 1e20,
            mu_init: 0.1,
            mu_strategy: MuStrategy::Monotone,
            adaptive_mu_oracle: AdaptiveMuOracle::Probing,
            mu_target: 0.0,
            kappa_mu: 0.2,
            theta_mu: 1.5,
            kappa_epsilon: 10.0,
            tau_min: 0.99,
            bound_push: 1e-2,
            bound_frac: 1e-2,
            bound_mult_init_val: 1.0,
            bound_mult_init_method: BoundMultInitMethod::Constant,
            constr_mult_init_max: 1e3,
            warm_start_init_point: false,
            warm_start_bound_push: 1e-3,
            warm_start_bound_frac: 1e-3,
            warm_start_mult_bound_push: 1e-3,
            warm_start_mult_init_max: 1e6,
            kappa_sigma: 1e10,
            max_soc: 4,
            max_refinement_steps: 10,
            pivot_pairs: PivotPairs::ZeroDiagonal,
            linear_solver: LinearSolverKind::Sparse,
            nlp_scaling_method: NlpScalingMethod::None,
            nlp_scaling_max_gradient: 100.0,
            nlp_scaling_min_value: 1e-8,
            obj_scaling_factor: 1.0,
            final_kkt: true,
            resto_penalty_parameter: 1000.0,
            required_infeasibility_reduction: 0.9,
            bound_mult_reset_threshold: 1e3,
            constr_mult_reset_threshold: 0.0,
            print_level: 0,
        }
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), SolverError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(SolverError::InvalidSetting { field, value: v })
    }
}

fn nonnegative(field: &'static str, v: f64) -> Result<(), SolverError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(SolverError::InvalidSetting { field, value: v })
    }
}

fn open_unit(field: &'static str, v: f64) -> Result<(), SolverError> {
    if v > 0.0 && v < 1.0 {
        Ok(())
    } else {
        Err(SolverError::InvalidSetting { field, value: v })
    }
}

impl Settings {
    /// Checks every option's range.
    ///
    /// # Errors
    /// [`SolverError::InvalidSetting`] naming the first offending field.
    pub fn validate(&self) -> Result<(), SolverError> {
        positive("tol", self.tol)?;
        positive("acceptable_tol", self.acceptable_tol)?;
        positive(
            "acceptable_constr_viol_tol",
            self.acceptable_constr_viol_tol,
        )?;
        positive("acceptable_dual_inf_tol", self.acceptable_dual_inf_tol)?;
        positive("acceptable_compl_inf_tol", self.acceptable_compl_inf_tol)?;
        positive("constr_viol_tol", self.constr_viol_tol)?;
        positive("dual_inf_tol", self.dual_inf_tol)?;
        positive("compl_inf_tol", self.compl_inf_tol)?;
        if self.max_iter == 0 {
            return Err(SolverError::InvalidSetting {
                field: "max_iter",
                value: 0.0,
            });
        }
        if self.max_wall_time.is_nan() || self.max_wall_time <= 0.0 {
            return Err(SolverError::InvalidSetting {
                field: "max_wall_time",
                value: self.max_wall_time,
            });
        }
        positive("diverging_iterates_tol", self.diverging_iterates_tol)?;
        positive("mu_init", self.mu_init)?;
        nonnegative("mu_target", self.mu_target)?;
        open_unit("kappa_mu", self.kappa_mu)?;
        if !(self.theta_mu > 1.0 && self.theta_mu < 2.0) {
            return Err(SolverError::InvalidSetting {
                field: "theta_mu",
                value: self.theta_mu,
            });
        }
        positive("kappa_epsilon", self.kappa_epsilon)?;
        open_unit("tau_min", self.tau_min)?;
        positive("bound_push", self.bound_push)?;
        if !(self.bound_frac > 0.0 && self.bound_frac <= 0.5) {
            return Err(SolverError::InvalidSetting {
                field: "bound_frac",
                value: self.bound_frac,
            });
        }
        positive("bound_mult_init_val", self.bound_mult_init_val)?;
        nonnegative("constr_mult_init_max", self.constr_mult_init_max)?;
        positive("warm_start_bound_push", self.warm_start_bound_push)?;
        if !(self.warm_start_bound_frac > 0.0 && self.warm_start_bound_frac <= 0.5) {
            return Err(SolverError::InvalidSetting {
                field: "warm_start_bound_frac",
                value: self.warm_start_bound_frac,
            });
        }
        positive(
            "warm_start_mult_bound_push",
            self.warm_start_mult_bound_push,
        )?;
        positive("warm_start_mult_init_max", self.warm_start_mult_init_max)?;
        if !(self.kappa_sigma >= 1.0 && self.kappa_sigma.is_finite()) {
            return Err(SolverError::InvalidSetting {
                field: "kappa_sigma",
                value: self.kappa_sigma,
            });
        }
        positive("resto_penalty_parameter", self.resto_penalty_parameter)?;
        nonnegative(
            "bound_mult_reset_threshold",
            self.bound_mult_reset_threshold,
        )?;
        nonnegative(
            "constr_mult_reset_threshold",
            self.constr_mult_reset_threshold,
        )?;
        open_unit(
            "required_infeasibility_reduction",
            self.required_infeasibility_reduction,
        )?;
        if self.mu_target > 0.0 && self.mu_target > self.mu_init {
            return Err(SolverError::InvalidSetting {
                field: "mu_target",
                value: self.mu_target,
            });
        }
        positive("nlp_scaling_max_gradient", self.nlp_scaling_max_gradient)?;
        if !(self.nlp_scaling_min_value > 0.0 && self.nlp_scaling_min_value <= 1.0) {
            return Err(SolverError::InvalidSetting {
                field: "nlp_scaling_min_value",
                value: self.nlp_scaling_min_value,
            });
        }
        if !(self.obj_scaling_factor.is_finite() && self.obj_scaling_factor != 0.0) {
            return Err(SolverError::InvalidSetting {
                field: "obj_scaling_factor",
                value: self.obj_scaling_factor,
            });
        }
        Ok(())
    }
}
