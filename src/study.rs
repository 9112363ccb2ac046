//! The study of the spec's section 6: the nominal NMPC, the unlearned robust NMPC and the
//! RL-tuned robust NMPC in closed loop on the real plant, on common random numbers.
//!
//! For each seed `S` (the plant's disturbances come from stream 0 of `S`, the learner's
//! exploration from stream 1) the study runs four closed loops of `laps` laps from the
//! scenario's initial state:
//!
//! * `nmpc`: the nominal NMPC (no `Sigma`, no margins);
//! * `rnmpc`: the approximate robust NMPC at the scenario's `theta`;
//! * `rl-rnmpc`: the robust NMPC learning on-line (second-order LSTDQ with exploration,
//!   one update per batch), as in the paper's figure of `J`;
//! * `rl-rnmpc-frozen`: the robust NMPC at the `theta` learned by `rl-rnmpc`, without
//!   exploration or learning: the fair comparison of the learned parameters.
//!
//! Every run owns its random streams, so the runs are independent jobs: they go in
//! parallel (rayon) and give the same numbers as a sequential run, bit for bit. Only the
//! measured solve times depend on the machine's load.
//!
//! [`write_data`] leaves the raw results as CSV files in one folder; `cargo xtask
//! reproduce` turns them into the figures and the report.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use crate::Scenario;
use crate::scenario::LearningMethod;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use rl_lstdq::UpdateReport;
use rnmpc_ocp::ocp::Scheme;
use wmr_sim::closed_loop::StepRecord;
use wmr_sim::laps::LapSummary;

use crate::AppError;
use crate::closed_loop::{Prediction, run_scheme_observed};
use crate::closed_loop_cli::percentile;
use crate::evaluate::{Candidate, Evaluation, EvaluationOptions, evaluate, sweep_candidates};
use crate::learn::{
    LearningConfig, learning_csv_header, learning_csv_row, run_learning, theta_ron,
};
use crate::mpc::{build_ocp, scenario_settings};
use crate::policy_gradient::{DpgConfig, as_update_report, run_dpg};

/// The closed loops of a learning seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RunKind {
    /// The nominal NMPC.
    Nominal,
    /// The robust NMPC at the scenario's theta.
    Robust,
    /// The robust NMPC learning on-line with this learner.
    Learning(LearningMethod),
}

impl RunKind {
    /// The name used in files and plots: `nmpc`, `rnmpc`, `rl-rnmpc` (LSTDQ, the
    /// paper's RL-RNMPC) and `rl-dpg`.
    pub fn name(self) -> &'static str {
        match self {
            RunKind::Nominal => "nmpc",
            RunKind::Robust => "rnmpc",
            RunKind::Learning(LearningMethod::Lstdq) => "rl-rnmpc",
            RunKind::Learning(LearningMethod::Dpg) => "rl-dpg",
        }
    }
}

/// The evaluation's name of a learner's thetas pooled over the learning seeds
/// ([`Evaluation::add_pooled`]): `lstdq@all`.
pub fn pooled_name(method: LearningMethod) -> String {
    format!("{}@all", method.name())
}

/// The evaluation's name of the theta learned by `method` on `seed`: `lstdq@S`.
pub fn learned_name(method: LearningMethod, seed: u64) -> String {
    format!("{}@{seed}", method.name())
}

/// The held-out evaluation of a study.
#[derive(Debug, Clone)]
pub struct EvaluationPlan {
    /// The evaluation seeds (disjoint from the learning seeds).
    pub seeds: Vec<u64>,
    /// Laps of every evaluation closed loop.
    pub laps: usize,
    /// Also the yardstick ([`crate::evaluate::sweep_candidates`]).
    pub sweep: bool,
}

/// Options of a study.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// The scenario (its seed is replaced by each of `seeds`).
    pub scenario: Scenario,
    /// Laps of every closed loop on a learning seed.
    pub laps: usize,
    /// The LSTDQ learner's settings (its `transitions` is the learning run's length).
    pub learning: LearningConfig,
    /// The policy-gradient learner's settings (the same `transitions`).
    pub dpg: DpgConfig,
    /// The learners to run, in the order of the report.
    pub methods: Vec<LearningMethod>,
    /// One study per learning seed.
    pub seeds: Vec<u64>,
    /// The evaluation of the learned thetas on held-out seeds (`None`: none).
    pub evaluation: Option<EvaluationPlan>,
    /// Worker threads (`None`: rayon's default, one per core).
    pub jobs: Option<usize>,
    /// Progress bars on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

/// One closed loop.
#[derive(Debug, Clone)]
pub struct RunData {
    /// Which run.
    pub kind: RunKind,
    /// Its seed.
    pub seed: u64,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// Completed laps.
    pub laps: Vec<LapSummary>,
    /// Wall time of each step's solves [s] (for `rl-rnmpc`: policy, `Q`, sensitivities
    /// and, every batch, the update).
    pub step_times: Vec<f64>,
    /// Iterations of each step's successful policy solve (0 when unknown or failed).
    pub iterations: Vec<usize>,
    /// Whether each step's policy solve succeeded (otherwise a fallback input ran).
    pub solved: Vec<bool>,
    /// NLP solves and their outcomes (all attempts, retries included).
    pub solves: SolveCounts,
    /// Predictions kept for the trajectory figure.
    pub predictions: Vec<Prediction>,
    /// Wall time of the whole run [s].
    pub wall_time: f64,
}

/// Solve outcomes of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolveCounts {
    /// All policy (`V`) solves, retries included.
    pub policy: usize,
    /// Policy solves that failed.
    pub policy_failed: usize,
    /// `Q` solves (learning only).
    pub q: usize,
    /// `Q` solves that failed.
    pub q_failed: usize,
    /// Transitions the learner dropped.
    pub dropped: usize,
}

/// What one learner produced on one seed.
#[derive(Debug, Clone)]
pub struct LearnerOutcome {
    /// The learner.
    pub method: LearningMethod,
    /// Its update reports (canonical order; for the policy gradient in the columns of
    /// LSTDQ's, [`crate::policy_gradient::as_update_report`]).
    pub updates: Vec<UpdateReport>,
    /// The learned theta (canonical order).
    pub theta: Vec<f64>,
}

/// The study of one learning seed.
#[derive(Debug, Clone)]
pub struct SeedStudy {
    /// The seed.
    pub seed: u64,
    /// The runs: `nmpc`, `rnmpc`, then one learning run per method.
    pub runs: Vec<RunData>,
    /// One per method, in the order of [`StudyOptions::methods`].
    pub learners: Vec<LearnerOutcome>,
}

/// The whole study.
#[derive(Debug, Clone)]
pub struct Study {
    /// One per learning seed, in the order of [`StudyOptions::seeds`].
    pub seeds: Vec<SeedStudy>,
    /// The held-out evaluation (candidates `nmpc`, `rnmpc`, `METHOD@SEED` for every
    /// learned theta, then the yardstick).
    pub evaluation: Option<Evaluation>,
    /// Wall time of the learning phase [s].
    pub learning_time: f64,
    /// Wall time of the evaluation phase [s].
    pub evaluation_time: f64,
    /// Wall time of the whole study [s].
    pub wall_time: f64,
}

/// The steps at which the trajectory figure shows a prediction: in the first lap, half
/// a horizon before the reference passes closest to each obstacle.
pub fn prediction_steps(scenario: &Scenario) -> Vec<usize> {
    let reference = scenario.figure_eight();
    let lap = scenario.reference.lap_steps;
    let mut steps: Vec<usize> = scenario
        .obstacles
        .iter()
        .filter_map(|o| {
            (0..lap)
                .map(|k| {
                    let r = reference.state(k);
                    (k, (r[0] - o.center[0]).hypot(r[1] - o.center[1]))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(k, _)| k.saturating_sub(scenario.horizon / 2))
        })
        .collect();
    steps.sort_unstable();
    steps.dedup();
    steps
}

fn closed_loop_job(
    scenario: &Scenario,
    kind: RunKind,
    steps: usize,
    keep: &[usize],
    bar: &ProgressBar,
) -> Result<RunData, AppError> {
    let clock = Instant::now();
    let scheme = match kind {
        RunKind::Nominal => Scheme::Nominal,
        _ => Scheme::Robust,
    };
    let r = run_scheme_observed(
        scenario,
        scheme,
        &scenario_settings(scenario),
        steps,
        keep,
        &mut |_| bar.inc(1),
    )?;
    bar.finish();
    let solved = r.iterations.iter().map(|&i| i > 0).collect();
    Ok(RunData {
        kind,
        seed: scenario.seeds.base,
        steps: r.run.steps,
        laps: r.run.laps,
        step_times: r.solve_times,
        iterations: r.iterations,
        solved,
        solves: SolveCounts {
            policy: r.statuses.total(),
            policy_failed: r.statuses.failed,
            ..SolveCounts::default()
        },
        predictions: r.predictions,
        wall_time: clock.elapsed().as_secs_f64(),
    })
}

fn learning_job(
    scenario: &Scenario,
    method: LearningMethod,
    options: &StudyOptions,
    bar: &ProgressBar,
) -> Result<(RunData, LearnerOutcome), AppError> {
    let clock = Instant::now();
    // A learning run's steps, with its solve counts (`q`, `q_failed`: the `Q` solves).
    let run_data = |steps: Vec<StepRecord>,
                    laps: Vec<LapSummary>,
                    step_times: Vec<f64>,
                    solved: Vec<bool>,
                    solves: SolveCounts| RunData {
        kind: RunKind::Learning(method),
        seed: scenario.seeds.base,
        iterations: vec![0; steps.len()],
        steps,
        laps,
        step_times,
        solved,
        solves,
        predictions: Vec::new(),
        wall_time: 0.0,
    };
    let (run, updates, theta) = match method {
        LearningMethod::Lstdq => {
            let r = run_learning(scenario, &options.learning, &mut |_| Ok(()), &mut |_| {
                bar.inc(1)
            })?;
            let solves = SolveCounts {
                policy: r.policy_solves,
                policy_failed: r.policy_failed_solves,
                q: r.q_solves,
                q_failed: r.q_failed_solves,
                dropped: r.dropped,
            };
            let run = run_data(r.steps, r.laps, r.step_times, r.policy_ok, solves);
            (run, r.updates, r.theta)
        }
        LearningMethod::Dpg => {
            let r = run_dpg(scenario, &options.dpg, &mut |_| Ok(()), &mut |_| bar.inc(1))?;
            let solves = SolveCounts {
                policy: r.policy_solves,
                policy_failed: r.policy_failed_solves,
                q: 0,
                q_failed: 0,
                dropped: r.dropped,
            };
            let updates = r.updates.iter().map(as_update_report).collect();
            let run = run_data(r.steps, r.laps, r.step_times, r.policy_ok, solves);
            (run, updates, r.theta)
        }
    };
    bar.finish();
    let run = RunData {
        wall_time: clock.elapsed().as_secs_f64(),
        ..run
    };
    Ok((
        run,
        LearnerOutcome {
            method,
            updates,
            theta,
        },
    ))
}

/// Runs the study.
///
/// # Errors
/// [`AppError`] for options or a scenario that do not fit (never for a failed solve:
/// those are handled and counted in each run).
pub fn run_study(options: &StudyOptions) -> Result<Study, AppError> {
    if options.laps == 0 || options.seeds.is_empty() {
        return Err(AppError::Argument {
            argument: "study".into(),
            reason: "needs at least one lap and one seed".into(),
        });
    }
    if let Some(plan) = &options.evaluation
        && let Some(s) = plan.seeds.iter().find(|s| options.seeds.contains(s))
    {
        return Err(AppError::Argument {
            argument: "--first-eval-seed".into(),
            reason: format!(
                "evaluation seed {s} is also a learning seed: held-out seeds must be disjoint"
            ),
        });
    }
    let clock = Instant::now();
    let pool = crate::evaluate::thread_pool(options.jobs)?;
    let steps = options
        .laps
        .checked_mul(options.scenario.reference.lap_steps)
        .ok_or_else(|| AppError::Argument {
            argument: "--laps".into(),
            reason: format!("{} laps overflow the step count", options.laps),
        })?;
    let keep = prediction_steps(&options.scenario);
    let target = if options.progress {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bars = MultiProgress::with_draw_target(target);
    let style = ProgressStyle::with_template(
        "{prefix:>24} [{bar:30}] {pos:>5}/{len} steps, {elapsed} (eta {eta})",
    )
    .map(|s| s.progress_chars("=> "))
    .unwrap_or_else(|_| ProgressStyle::default_bar());
    let new_bar = |seed: u64, name: &str, len: usize| {
        let b = bars.add(ProgressBar::new(len as u64));
        b.set_style(style.clone());
        b.set_prefix(format!("seed {seed} {name}"));
        b
    };
    // Jobs: per seed, the learning runs (the longest, started first), then the robust
    // and the nominal closed loop.
    let mut kinds: Vec<RunKind> = options
        .methods
        .iter()
        .map(|&m| RunKind::Learning(m))
        .collect();
    kinds.extend([RunKind::Robust, RunKind::Nominal]);
    let mut jobs: Vec<(usize, RunKind)> = Vec::new();
    for &kind in &kinds {
        for i in 0..options.seeds.len() {
            jobs.push((i, kind));
        }
    }
    let scenario_of = |i: usize| {
        let mut s = options.scenario.clone();
        s.seeds.base = options.seeds[i];
        s
    };
    let job_bars: Vec<ProgressBar> = jobs
        .iter()
        .map(|&(i, kind)| {
            let len = match kind {
                RunKind::Learning(_) => options.learning.transitions,
                _ => steps,
            };
            new_bar(options.seeds[i], kind.name(), len)
        })
        .collect();
    type JobResult = (RunData, Option<LearnerOutcome>);
    let results: Vec<Result<JobResult, AppError>> = pool.install(|| {
        jobs.par_iter()
            .zip(&job_bars)
            .with_max_len(1)
            .map(|(&(i, kind), bar)| -> Result<JobResult, AppError> {
                let scenario = scenario_of(i);
                match kind {
                    RunKind::Learning(method) => {
                        let (run, learner) = learning_job(&scenario, method, options, bar)?;
                        Ok((run, Some(learner)))
                    }
                    _ => Ok((closed_loop_job(&scenario, kind, steps, &keep, bar)?, None)),
                }
            })
            .collect()
    });
    let mut seeds: Vec<SeedStudy> = options
        .seeds
        .iter()
        .map(|&seed| SeedStudy {
            seed,
            runs: Vec::new(),
            learners: Vec::new(),
        })
        .collect();
    let mut learning_runs: Vec<Vec<RunData>> = vec![Vec::new(); options.seeds.len()];
    for (&(i, _), r) in jobs.iter().zip(results) {
        let (run, learner) = r?;
        match learner {
            Some(l) => {
                learning_runs[i].push(run);
                seeds[i].learners.push(l);
            }
            None => seeds[i].runs.push(run),
        }
    }
    for (s, learning) in seeds.iter_mut().zip(learning_runs) {
        // nmpc, rnmpc, then the learners in the order of the methods.
        s.runs
            .sort_by_key(|r| usize::from(r.kind == RunKind::Robust));
        s.runs.extend(learning);
    }
    let learning_time = clock.elapsed().as_secs_f64();
    let evaluation = match &options.evaluation {
        Some(plan) => {
            let eval_clock = Instant::now();
            let sc = &options.scenario;
            let mut candidates = vec![Candidate::nominal(sc), Candidate::unlearned(sc)];
            for &m in &options.methods {
                for s in &seeds {
                    if let Some(l) = s.learners.iter().find(|l| l.method == m) {
                        candidates
                            .push(Candidate::robust(learned_name(m, s.seed), l.theta.clone()));
                    }
                }
            }
            if plan.sweep {
                candidates.extend(sweep_candidates(sc));
            }
            let mut e = evaluate(
                sc,
                &candidates,
                &EvaluationOptions {
                    seeds: plan.seeds.clone(),
                    laps: plan.laps,
                    jobs: options.jobs,
                    progress: options.progress,
                },
            )?;
            if seeds.len() > 1 {
                for &m in &options.methods {
                    let members: Vec<String> =
                        seeds.iter().map(|s| learned_name(m, s.seed)).collect();
                    e.add_pooled(&pooled_name(m), &members);
                }
            }
            Some((e, eval_clock.elapsed().as_secs_f64()))
        }
        None => None,
    };
    let (evaluation, evaluation_time) = match evaluation {
        Some((e, t)) => (Some(e), t),
        None => (None, 0.0),
    };
    Ok(Study {
        seeds,
        evaluation,
        learning_time,
        evaluation_time,
        wall_time: clock.elapsed().as_secs_f64(),
    })
}

fn write(path: &Path, text: &str) -> Result<(), AppError> {
    std::fs::write(path, text).map_err(|source| AppError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Writes the study's raw data into `dir`:
///
/// * `steps.csv`: `seed,run,step,lap,px,py,psi,v,omega,d1,d2,cost,worst_h,step_time_s,
///   iterations,solved`;
/// * `laps.csv`: `seed,run,lap,cost,violation_steps,max_violation,min_clearance`;
/// * `updates.csv`: `seed`, `method` and the columns of the learner's `learning.csv`;
/// * `predictions.csv`: `seed,run,step,stage,px,py,s_xx,s_xy,s_yy,r2`;
/// * `solver.csv`: one row per run: solves, failures, fallback steps, step-time
///   percentiles [ms], iteration percentiles, wall time [s];
/// * `reference.csv` (one lap of the figure-eight), `obstacles.csv` (`cx,cy,ax,ay`),
///   `theta.csv` (`index,name,initial`);
/// * `theta_learned_<method>_<seed>.ron`;
/// * with an evaluation, `evaluation_seeds.csv` (every candidate on every evaluation
///   seed) and `evaluation.csv` (per candidate, the paired change against `rnmpc` and
///   against `nmpc` with its 95 % interval), [`Evaluation::seeds_csv`],
///   [`Evaluation::summary_csv`].
///
/// # Errors
/// [`AppError::Write`] when a file cannot be written.
pub fn write_data(study: &Study, scenario: &Scenario, dir: &Path) -> Result<(), AppError> {
    std::fs::create_dir_all(dir).map_err(|source| AppError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let lap_steps = scenario.reference.lap_steps;
    let mut steps = String::from(
        "seed,run,step,lap,px,py,psi,v,omega,d1,d2,cost,worst_h,step_time_s,iterations,solved\n",
    );
    let mut laps = String::from("seed,run,lap,cost,violation_steps,max_violation,min_clearance\n");
    let mut predictions = String::from("seed,run,step,stage,px,py,s_xx,s_xy,s_yy,r2\n");
    let mut solver = String::from(
        "seed,run,policy_solves,policy_failed,q_solves,q_failed,dropped,fallback_steps,\
         time_median_ms,time_p90_ms,time_max_ms,iter_median,iter_p90,iter_max,wall_s\n",
    );
    let layout = build_ocp(scenario, Scheme::Robust)?.layout().theta;
    let mut updates = format!("seed,method,{}", learning_csv_header(&layout));
    for s in &study.seeds {
        for r in &s.runs {
            let name = r.kind.name();
            for (i, st) in r.steps.iter().enumerate() {
                let _ = writeln!(
                    steps,
                    "{},{name},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                    s.seed,
                    st.step,
                    st.step / lap_steps,
                    st.state[0],
                    st.state[1],
                    st.state[2],
                    st.input[0],
                    st.input[1],
                    st.disturbance[0],
                    st.disturbance[1],
                    st.cost,
                    st.worst_constraint,
                    r.step_times.get(i).copied().unwrap_or(f64::NAN),
                    r.iterations.get(i).copied().unwrap_or(0),
                    u8::from(r.solved.get(i).copied().unwrap_or(false)),
                );
            }
            for l in &r.laps {
                let _ = writeln!(
                    laps,
                    "{},{name},{},{},{},{},{}",
                    s.seed, l.lap, l.cost, l.violation_steps, l.max_violation, l.min_clearance
                );
            }
            for p in &r.predictions {
                for (k, x) in p.states.iter().enumerate() {
                    let (c, r2) = if k == 0 || p.position_covariance.is_empty() {
                        ([0.0; 3], 0.0)
                    } else {
                        (p.position_covariance[k - 1], p.squared_radius[k - 1])
                    };
                    let _ = writeln!(
                        predictions,
                        "{},{name},{},{k},{},{},{},{},{},{}",
                        s.seed, p.step, x[0], x[1], c[0], c[1], c[2], r2
                    );
                }
            }
            let mut times = r.step_times.clone();
            times.sort_by(f64::total_cmp);
            let mut iters: Vec<f64> = r
                .iterations
                .iter()
                .filter(|&&i| i > 0)
                .map(|&i| i as f64)
                .collect();
            iters.sort_by(f64::total_cmp);
            let c = &r.solves;
            let _ = writeln!(
                solver,
                "{},{name},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                s.seed,
                c.policy,
                c.policy_failed,
                c.q,
                c.q_failed,
                c.dropped,
                r.solved.iter().filter(|&&ok| !ok).count(),
                percentile(&times, 0.5) * 1e3,
                percentile(&times, 0.9) * 1e3,
                percentile(&times, 1.0) * 1e3,
                percentile(&iters, 0.5),
                percentile(&iters, 0.9),
                percentile(&iters, 1.0),
                r.wall_time,
            );
        }
        for l in &s.learners {
            for u in &l.updates {
                let _ = write!(
                    updates,
                    "{},{},{}",
                    s.seed,
                    l.method.name(),
                    learning_csv_row(u.update_index, u)
                );
            }
            write(
                &dir.join(format!("theta_learned_{}_{}.ron", l.method.name(), s.seed)),
                &theta_ron(scenario.horizon, &l.theta)?,
            )?;
        }
    }
    if let Some(e) = &study.evaluation {
        write(&dir.join("evaluation_seeds.csv"), &e.seeds_csv())?;
        write(
            &dir.join("evaluation.csv"),
            &e.summary_csv(&["rnmpc", "nmpc"]),
        )?;
    }
    write(&dir.join("steps.csv"), &steps)?;
    write(&dir.join("laps.csv"), &laps)?;
    write(&dir.join("predictions.csv"), &predictions)?;
    write(&dir.join("solver.csv"), &solver)?;
    write(&dir.join("updates.csv"), &updates)?;
    let reference = scenario.figure_eight();
    let mut r = String::from("k,px,py\n");
    for k in 0..=lap_steps {
        let x = reference.state(k);
        let _ = writeln!(r, "{k},{},{}", x[0], x[1]);
    }
    write(&dir.join("reference.csv"), &r)?;
    let mut o = String::from("cx,cy,ax,ay\n");
    for ob in &scenario.obstacles {
        let _ = writeln!(
            o,
            "{},{},{},{}",
            ob.center[0], ob.center[1], ob.radii[0], ob.radii[1]
        );
    }
    write(&dir.join("obstacles.csv"), &o)?;
    let mut names = String::from("index,name,initial\n");
    let initial = scenario.theta.to_canonical();
    for (i, v) in initial.iter().enumerate() {
        let _ = writeln!(names, "{i},{},{v}", layout.name(i));
    }
    write(&dir.join("theta.csv"), &names)?;
    Ok(())
}

/// Options of `rl-rnmpc study`, as given on the command line.
#[derive(Debug, Clone)]
pub struct StudyCliOptions {
    /// Scenario file.
    pub scenario: Option<std::path::PathBuf>,
    /// Output folder of the raw data.
    pub out: std::path::PathBuf,
    /// Laps (default: the scenario's; 2 with `quick`).
    pub laps: Option<usize>,
    /// Learning transitions (default: laps times the lap's steps).
    pub transitions: Option<usize>,
    /// The first seed (default: the scenario's).
    pub seed: Option<u64>,
    /// Number of seeds: `seed, seed + 1, ...`.
    pub seeds: usize,
    /// Hessian override.
    pub hessian: Option<rl_lstdq::HessianKind>,
    /// Step-size override.
    pub step_size: Option<f64>,
    /// Trust-region override.
    pub max_step_norm: Option<f64>,
    /// The learners (default: both, LSTDQ first).
    pub methods: Option<Vec<LearningMethod>>,
    /// Number of evaluation seeds (default: the scenario's; 2 with `quick`).
    pub eval_seeds: Option<usize>,
    /// The first evaluation seed (default: the scenario's).
    pub first_eval_seed: Option<u64>,
    /// Laps of the evaluation's closed loops (default: the scenario's; 2 with `quick`).
    pub eval_laps: Option<usize>,
    /// No held-out evaluation.
    pub no_evaluation: bool,
    /// No yardstick in the evaluation.
    pub no_sweep: bool,
    /// Worker threads.
    pub jobs: Option<usize>,
    /// The small-but-real version: 2 laps.
    pub quick: bool,
    /// Progress bars.
    pub progress: bool,
}

/// The most learning seeds of a study.
pub const MAX_STUDY_SEEDS: usize = 10_000;

/// `rl-rnmpc study`: runs the study and writes its data; returns a short summary.
///
/// # Errors
/// [`AppError`] for a bad scenario or options, or an unwritable folder.
pub fn study_cli(options: &StudyCliOptions) -> Result<String, AppError> {
    let mut scenario = crate::load_scenario(options.scenario.as_deref())?;
    if let Some(seed) = options.seed {
        scenario.seeds.base = seed;
    }
    let laps = match (options.laps, options.quick) {
        (Some(l), _) => l,
        (None, true) => 2,
        (None, false) => scenario.laps,
    };
    if laps == 0 {
        return Err(AppError::Argument {
            argument: "--laps".into(),
            reason: "must be at least 1".into(),
        });
    }
    if options.seeds == 0 || options.seeds > MAX_STUDY_SEEDS {
        return Err(AppError::Argument {
            argument: "--seeds".into(),
            reason: format!(
                "must be between 1 and {MAX_STUDY_SEEDS}, got {}",
                options.seeds
            ),
        });
    }
    if scenario
        .seeds
        .base
        .checked_add(options.seeds as u64 - 1)
        .is_none()
    {
        return Err(AppError::Argument {
            argument: "--seed".into(),
            reason: format!(
                "{} leaves no room for {} seeds",
                scenario.seeds.base, options.seeds
            ),
        });
    }
    if options.jobs == Some(0) {
        return Err(AppError::Argument {
            argument: "--jobs".into(),
            reason: "must be at least 1".into(),
        });
    }
    let mut learning = LearningConfig::from_scenario(&scenario);
    if let Some(h) = options.hessian {
        learning.hessian = h;
    }
    if let Some(a) = options.step_size {
        learning.step_size = a;
    }
    if let Some(r) = options.max_step_norm {
        learning.max_step_norm = Some(r);
    }
    let lap_steps = laps
        .checked_mul(scenario.reference.lap_steps)
        .ok_or_else(|| AppError::Argument {
            argument: "--laps".into(),
            reason: format!("{laps} laps overflow the step count"),
        })?;
    crate::closed_loop_cli::check_steps("--laps (laps x lap steps)", lap_steps)?;
    learning.transitions = options.transitions.unwrap_or(lap_steps);
    crate::closed_loop_cli::check_steps("--transitions", learning.transitions)?;
    if learning.transitions < scenario.learning.batch_size {
        return Err(AppError::Argument {
            argument: "--transitions".into(),
            reason: format!(
                "{} transitions make no LSTDQ update (a batch is {})",
                learning.transitions, scenario.learning.batch_size
            ),
        });
    }
    let mut dpg = DpgConfig::from_scenario(&scenario);
    dpg.transitions = learning.transitions;
    let methods = options
        .methods
        .clone()
        .unwrap_or_else(|| LearningMethod::ALL.to_vec());
    if methods.is_empty() {
        return Err(AppError::Argument {
            argument: "--methods".into(),
            reason: "name at least one learner".into(),
        });
    }
    if methods.contains(&LearningMethod::Dpg) && dpg.transitions < dpg.settings.batch_size {
        // A short run (e.g. --quick) updates at least once.
        dpg.settings.batch_size = dpg.transitions.max(1);
    }
    let evaluation = if options.no_evaluation {
        None
    } else {
        let (seeds, eval_laps) = crate::evaluate::seeds_and_laps(
            &scenario,
            options.eval_seeds.or(options.quick.then_some(2)),
            options.first_eval_seed,
            options.eval_laps.or(options.quick.then_some(2)),
        )?;
        Some(EvaluationPlan {
            seeds,
            laps: eval_laps,
            sweep: !options.no_sweep,
        })
    };
    let base = scenario.seeds.base;
    let seeds: Vec<u64> = (0..options.seeds as u64).map(|i| base + i).collect();
    let study_options = StudyOptions {
        scenario: scenario.clone(),
        laps,
        learning: learning.clone(),
        dpg,
        methods: methods.clone(),
        seeds,
        evaluation,
        jobs: options.jobs,
        progress: options.progress,
    };
    let study = run_study(&study_options)?;
    write_data(&study, &scenario, &options.out)?;
    let mut meta = String::new();
    let _ = writeln!(meta, "scenario={}", scenario.name);
    let _ = writeln!(meta, "laps={laps}");
    let _ = writeln!(meta, "transitions={}", learning.transitions);
    let _ = writeln!(meta, "batch_size={}", scenario.learning.batch_size);
    let _ = writeln!(
        meta,
        "hessian={}",
        crate::scenario::hessian_name(learning.hessian)
    );
    let _ = writeln!(meta, "step_size={}", learning.step_size);
    let _ = writeln!(
        meta,
        "max_step_norm={}",
        learning
            .max_step_norm
            .map_or_else(|| "none".to_string(), |r| r.to_string())
    );
    let _ = writeln!(
        meta,
        "seeds={}",
        study_options
            .seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(" ")
    );
    let _ = writeln!(
        meta,
        "threads={}",
        options.jobs.unwrap_or_else(rayon::current_num_threads)
    );
    let _ = writeln!(meta, "wall_time_s={}", study.wall_time);
    let _ = writeln!(meta, "learning_time_s={}", study.learning_time);
    let _ = writeln!(meta, "evaluation_time_s={}", study.evaluation_time);
    let _ = writeln!(
        meta,
        "methods={}",
        methods
            .iter()
            .map(|m| m.name())
            .collect::<Vec<_>>()
            .join(" ")
    );
    let _ = writeln!(meta, "default_method={}", scenario.learning.method.name());
    let g = &scenario.learning.dpg;
    let _ = writeln!(
        meta,
        "dpg=batch {}, step size {}, exploration ({}, {}), damping {}, trust region {:?}, lambda {}, ties {:?}",
        study_options.dpg.settings.batch_size,
        g.step_size,
        g.exploration_std[0],
        g.exploration_std[1],
        g.damping,
        g.max_policy_change,
        g.trace_decay,
        g.ties
    );
    let _ = writeln!(
        meta,
        "value_baseline={:?}",
        scenario.learning.value_baseline
    );
    if let Some(e) = &study.evaluation {
        let _ = writeln!(
            meta,
            "eval_seeds={}",
            e.seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(" ")
        );
        let _ = writeln!(meta, "eval_laps={}", e.laps);
    }
    let _ = writeln!(meta, "mean_d1={}", scenario.noise.mean_d1);
    let _ = writeln!(meta, "mean_d2={}", scenario.noise.mean_d2);
    let _ = writeln!(meta, "std_d1={}", scenario.noise.std_d1);
    let _ = writeln!(meta, "std_d2={}", scenario.noise.std_d2);
    let _ = writeln!(meta, "margin={:?}", scenario.robust.margin);
    let _ = writeln!(meta, "linear_solver={:?}", scenario.solver.linear_solver);
    let _ = writeln!(meta, "lap_steps={}", scenario.reference.lap_steps);
    let layout = crate::scenario::ThetaSpec::layout(scenario.horizon);
    let _ = writeln!(
        meta,
        "theta_layout={} {} {}",
        layout.nx, layout.nd, layout.horizon
    );
    let _ = writeln!(meta, "version={}", env!("CARGO_PKG_VERSION"));
    write(&options.out.join("meta.txt"), &meta)?;
    let mut text = format!(
        "study of `{}`: {laps} laps, {} seed(s), {:.1} s; data in {}\n\
         seed run               mean J  violating steps  failed policy solves\n",
        scenario.name,
        study.seeds.len(),
        study.wall_time,
        options.out.display()
    );
    for s in &study.seeds {
        for r in &s.runs {
            if r.laps.is_empty() {
                let _ = writeln!(
                    text,
                    "{:>4} {:<16} {:>8} (no complete lap)",
                    s.seed,
                    r.kind.name(),
                    "–"
                );
                continue;
            }
            let mean = r.laps.iter().map(|l| l.cost).sum::<f64>() / r.laps.len() as f64;
            let viol: usize = r.laps.iter().map(|l| l.violation_steps).sum();
            let _ = writeln!(
                text,
                "{:>4} {:<16} {:>8.3} {:>16} {:>21}",
                s.seed,
                r.kind.name(),
                mean,
                viol,
                r.solves.policy_failed
            );
        }
    }
    if let Some(e) = &study.evaluation {
        text.push_str("\nheld-out evaluation:\n");
        text.push_str(&e.table("rnmpc"));
    }
    Ok(text)
}
