//! `rl-rnmpc`: the command-line front end of the application layer.
//!
//! * `simulate`: the plant in closed loop under the hand-written Kanayama law;
//! * `closed-loop`: an NMPC scheme on the real plant, with lap and solver statistics;
//! * `evaluate`: frozen thetas on held-out plant seeds, paired against the unlearned
//!   robust NMPC, with confidence intervals;
//! * `learn`: second-order LSTDQ on the real plant, checkpointing after every update
//!   (`--resume` continues a checkpoint's run);
//! * `study`: the reproduction study's closed loops, as raw data for `cargo xtask reproduce`;
//! * `solve`: one `V(s)` or `Q(s, a)` of the robust or nominal NMPC with its gradient in
//!   `theta` and optionally a Hessian, as JSON.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::{Parser, Subcommand};
use rl_lstdq::HessianKind;
use rl_rnmpc::AppError;
use rl_rnmpc::closed_loop_cli::{ClosedLoopOptions, closed_loop};
use rl_rnmpc::evaluate::{EvaluateCliOptions, evaluate_cli};
use rl_rnmpc::learn::{LearnOptions, learn};
use rl_rnmpc::scenario::LearningMethod;
use rl_rnmpc::simulate::{SimulateOptions, simulate};
use rl_rnmpc::solve::{SolveOptions, solve};
use rl_rnmpc::study::{StudyCliOptions, study_cli};
use rnmpc_ocp::ocp::{Margin, Scheme};

#[derive(Debug, Parser)]
#[command(name = "rl-rnmpc", version, about = "RL-tuned approximate robust NMPC")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// A choice on the command line: its spelling, its help text and the value it stands for.
type Choice<T> = (&'static str, &'static str, T);

/// `--scheme`.
const SCHEMES: &[Choice<Scheme>] = &[
    ("rnmpc", "The approximate robust NMPC", Scheme::Robust),
    (
        "nominal",
        "The nominal NMPC (no covariance, no margins)",
        Scheme::Nominal,
    ),
];

/// `--margin`.
const MARGINS: &[Choice<Margin>] = &[
    ("paper", "m(sigma) = sqrt(2 sigma)", Margin::Paper),
    ("radius", "m(sigma) = sigma", Margin::Radius),
];

/// `--method` and `--methods`.
const METHODS: &[Choice<LearningMethod>] = &[
    (
        "lstdq",
        "Second-order LSTD Q-learning (the paper's)",
        LearningMethod::Lstdq,
    ),
    (
        "dpg",
        "The deterministic policy gradient with an LSTD critic",
        LearningMethod::Dpg,
    ),
];

/// `--hessian`.
const HESSIANS: &[Choice<HessianKind>] = &[
    (
        "exact",
        "The exact total second derivative",
        HessianKind::Exact,
    ),
    ("paper", "The paper's d2L/dtheta2", HessianKind::Approximate),
];

/// The parser of one of `choices`: their spellings (with their help in `--help`), parsed
/// into the value each stands for.
fn choice<T: Copy + Send + Sync + 'static>(
    choices: &'static [Choice<T>],
) -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(
        choices
            .iter()
            .map(|&(name, help, _)| PossibleValue::new(name).help(help)),
    )
    .try_map(move |text| {
        choices
            .iter()
            .find(|(name, _, _)| *name == text)
            .map(|&(_, _, value)| value)
            .ok_or_else(|| format!("`{text}` is not one of the possible values"))
    })
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the plant in closed loop under the hand-written tracking law.
    #[command(allow_negative_numbers = true)]
    Simulate {
        /// Scenario file (RON; default: the shipped scenario `scenarios/wmr_paper.ron`,
        /// compiled in).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Laps to run (default: the scenario's).
        #[arg(long)]
        laps: Option<usize>,
        /// Seed of the plant's disturbances (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Write the trajectory as CSV to this file.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Run an NMPC scheme in closed loop on the real plant.
    #[command(allow_negative_numbers = true)]
    ClosedLoop {
        /// Scenario file (RON; default: the shipped scenario `scenarios/wmr_paper.ron`,
        /// compiled in).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// The scheme.
        #[arg(long, value_parser = choice(SCHEMES), default_value = "rnmpc")]
        scheme: Scheme,
        /// Steps (default: one lap).
        #[arg(long)]
        steps: Option<usize>,
        /// Seed of the plant's disturbances (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Write the trajectory as CSV to this file.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// The robust NMPC at this theta (plain or structured RON, as `solve --theta`).
        #[arg(long)]
        theta: Option<PathBuf>,
    },
    /// Judge frozen thetas on held-out plant seeds: the nominal NMPC, the unlearned
    /// robust NMPC and each --theta on the same disturbances, the change of the mean J
    /// per lap against the unlearned robust NMPC with a 95 % interval.
    #[command(allow_negative_numbers = true)]
    Evaluate {
        /// Scenario file (RON; default: the shipped scenario `scenarios/wmr_paper.ron`,
        /// compiled in).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// A theta to evaluate (repeatable; plain or structured RON).
        #[arg(long)]
        theta: Vec<PathBuf>,
        /// Number of evaluation seeds (default: the scenario's, 5).
        #[arg(long)]
        eval_seeds: Option<usize>,
        /// The first evaluation seed (default: the scenario's, 1).
        #[arg(long)]
        first_eval_seed: Option<u64>,
        /// Laps per closed loop (default: the scenario's).
        #[arg(long)]
        laps: Option<usize>,
        /// Also run the yardstick: uniform sigma and Lambda scales of the scenario.
        #[arg(long)]
        sweep: bool,
        /// Worker threads (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
        /// Write evaluation.csv and evaluation_seeds.csv into this folder.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Learn theta on the real plant (second-order LSTDQ, or the policy gradient with
    /// --method dpg); writes theta_NNN.ron and learning.csv after every update (and, for
    /// LSTDQ, checkpoint_NNN.ron) and laps.csv into --out.
    #[command(allow_negative_numbers = true)]
    Learn {
        /// Scenario file (RON; default: the shipped scenario `scenarios/wmr_paper.ron`,
        /// compiled in).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// The learner (default: the scenario's `learning.method`).
        #[arg(long, value_parser = choice(METHODS))]
        method: Option<LearningMethod>,
        /// Transitions (default: the scenario's, 8000).
        #[arg(long)]
        transitions: Option<usize>,
        /// Hessian of Q in the update (default: the scenario's).
        #[arg(long, value_parser = choice(HESSIANS))]
        hessian: Option<HessianKind>,
        /// Seed of the plant and the exploration (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Step size alpha (default: the scenario's).
        #[arg(long, value_parser = parse_positive)]
        alpha: Option<f64>,
        /// Trust region: the step's Euclidean norm at most this (default: the scenario's).
        #[arg(long, value_parser = parse_positive)]
        max_step: Option<f64>,
        /// Learn M as a symmetric matrix (M_ab and M_ba one parameter: 72 instead of 75;
        /// outputs stay in the canonical order). With --resume, the checkpoint's choice.
        #[arg(long)]
        symmetric_m: bool,
        /// Start from this theta (e.g. a checkpoint theta_NNN.ron).
        #[arg(long)]
        theta: Option<PathBuf>,
        /// Number of the first update (to continue a checkpoint's numbering).
        #[arg(long, default_value_t = 0)]
        first_update: usize,
        /// Continue the run of this checkpoint (DIR/checkpoint_NNN.ron, with the run's
        /// learning.csv in DIR): the same steps, updates and theta as if it had not
        /// stopped. Settings not given are the checkpoint's; given ones must match it.
        #[arg(long, conflicts_with_all = ["theta", "first_update"])]
        resume: Option<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run the study (nominal NMPC, RNMPC, RL-RNMPC learning on-line and frozen) on
    /// common random numbers and write its raw data (the input of `cargo xtask reproduce`).
    #[command(allow_negative_numbers = true)]
    Study {
        /// Scenario file (RON; default: the shipped scenario `scenarios/wmr_paper.ron`,
        /// compiled in).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Output folder of the data files.
        #[arg(long, default_value = "target/reproduce/data")]
        out: PathBuf,
        /// Laps of every closed loop (default: the scenario's, 2 with --quick).
        #[arg(long)]
        laps: Option<usize>,
        /// Learning transitions (default: the laps' steps).
        #[arg(long)]
        transitions: Option<usize>,
        /// The first seed (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Number of seeds (seed, seed + 1, ...).
        #[arg(long, default_value_t = 1)]
        seeds: usize,
        /// Hessian of Q in the learner (default: the scenario's).
        #[arg(long, value_parser = choice(HESSIANS))]
        hessian: Option<HessianKind>,
        /// Step size alpha of the learner (default: the scenario's).
        #[arg(long, value_parser = parse_positive)]
        alpha: Option<f64>,
        /// Trust region of the learner's step (default: the scenario's).
        #[arg(long, value_parser = parse_positive)]
        max_step: Option<f64>,
        /// The learners (comma-separated; default: lstdq,dpg).
        #[arg(long, value_parser = choice(METHODS), value_delimiter = ',')]
        methods: Option<Vec<LearningMethod>>,
        /// Number of held-out evaluation seeds (default: the scenario's, 5; 2 with
        /// --quick).
        #[arg(long)]
        eval_seeds: Option<usize>,
        /// The first evaluation seed (default: the scenario's, 1).
        #[arg(long)]
        first_eval_seed: Option<u64>,
        /// Laps of every evaluation closed loop (default: the scenario's; 2 with --quick).
        #[arg(long)]
        eval_laps: Option<usize>,
        /// Skip the held-out evaluation.
        #[arg(long)]
        no_evaluation: bool,
        /// Skip the yardstick (uniform sigma, Lambda scales) in the evaluation.
        #[arg(long)]
        no_sweep: bool,
        /// Worker threads (default: one per core).
        #[arg(long)]
        jobs: Option<usize>,
        /// The small version: 2 laps.
        #[arg(long)]
        quick: bool,
    },
    /// Solve V(s) (or Q(s, a) with --action) once and print value, input and gradient.
    #[command(allow_negative_numbers = true)]
    Solve {
        /// Scenario file (RON; default: the shipped scenario `scenarios/wmr_paper.ron`,
        /// compiled in).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// State PX,PY,PSI.
        #[arg(long, value_parser = parse_triple, allow_hyphen_values = true)]
        state: [f64; 3],
        /// Reference index of the first stage.
        #[arg(long)]
        k0: usize,
        /// theta as RON: a sequence of the canonical entries, or the structured form.
        #[arg(long)]
        theta: Option<PathBuf>,
        /// The action V,OMEGA of Q(s, a).
        #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
        action: Option<[f64; 2]>,
        /// The scheme.
        #[arg(long, value_parser = choice(SCHEMES), default_value = "rnmpc")]
        scheme: Scheme,
        /// Margin function (default: the scenario's).
        #[arg(long, value_parser = choice(MARGINS))]
        margin: Option<Margin>,
        /// Also report this Hessian of the value in theta.
        #[arg(long, value_parser = choice(HESSIANS))]
        hessian: Option<HessianKind>,
        /// Print JSON (the only output format).
        #[arg(long)]
        json: bool,
    },
}

fn parse_numbers<const N: usize>(text: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!(
            "expected {N} comma-separated numbers, got {}",
            parts.len()
        ));
    }
    let mut out = [0.0f64; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse()
            .map_err(|e| format!("`{p}` is not a number: {e}"))?;
        if !o.is_finite() {
            return Err(format!("`{p}` is not finite"));
        }
    }
    Ok(out)
}

fn parse_positive(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|e| format!("`{text}` is not a number: {e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a positive finite number"))
    }
}

fn parse_triple(text: &str) -> Result<[f64; 3], String> {
    parse_numbers::<3>(text)
}

fn parse_pair(text: &str) -> Result<[f64; 2], String> {
    parse_numbers::<2>(text)
}

/// Exit code of a `solve` whose NLP did not converge (the JSON is still printed).
const EXIT_NOT_CONVERGED: u8 = 3;

fn run(command: Command) -> Result<(String, bool), AppError> {
    match command {
        Command::Simulate {
            scenario,
            laps,
            seed,
            csv,
        } => simulate(&SimulateOptions {
            scenario,
            laps,
            seed,
            csv,
        })
        .map(|text| (text, true)),
        Command::ClosedLoop {
            scenario,
            scheme,
            steps,
            seed,
            csv,
            theta,
        } => closed_loop(&ClosedLoopOptions {
            scenario,
            scheme,
            steps,
            seed,
            csv,
            theta,
        })
        .map(|text| (text, true)),
        Command::Evaluate {
            scenario,
            theta,
            eval_seeds,
            first_eval_seed,
            laps,
            sweep,
            jobs,
            out,
        } => evaluate_cli(&EvaluateCliOptions {
            scenario,
            thetas: theta,
            seeds: eval_seeds,
            first_seed: first_eval_seed,
            laps,
            sweep,
            jobs,
            out,
            progress: true,
        })
        .map(|text| (text, true)),
        Command::Learn {
            scenario,
            method,
            transitions,
            hessian,
            seed,
            alpha,
            max_step,
            symmetric_m,
            theta,
            first_update,
            resume,
            out,
        } => {
            let summary = learn(&LearnOptions {
                scenario,
                method,
                transitions,
                hessian,
                seed,
                step_size: alpha,
                max_step_norm: max_step,
                symmetric_m,
                theta,
                first_update,
                resume,
                out: out.clone(),
                progress: true,
            })?;
            let mut text = format!(
                "{} updates, {} transitions dropped, {} policy failures; outputs in {}\nlap costs:",
                summary.updates.len(),
                summary.dropped,
                summary.policy_failures,
                out.display()
            );
            for c in &summary.lap_costs {
                text.push_str(&format!(" {c:.3}"));
            }
            text.push('\n');
            Ok((text, true))
        }
        Command::Study {
            scenario,
            out,
            laps,
            transitions,
            seed,
            seeds,
            hessian,
            alpha,
            max_step,
            methods,
            eval_seeds,
            first_eval_seed,
            eval_laps,
            no_evaluation,
            no_sweep,
            jobs,
            quick,
        } => study_cli(&StudyCliOptions {
            scenario,
            out,
            laps,
            transitions,
            seed,
            seeds,
            hessian,
            step_size: alpha,
            max_step_norm: max_step,
            methods,
            eval_seeds,
            first_eval_seed,
            eval_laps,
            no_evaluation,
            no_sweep,
            jobs,
            quick,
            progress: true,
        })
        .map(|text| (text, true)),
        Command::Solve {
            scenario,
            state,
            k0,
            theta,
            action,
            scheme,
            margin,
            hessian,
            json: _,
        } => {
            let report = solve(&SolveOptions {
                scenario,
                state,
                k0,
                theta,
                action,
                scheme,
                margin,
                hessian,
            })?;
            let mut text = serde_json::to_string(&report).map_err(|e| AppError::Argument {
                argument: "--json".into(),
                reason: e.to_string(),
            })?;
            text.push('\n');
            Ok((
                text,
                report.status == "Solved" || report.status == "SolvedToAcceptableLevel",
            ))
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli.command) {
        Ok((out, converged)) => {
            // A closed pipe (`| head`) is the reader's choice, not an error to panic on.
            let mut stdout = std::io::stdout().lock();
            match stdout
                .write_all(out.as_bytes())
                .and_then(|()| stdout.flush())
            {
                Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
                    eprintln!("error: writing the output: {e}");
                    return ExitCode::FAILURE;
                }
                _ => {}
            }
            if converged {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_NOT_CONVERGED)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
