//! The held-out evaluation of controllers: frozen parameters, no exploration, plant
//! seeds that no learning run used, every candidate paired with a reference on the same
//! disturbances.
//!
//! A [`Candidate`] is the nominal NMPC or the robust NMPC at some `theta`. For every
//! evaluation seed `e_i` (the plant's disturbances come from ChaCha stream 0 of `e_i`,
//! whatever the controller does: common random numbers) each candidate runs `laps` laps
//! from the scenario's initial state and gets its mean lap cost
//!
//! ```text
//!   J_i = (1 / laps) sum_{lap} sum_{k in lap} L(s_k, a_k),
//! ```
//!
//! its violating steps (`max_j h_j(s_k) > 0`), failed policy solves and fallback steps.
//! Against a reference (the unlearned robust NMPC) the paired changes
//! `d_i = J_i - J_i^ref` give the mean change per lap with its Student-t interval
//! ([`crate::stats::PairedChange`]).
//!
//! The yardstick ([`sweep_candidates`]) is the robust NMPC with every `sigma_k` set to one
//! value, or with `Lambda` scaled, from the scenario's `evaluation` section: what the
//! simplest hand tuning achieves on the same seeds.
//!
//! All closed loops are independent jobs (rayon); each owns its plant stream and
//! controller, so the results are those of a sequential run, bit for bit.

use std::fmt::Write as _;

use crate::Scenario;
use crate::scenario::ThetaSpec;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use rnmpc_ocp::ocp::Scheme;

use crate::AppError;
use crate::closed_loop::run_scheme;
use crate::closed_loop_cli::percentile;
use crate::mpc::scenario_settings;
use crate::stats::PairedChange;

/// The confidence level of every interval of the evaluation.
pub const CONFIDENCE: f64 = 0.95;

/// A controller to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Its name in tables and files (`rnmpc`, `sigma=1`, `lstdq@20240601`, ...).
    pub name: String,
    /// The scheme.
    pub scheme: Scheme,
    /// Its `theta`, canonical order (ignored by the nominal scheme).
    pub theta: Vec<f64>,
}

impl Candidate {
    /// The nominal NMPC (`nmpc`).
    pub fn nominal(scenario: &Scenario) -> Self {
        Self {
            name: "nmpc".into(),
            scheme: Scheme::Nominal,
            theta: scenario.theta.to_canonical(),
        }
    }

    /// The robust NMPC at the scenario's `theta` (`rnmpc`): the reference.
    pub fn unlearned(scenario: &Scenario) -> Self {
        Self::robust("rnmpc", scenario.theta.to_canonical())
    }

    /// The robust NMPC at `theta` (canonical order).
    pub fn robust(name: impl Into<String>, theta: Vec<f64>) -> Self {
        Self {
            name: name.into(),
            scheme: Scheme::Robust,
            theta,
        }
    }
}

/// The yardstick of the scenario's `evaluation` section: `sigma=V` (every `sigma_k`
/// set to `V`) for each `V` of `sweep_sigma`, then `lambda*F` (`Lambda` times `F`) for
/// each `F` of `sweep_lambda_scale`, all from the scenario's `theta`.
pub fn sweep_candidates(scenario: &Scenario) -> Vec<Candidate> {
    let e = &scenario.evaluation;
    let mut out = Vec::new();
    for &v in &e.sweep_sigma {
        let mut t = scenario.theta.clone();
        t.sigma.iter_mut().for_each(|s| *s = v);
        out.push(Candidate::robust(format!("sigma={v}"), t.to_canonical()));
    }
    for &f in &e.sweep_lambda_scale {
        let mut t = scenario.theta.clone();
        t.lambda.iter_mut().for_each(|l| *l *= f);
        out.push(Candidate::robust(format!("lambda*{f}"), t.to_canonical()));
    }
    out
}

/// One candidate's closed loop on one seed.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedOutcome {
    /// The plant seed.
    pub seed: u64,
    /// `J` of every completed lap.
    pub lap_costs: Vec<f64>,
    /// The mean of `lap_costs`.
    pub mean_cost: f64,
    /// Steps with `max_j h_j(s_k) > 0`.
    pub violating_steps: usize,
    /// The largest `max_j h_j(s_k)` of the run.
    pub max_violation: f64,
    /// Policy solves that failed (retries included).
    pub failed_solves: usize,
    /// Steps whose solves all failed (the plant ran on a fallback input).
    pub fallback_steps: usize,
    /// Median wall time of a step's solves [s].
    pub median_step_time: f64,
}

/// A candidate over all evaluation seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateOutcome {
    /// The candidate.
    pub candidate: Candidate,
    /// One per seed, in the evaluation's seed order.
    pub seeds: Vec<SeedOutcome>,
}

impl CandidateOutcome {
    /// The mean lap cost on each seed.
    pub fn mean_costs(&self) -> Vec<f64> {
        self.seeds.iter().map(|s| s.mean_cost).collect()
    }

    /// The mean over the seeds of the mean lap cost.
    pub fn mean_cost(&self) -> f64 {
        self.seeds.iter().map(|s| s.mean_cost).sum::<f64>() / self.seeds.len().max(1) as f64
    }

    /// Violating steps over all seeds.
    pub fn violating_steps(&self) -> usize {
        self.seeds.iter().map(|s| s.violating_steps).sum()
    }

    /// Failed policy solves over all seeds.
    pub fn failed_solves(&self) -> usize {
        self.seeds.iter().map(|s| s.failed_solves).sum()
    }

    /// Fallback steps over all seeds.
    pub fn fallback_steps(&self) -> usize {
        self.seeds.iter().map(|s| s.fallback_steps).sum()
    }
}

/// The outcome of an evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// The evaluation seeds.
    pub seeds: Vec<u64>,
    /// Laps of every closed loop.
    pub laps: usize,
    /// One per candidate, in the order given.
    pub candidates: Vec<CandidateOutcome>,
}

impl Evaluation {
    /// The outcome of the candidate named `name`.
    pub fn get(&self, name: &str) -> Option<&CandidateOutcome> {
        self.candidates.iter().find(|c| c.candidate.name == name)
    }

    /// The paired change of `candidate` against `reference` (both by name), or `None`
    /// when one is missing.
    pub fn change(&self, candidate: &str, reference: &str) -> Option<PairedChange> {
        let (c, r) = (self.get(candidate)?, self.get(reference)?);
        Some(PairedChange::of(
            &c.mean_costs(),
            &r.mean_costs(),
            CONFIDENCE,
        ))
    }

    /// Adds the pooled candidate `name` of the candidates `members` (e.g. the thetas one
    /// learner learned on several seeds): on each evaluation seed, the mean over the
    /// members of their mean lap cost (counts summed), so that its paired change is the
    /// learner's average effect with an interval over the evaluation seeds. Nothing is
    /// added when a member is missing.
    pub fn add_pooled(&mut self, name: &str, members: &[String]) {
        let found: Vec<&CandidateOutcome> = members.iter().filter_map(|m| self.get(m)).collect();
        if found.is_empty() || found.len() != members.len() {
            return;
        }
        let k = found.len() as f64;
        let seeds = (0..self.seeds.len())
            .map(|i| {
                let of = |f: &dyn Fn(&SeedOutcome) -> f64| {
                    found.iter().map(|c| f(&c.seeds[i])).sum::<f64>() / k
                };
                let sum = |f: &dyn Fn(&SeedOutcome) -> usize| {
                    found.iter().map(|c| f(&c.seeds[i])).sum::<usize>()
                };
                SeedOutcome {
                    seed: self.seeds[i],
                    lap_costs: Vec::new(),
                    mean_cost: of(&|o| o.mean_cost),
                    violating_steps: sum(&|o| o.violating_steps),
                    max_violation: found
                        .iter()
                        .map(|c| c.seeds[i].max_violation)
                        .fold(f64::NEG_INFINITY, f64::max),
                    failed_solves: sum(&|o| o.failed_solves),
                    fallback_steps: sum(&|o| o.fallback_steps),
                    median_step_time: of(&|o| o.median_step_time),
                }
            })
            .collect();
        let first = &found[0].candidate;
        self.candidates.push(CandidateOutcome {
            candidate: Candidate {
                name: name.to_string(),
                scheme: first.scheme,
                theta: Vec::new(),
            },
            seeds,
        });
    }

    /// The best candidate among `names` (by mean paired change against `reference`)
    /// with at most `max_violating_steps` violating steps in all, if any.
    pub fn best_of<'a>(
        &self,
        names: impl IntoIterator<Item = &'a str>,
        reference: &str,
        max_violating_steps: usize,
    ) -> Option<(String, PairedChange)> {
        names
            .into_iter()
            .filter_map(|n| {
                let c = self.get(n)?;
                (c.violating_steps() <= max_violating_steps)
                    .then(|| Some((n.to_string(), self.change(n, reference)?)))
                    .flatten()
            })
            .min_by(|a, b| a.1.mean.total_cmp(&b.1.mean))
    }

    /// `candidate,scheme,seed,mean_cost,laps,violating_steps,max_violation,
    /// failed_solves,fallback_steps,median_step_ms` rows, one per candidate and seed.
    pub fn seeds_csv(&self) -> String {
        let mut s = String::from(
            "candidate,scheme,seed,mean_cost,laps,violating_steps,max_violation,\
             failed_solves,fallback_steps,median_step_ms\n",
        );
        for c in &self.candidates {
            for o in &c.seeds {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{},{}",
                    c.candidate.name,
                    scheme_name(c.candidate.scheme),
                    o.seed,
                    o.mean_cost,
                    o.lap_costs.len(),
                    o.violating_steps,
                    o.max_violation,
                    o.failed_solves,
                    o.fallback_steps,
                    o.median_step_time * 1e3
                );
            }
        }
        s
    }

    /// `candidate,reference,mean_cost,change,change_lower,change_upper,change_percent,
    /// change_std,seeds,violating_steps,failed_solves,fallback_steps` rows: every
    /// candidate against each of `references` (that the evaluation holds).
    pub fn summary_csv(&self, references: &[&str]) -> String {
        let mut s = String::from(
            "candidate,reference,mean_cost,change,change_lower,change_upper,change_percent,\
             change_std,seeds,violating_steps,failed_solves,fallback_steps\n",
        );
        for &reference in references {
            for c in &self.candidates {
                let Some(ch) = self.change(&c.candidate.name, reference) else {
                    continue;
                };
                let _ = writeln!(
                    s,
                    "{},{reference},{},{},{},{},{},{},{},{},{},{}",
                    c.candidate.name,
                    c.mean_cost(),
                    ch.mean,
                    ch.lower(),
                    ch.upper(),
                    ch.percent(),
                    ch.std,
                    ch.n,
                    c.violating_steps(),
                    c.failed_solves(),
                    c.fallback_steps()
                );
            }
        }
        s
    }

    /// A plain-text table against `reference`.
    pub fn table(&self, reference: &str) -> String {
        let mut s = format!(
            "{} seeds ({}), {} laps each; change of the mean J per lap against `{reference}`, \
             paired per seed, {:.0} % Student-t interval\n\
             {:<24} {:>9} {:>10} {:>22} {:>8} {:>9} {:>7}\n",
            self.seeds.len(),
            self.seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", "),
            self.laps,
            CONFIDENCE * 100.0,
            "candidate",
            "mean J",
            "change",
            "interval",
            "change %",
            "violating",
            "failed",
        );
        for c in &self.candidates {
            let name = &c.candidate.name;
            let ch = self.change(name, reference);
            let (mean, interval, pct) = match ch {
                Some(ch) if name != reference => (
                    format!("{:+.4}", ch.mean),
                    format!("[{:+.4}, {:+.4}]", ch.lower(), ch.upper()),
                    format!("{:+.2}", ch.percent()),
                ),
                _ => ("–".into(), "–".into(), "–".into()),
            };
            let _ = writeln!(
                s,
                "{:<24} {:>9.4} {:>10} {:>22} {:>8} {:>9} {:>7}",
                name,
                c.mean_cost(),
                mean,
                interval,
                pct,
                c.violating_steps(),
                c.failed_solves()
            );
        }
        s
    }
}

/// `nmpc` or `rnmpc`.
pub fn scheme_name(scheme: Scheme) -> &'static str {
    match scheme {
        Scheme::Nominal => "nmpc",
        Scheme::Robust => "rnmpc",
    }
}

/// A rayon pool of `jobs` threads (`None`: one per core).
///
/// # Errors
/// [`AppError::Argument`] naming `--jobs` when the pool cannot be built.
pub fn thread_pool(jobs: Option<usize>) -> Result<rayon::ThreadPool, AppError> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(j) = jobs {
        if !(1..=MAX_JOBS).contains(&j) {
            return Err(AppError::Argument {
                argument: "--jobs".into(),
                reason: format!("must be between 1 and {MAX_JOBS}, got {j}"),
            });
        }
        pool = pool.num_threads(j);
    }
    pool.build().map_err(|e| AppError::Argument {
        argument: "--jobs".into(),
        reason: e.to_string(),
    })
}

/// The most worker threads a command may ask for.
pub const MAX_JOBS: usize = 1024;

/// Options of [`evaluate`].
#[derive(Debug, Clone)]
pub struct EvaluationOptions {
    /// The evaluation seeds (disjoint from every learning seed of the candidates).
    pub seeds: Vec<u64>,
    /// Laps of every closed loop.
    pub laps: usize,
    /// Worker threads (`None`: rayon's default, one per core).
    pub jobs: Option<usize>,
    /// A progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
}

/// Runs every candidate on every seed of `options` (each closed loop a rayon job).
///
/// # Errors
/// [`AppError`] for no seed or lap, a candidate whose `theta` does not fit the scenario,
/// or options the MPC rejects (never for a failed solve: those are counted).
pub fn evaluate(
    scenario: &Scenario,
    candidates: &[Candidate],
    options: &EvaluationOptions,
) -> Result<Evaluation, AppError> {
    if options.seeds.is_empty() || options.laps == 0 {
        return Err(AppError::Argument {
            argument: "evaluation".into(),
            reason: "needs at least one seed and one lap".into(),
        });
    }
    let steps = options
        .laps
        .checked_mul(scenario.reference.lap_steps)
        .ok_or_else(|| AppError::Argument {
            argument: "evaluation laps".into(),
            reason: format!("{} laps overflow the step count", options.laps),
        })?;
    let mut scenarios = Vec::with_capacity(candidates.len());
    for c in candidates {
        let mut s = scenario.clone();
        s.theta = ThetaSpec::from_canonical(scenario.horizon, &c.theta)?;
        s.theta
            .validate(scenario.horizon)
            .map_err(|e| AppError::Argument {
                argument: format!("theta of `{}`", c.name),
                reason: e.to_string(),
            })?;
        scenarios.push(s);
    }
    let jobs: Vec<(usize, usize)> = (0..candidates.len())
        .flat_map(|c| (0..options.seeds.len()).map(move |i| (c, i)))
        .collect();
    let bar = if options.progress {
        ProgressBar::with_draw_target(
            Some((jobs.len() * steps) as u64),
            ProgressDrawTarget::stderr(),
        )
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>12} [{bar:30}] {percent:>3} % of {msg} closed loops, {elapsed} (eta {eta})",
        )
        .map(|s| s.progress_chars("=> "))
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_prefix("evaluation");
    bar.set_message(jobs.len().to_string());
    let pool = thread_pool(options.jobs)?;
    let results: Vec<Result<SeedOutcome, AppError>> = pool.install(|| {
        jobs.par_iter()
            .with_max_len(1)
            .map(|&(c, i)| {
                let mut s = scenarios[c].clone();
                s.seeds.base = options.seeds[i];
                let r = run_scheme(&s, candidates[c].scheme, &scenario_settings(&s), steps)?;
                bar.inc(steps as u64);
                let lap_costs: Vec<f64> = r.run.laps.iter().map(|l| l.cost).collect();
                let mut times = r.solve_times.clone();
                times.sort_by(f64::total_cmp);
                Ok(SeedOutcome {
                    seed: options.seeds[i],
                    mean_cost: lap_costs.iter().sum::<f64>() / lap_costs.len().max(1) as f64,
                    lap_costs,
                    violating_steps: r.run.laps.iter().map(|l| l.violation_steps).sum(),
                    max_violation: r
                        .run
                        .steps
                        .iter()
                        .map(|st| st.worst_constraint)
                        .fold(f64::NEG_INFINITY, f64::max),
                    failed_solves: r.statuses.failed,
                    fallback_steps: r.fallbacks.previous_plan + r.fallbacks.reference_input,
                    median_step_time: percentile(&times, 0.5),
                })
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut outcomes: Vec<CandidateOutcome> = candidates
        .iter()
        .map(|c| CandidateOutcome {
            candidate: c.clone(),
            seeds: Vec::with_capacity(options.seeds.len()),
        })
        .collect();
    for (&(c, _), r) in jobs.iter().zip(results) {
        outcomes[c].seeds.push(r?);
    }
    Ok(Evaluation {
        seeds: options.seeds.clone(),
        laps: options.laps,
        candidates: outcomes,
    })
}

/// Options of `rl-rnmpc evaluate`, as given on the command line.
#[derive(Debug, Clone)]
pub struct EvaluateCliOptions {
    /// Scenario file.
    pub scenario: Option<std::path::PathBuf>,
    /// Theta files to evaluate (plain or structured RON), each a candidate named by its
    /// file stem.
    pub thetas: Vec<std::path::PathBuf>,
    /// Number of evaluation seeds (default: the scenario's `evaluation.seeds`).
    pub seeds: Option<usize>,
    /// The first evaluation seed (default: the scenario's `evaluation.first_seed`).
    pub first_seed: Option<u64>,
    /// Laps per closed loop (default: the scenario's `evaluation.laps`, else `laps`).
    pub laps: Option<usize>,
    /// Also run the yardstick ([`sweep_candidates`]).
    pub sweep: bool,
    /// Worker threads.
    pub jobs: Option<usize>,
    /// Write `evaluation_seeds.csv` and `evaluation.csv` into this folder.
    pub out: Option<std::path::PathBuf>,
    /// A progress bar.
    pub progress: bool,
}

/// The evaluation seeds and laps of a scenario with command-line overrides.
///
/// # Errors
/// [`AppError::Argument`] for fewer than two seeds, no lap or a seed range that
/// overflows.
pub fn seeds_and_laps(
    scenario: &Scenario,
    seeds: Option<usize>,
    first_seed: Option<u64>,
    laps: Option<usize>,
) -> Result<(Vec<u64>, usize), AppError> {
    let count = seeds.unwrap_or(scenario.evaluation.seeds);
    if count < 2 {
        return Err(AppError::Argument {
            argument: "--eval-seeds".into(),
            reason: format!("must be at least 2 (an interval needs two pairs), got {count}"),
        });
    }
    let most = crate::scenario::MAX_EVALUATION_SEEDS;
    if count > most {
        return Err(AppError::Argument {
            argument: "--eval-seeds".into(),
            reason: format!("must be at most {most}, got {count}"),
        });
    }
    let first = first_seed.unwrap_or(scenario.evaluation.first_seed);
    if first.checked_add(count as u64 - 1).is_none() {
        return Err(AppError::Argument {
            argument: "--first-eval-seed".into(),
            reason: format!("{first} leaves no room for {count} seeds"),
        });
    }
    let laps = laps.or(scenario.evaluation.laps).unwrap_or(scenario.laps);
    if laps == 0 {
        return Err(AppError::Argument {
            argument: "--laps".into(),
            reason: "must be at least 1".into(),
        });
    }
    let steps = laps
        .checked_mul(scenario.reference.lap_steps)
        .ok_or_else(|| AppError::Argument {
            argument: "--laps".into(),
            reason: format!("{laps} laps overflow the step count"),
        })?;
    crate::closed_loop_cli::check_steps("--laps (laps x lap steps)", steps)?;
    Ok(((0..count as u64).map(|i| first + i).collect(), laps))
}

/// `rl-rnmpc evaluate`: the nominal NMPC, the unlearned robust NMPC, every theta file
/// and (with `sweep`) the yardstick on the evaluation seeds; returns the table.
///
/// # Errors
/// [`AppError`] for a bad scenario, theta file, option or output folder.
pub fn evaluate_cli(options: &EvaluateCliOptions) -> Result<String, AppError> {
    let scenario = crate::load_scenario(options.scenario.as_deref())?;
    let (seeds, laps) = seeds_and_laps(&scenario, options.seeds, options.first_seed, options.laps)?;
    if options.jobs == Some(0) {
        return Err(AppError::Argument {
            argument: "--jobs".into(),
            reason: "must be at least 1".into(),
        });
    }
    let mut candidates = vec![
        Candidate::nominal(&scenario),
        Candidate::unlearned(&scenario),
    ];
    for path in &options.thetas {
        let theta = crate::solve::read_theta(path, scenario.horizon)?;
        let stem = path
            .file_stem()
            .map_or_else(|| "theta".to_string(), |s| s.to_string_lossy().into_owned());
        let mut name = stem.clone();
        let mut i = 2;
        while candidates.iter().any(|c| c.name == name) {
            name = format!("{stem}#{i}");
            i += 1;
        }
        candidates.push(Candidate::robust(name, theta));
    }
    if options.sweep {
        candidates.extend(sweep_candidates(&scenario));
    }
    let evaluation = evaluate(
        &scenario,
        &candidates,
        &EvaluationOptions {
            seeds,
            laps,
            jobs: options.jobs,
            progress: options.progress,
        },
    )?;
    if let Some(dir) = &options.out {
        std::fs::create_dir_all(dir).map_err(|source| AppError::Write {
            path: dir.display().to_string(),
            source,
        })?;
        for (file, text) in [
            ("evaluation_seeds.csv", evaluation.seeds_csv()),
            ("evaluation.csv", evaluation.summary_csv(&["rnmpc", "nmpc"])),
        ] {
            let path = dir.join(file);
            std::fs::write(&path, text).map_err(|source| AppError::Write {
                path: path.display().to_string(),
                source,
            })?;
        }
    }
    Ok(evaluation.table("rnmpc"))
}
