//! `cargo xtask`: project automation.
//!
//! `cargo xtask reproduce [--quick] [--only NAME,...] [--out DIR] [--seed S] [--seeds K]
//! [--scenario FILE] [--hessian exact|paper] [--jobs N] [--laps N] [--methods M,..]
//! [--eval-seeds K] [--first-eval-seed S] [--eval-laps N] [--no-sweep]` runs the study of
//! the spec's sections 6 and 8 (the learners on the learning seeds, then every learned
//! theta frozen on held-out seeds against the unlearned robust NMPC and the yardstick)
//! and leaves under `DIR` (default `target/reproduce/`, relative paths are taken from the
//! workspace root):
//!
//! * `data/`: the raw results of `rl-rnmpc study` (steps, laps, updates, predictions,
//!   solver statistics, the learned theta) and `manifest.txt`;
//! * per figure `NAME` of [`figures::FIGURES`]: `NAME.csv` (the plotted numbers),
//!   `NAME.svg`, `NAME.png`;
//! * `report.md`: setup, tables, learned theta, wall times, pictures and the comparison
//!   with the paper's claims.
//!
//! The numerical work runs in the release build of the `rl-rnmpc` binary (built first);
//! this crate only checks the system's prerequisites, drives that binary, and draws.
//! `--only` redraws the named figures from the saved data when the data are up to date
//! (same scenario file, options and source revision), and re-runs the study otherwise.

mod data;
mod figures;
mod report;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

use clap::{Parser, Subcommand};

use crate::data::StudyData;
use crate::figures::FIGURES;

#[derive(Debug, Parser)]
#[command(name = "xtask")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Debug, Clone, clap::Args)]
struct ReproduceArgs {
    /// The small-but-real version: 2 laps (6 learning updates).
    #[arg(long)]
    quick: bool,
    /// Only these figures (comma-separated), from the saved data when up to date.
    #[arg(long, value_delimiter = ',')]
    only: Option<Vec<String>>,
    /// Output folder.
    #[arg(long, default_value = "target/reproduce")]
    out: PathBuf,
    /// The first seed (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Learn on this many seeds (seed, seed + 1, ...): every learned theta is evaluated,
    /// and the figures show the mean and range.
    #[arg(long, default_value_t = 3)]
    seeds: usize,
    /// Scenario file.
    #[arg(long, default_value = "scenarios/wmr_paper.ron")]
    scenario: PathBuf,
    /// Hessian of Q in the learner, `exact` or `paper` (default: the scenario's); passed
    /// to the study, which checks it.
    #[arg(long)]
    hessian: Option<String>,
    /// Step size alpha of the learner (default: the scenario's).
    #[arg(long)]
    alpha: Option<f64>,
    /// Trust region of the learner's step (default: the scenario's).
    #[arg(long)]
    max_step: Option<f64>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Laps of every closed loop (default: the scenario's; 2 with --quick).
    #[arg(long)]
    laps: Option<usize>,
    /// The learners (comma-separated lstdq,dpg; default: both).
    #[arg(long)]
    methods: Option<String>,
    /// Number of held-out evaluation seeds (default: the scenario's; 2 with --quick).
    #[arg(long)]
    eval_seeds: Option<usize>,
    /// The first held-out evaluation seed (default: the scenario's).
    #[arg(long)]
    first_eval_seed: Option<u64>,
    /// Laps of every evaluation closed loop (default: the scenario's; 2 with --quick).
    #[arg(long)]
    eval_laps: Option<usize>,
    /// Skip the yardstick of the evaluation.
    #[arg(long)]
    no_sweep: bool,
}

#[derive(Debug, Subcommand)]
enum Task {
    /// Reproduce the paper's figures and the study's report.
    Reproduce(ReproduceArgs),
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// The Debian packages clarabel's SDP cone links against.
const SYSTEM_PACKAGES: [&str; 2] = ["libopenblas-dev", "libgfortran-12-dev"];

/// Checks (and on Debian as root, installs) the system libraries the build needs.
fn check_prerequisites() -> Result<(), String> {
    let dpkg = Command::new("dpkg").arg("--version").output();
    if dpkg.is_err() {
        eprintln!(
            "[xtask] not a Debian system: make sure OpenBLAS and the gfortran runtime \
             (Debian: {}) are installed",
            SYSTEM_PACKAGES.join(" ")
        );
        return Ok(());
    }
    let missing: Vec<&str> = SYSTEM_PACKAGES
        .iter()
        .copied()
        .filter(|p| {
            !Command::new("dpkg")
                .args(["-s", p])
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    let command = format!("sudo apt-get install -y {}", missing.join(" "));
    let is_root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if !is_root {
        return Err(format!(
            "missing system libraries {}: run `{command}` and try again",
            missing.join(", ")
        ));
    }
    eprintln!("[xtask] installing {} (apt-get)", missing.join(" "));
    // apt's log is kept and shown only when it fails; a success is one line.
    let mut log = Vec::new();
    let mut step = |cmd: &mut Command| -> bool {
        match cmd.env("DEBIAN_FRONTEND", "noninteractive").output() {
            Ok(o) => {
                log.extend_from_slice(&o.stdout);
                log.extend_from_slice(&o.stderr);
                o.status.success()
            }
            Err(e) => {
                log.extend_from_slice(format!("cannot run apt-get: {e}\n").as_bytes());
                false
            }
        }
    };
    let clock = Instant::now();
    let ok = step(Command::new("apt-get").args(["update", "-qq"]))
        && step(
            Command::new("apt-get")
                .args(["install", "-y", "-qq"])
                .args(&missing),
        );
    if ok {
        eprintln!(
            "[xtask] installed {} in {:.0} s ({} lines of apt output not shown)",
            missing.join(" "),
            clock.elapsed().as_secs_f64(),
            log.split(|&b| b == b'\n').filter(|l| !l.is_empty()).count()
        );
        Ok(())
    } else {
        eprintln!("{}", String::from_utf8_lossy(&log));
        Err(format!(
            "installing failed (apt's output above): run `{command}` yourself"
        ))
    }
}

/// FNV-1a, 64 bits: a stable fingerprint of a file (not a security hash).
fn fnv1a(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn git(root: &Path, args: &[&str]) -> Option<String> {
    Command::new("git")
        .current_dir(root)
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
}

/// The revision of the code that computes the numbers: the last commit that touched
/// the crates, the application layer, the scenario or the dependency versions (drawing,
/// docs and tests do not make the data stale), with `-dirty+<hash of the diff>` when
/// such files have local changes.
fn revision(root: &Path) -> String {
    let numeric = ["crates", "src", "scenarios", "Cargo.toml", "Cargo.lock"];
    let mut args = vec!["log", "-1", "--format=%h", "--abbrev=12", "--"];
    args.extend(numeric);
    let head = git(root, &args)
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    let mut args = vec!["diff", "HEAD", "--"];
    args.extend(numeric);
    match git(root, &args) {
        Some(diff) if !diff.is_empty() => format!("{head}-dirty+{}", fnv1a(diff.as_bytes())),
        _ => head,
    }
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let mem = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(String::new(), |kb| format!(", {:.0} GiB", kb / 1048576.0));
    format!(
        "{cpu}, {cores} cores{mem}, {} {}",
        std::env::consts::OS,
        std::env::consts::ARCH
    )
}

fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .map(|p| if p.is_absolute() { p } else { root.join(p) })
        .unwrap_or_else(|| root.join("target"))
}

fn reproduce(args: &ReproduceArgs) -> Result<(), String> {
    let total = Instant::now();
    let root = workspace_root();
    let out = root.join(&args.out);
    let data_dir = out.join("data");
    let scenario = root.join(&args.scenario);
    let only: Vec<String> = match &args.only {
        Some(names) => {
            for n in names {
                if !FIGURES.contains(&n.as_str()) {
                    return Err(format!(
                        "unknown figure `{n}` in --only (known: {})",
                        FIGURES.join(", ")
                    ));
                }
            }
            names.clone()
        }
        None => FIGURES.iter().map(|s| s.to_string()).collect(),
    };
    if args.seeds == 0 || args.jobs == Some(0) || args.laps == Some(0) {
        return Err("--seeds, --jobs and --laps must be at least 1".into());
    }
    let scenario_bytes = std::fs::read(&scenario)
        .map_err(|e| format!("cannot read the scenario {}: {e}", scenario.display()))?;
    let scenario_hash = fnv1a(&scenario_bytes);
    let rev = revision(&root);
    let manifest = format!(
        "scenario_hash={scenario_hash}\nquick={}\nlaps={:?}\nseed={:?}\nseeds={}\n\
         hessian={:?}\nalpha={:?}\nmax_step={:?}\nmethods={:?}\neval_seeds={:?}\n\
         first_eval_seed={:?}\neval_laps={:?}\nno_sweep={}\nrevision={rev}\n",
        args.quick,
        args.laps,
        args.seed,
        args.seeds,
        args.hessian,
        args.alpha,
        args.max_step,
        args.methods,
        args.eval_seeds,
        args.first_eval_seed,
        args.eval_laps,
        args.no_sweep
    );
    let manifest_path = data_dir.join("manifest.txt");
    let up_to_date = args.only.is_some()
        && std::fs::read_to_string(&manifest_path).is_ok_and(|m| m == manifest)
        && StudyData::read(&data_dir).is_ok();
    let mut timings: Vec<(String, f64)> = Vec::new();
    if up_to_date {
        eprintln!(
            "[xtask] the data in {} are up to date: redrawing {}",
            data_dir.display(),
            only.join(", ")
        );
    } else {
        eprintln!("[xtask] stage 1/4: system libraries");
        check_prerequisites()?;
        let clock = Instant::now();
        eprintln!(
            "[xtask] stage 2/4: building rl-rnmpc (release; a few minutes from a clean \
             target/, cargo's progress below)"
        );
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(&cargo)
            .current_dir(&root)
            .args(["build", "--release", "--package", "rl-rnmpc"])
            .status()
            .map_err(|e| format!("cannot run cargo: {e}"))?;
        if !status.success() {
            return Err("building rl-rnmpc failed".into());
        }
        timings.push(("build (release)".into(), clock.elapsed().as_secs_f64()));
        let clock = Instant::now();
        let _ = std::fs::remove_file(&manifest_path);
        let bin = target_dir(&root).join("release").join("rl-rnmpc");
        let mut cmd = Command::new(&bin);
        cmd.current_dir(&root)
            .arg("study")
            .arg("--scenario")
            .arg(&scenario)
            .arg("--out")
            .arg(&data_dir)
            .arg("--seeds")
            .arg(args.seeds.to_string());
        if args.quick {
            cmd.arg("--quick");
        }
        if let Some(s) = args.seed {
            cmd.arg("--seed").arg(s.to_string());
        }
        if let Some(l) = args.laps {
            cmd.arg("--laps").arg(l.to_string());
        }
        if let Some(j) = args.jobs {
            cmd.arg("--jobs").arg(j.to_string());
        }
        if let Some(a) = args.alpha {
            cmd.arg("--alpha").arg(a.to_string());
        }
        if let Some(r) = args.max_step {
            cmd.arg("--max-step").arg(r.to_string());
        }
        if let Some(m) = &args.methods {
            cmd.arg("--methods").arg(m);
        }
        if let Some(k) = args.eval_seeds {
            cmd.arg("--eval-seeds").arg(k.to_string());
        }
        if let Some(s) = args.first_eval_seed {
            cmd.arg("--first-eval-seed").arg(s.to_string());
        }
        if let Some(l) = args.eval_laps {
            cmd.arg("--eval-laps").arg(l.to_string());
        }
        if args.no_sweep {
            cmd.arg("--no-sweep");
        }
        if let Some(h) = &args.hessian {
            cmd.arg("--hessian").arg(h);
        }
        eprintln!(
            "[xtask] stage 3/4: the study (closed loops, learning, held-out evaluation) -> {}",
            data_dir.display()
        );
        let status = cmd
            .status()
            .map_err(|e| format!("cannot run {}: {e}", bin.display()))?;
        if !status.success() {
            return Err("the study failed (see above)".into());
        }
        std::fs::write(&manifest_path, &manifest)
            .map_err(|e| format!("cannot write {}: {e}", manifest_path.display()))?;
        timings.push((
            "study (closed loops and learning)".into(),
            clock.elapsed().as_secs_f64(),
        ));
        let saved: String = timings.iter().map(|(k, v)| format!("{k}={v}\n")).collect();
        std::fs::write(data_dir.join("timings.txt"), saved)
            .map_err(|e| format!("cannot write the timings: {e}"))?;
    }
    if up_to_date && let Ok(saved) = std::fs::read_to_string(data_dir.join("timings.txt")) {
        // The stages that produced the reused data.
        for line in saved.lines() {
            if let Some((k, v)) = line.split_once('=')
                && let Ok(t) = v.parse::<f64>()
            {
                timings.push((format!("{k}, when the data were made"), t));
            }
        }
    }
    let d = StudyData::read(&data_dir)?;
    eprintln!("[xtask] stage 4/4: figures and report -> {}", out.display());
    figures::register_font()?;
    let only: Vec<String> = only
        .into_iter()
        .filter(|n| n != "evaluation" || d.evaluation.is_some() || args.only.is_some())
        .collect();
    for name in &only {
        let clock = Instant::now();
        figures::build(name, &d)?.write(&out)?;
        timings.push((format!("figure `{name}`"), clock.elapsed().as_secs_f64()));
    }
    let drawn: Vec<String> = FIGURES
        .iter()
        .filter(|f| out.join(format!("{f}.png")).exists())
        .map(|f| f.to_string())
        .collect();
    timings.push(("total".into(), total.elapsed().as_secs_f64()));
    let setup = report::Setup {
        scenario: args.scenario.display().to_string(),
        scenario_hash,
        revision: rev,
        machine: machine(),
        quick: args.quick,
        timings,
        figures: drawn,
    };
    let text = report::write(&d, &setup)?;
    let report_path = out.join("report.md");
    std::fs::write(&report_path, text)
        .map_err(|e| format!("cannot write {}: {e}", report_path.display()))?;
    // Every expected file must be there.
    let mut missing = Vec::new();
    for name in &only {
        for ext in ["csv", "svg", "png"] {
            let p = out.join(format!("{name}.{ext}"));
            if std::fs::metadata(&p).map_or(true, |m| m.len() == 0) {
                missing.push(p.display().to_string());
            }
        }
    }
    if !missing.is_empty() {
        return Err(format!("files missing or empty: {}", missing.join(", ")));
    }
    eprintln!(
        "[xtask] wrote {} figures ({} files) and {} in {:.1} s",
        only.len(),
        3 * only.len(),
        report_path.display(),
        total.elapsed().as_secs_f64()
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.task {
        Task::Reproduce(args) => reproduce(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}
