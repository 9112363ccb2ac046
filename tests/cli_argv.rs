//! No argument vector crashes `rl-rnmpc`. Seeded random argument vectors for every
//! subcommand (`simulate`, `closed-loop`, `evaluate`, `learn`, `study`, `solve`), and a
//! few without one, built from the real option names and from values of every kind: valid
//! ones (small sizes in most vectors, so that a valid run ends quickly), negative (`-1`,
//! `-0.5`), huge (`18446744073709551615`, `1e308`), `nan`, `inf`, empty strings, missing
//! and damaged files, directories where files belong and files where folders belong.
//! Each runs for at most 3 s (a run still going then is killed and counts as not
//! crashed); checked for each: the exit code is 0, 1, 2 (clap's usage error) or 3 (`solve`
//! not converged), never 101 (a panic) and never a signal such as SIGABRT or SIGSEGV; the
//! standard error never says "panicked"; a failed run says `error` on standard error.
//!
//! The runs' working folder is a temporary copy of the repository's `scenarios/` (the
//! relative paths of the vocabulary resolve as in the repository root), so that an empty
//! or relative `--out`/`--csv` and `study`'s default `--out target/reproduce/data` never
//! write into the work tree.

use std::fmt::Write as _;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_rnmpc::Scenario;

/// How long one run may take before it is killed (not a failure).
const LIMIT: Duration = Duration::from_secs(3);

/// The kind of an option's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// A count that sets a run's length (laps, steps, seeds).
    Size,
    /// `--eval-seeds` (at least 2).
    EvalSeeds,
    /// `--jobs`.
    Jobs,
    /// Transitions of a learning run.
    Transitions,
    /// Any other count (`--first-update`, `--k0`).
    Count,
    Seed,
    Float,
    Scenario,
    Theta,
    Checkpoint,
    /// A file to write.
    OutFile,
    /// A folder to write into.
    OutDir,
    Scheme,
    Method,
    Methods,
    Hessian,
    Margin,
    State,
    Action,
    Flag,
}

/// An option of a subcommand: its name, kind, and how often a vector has it (required
/// options nearly always; the sizes that keep a valid run short always, in most vectors;
/// the options that make `evaluate` and `study` long, rarely).
struct Opt(&'static str, Kind, f64);

fn subcommands() -> Vec<(&'static str, Vec<Opt>)> {
    use Kind::*;
    vec![
        (
            "simulate",
            vec![
                Opt("--scenario", Scenario, 0.35),
                Opt("--laps", Size, 0.92),
                Opt("--seed", Seed, 0.35),
                Opt("--csv", OutFile, 0.35),
            ],
        ),
        (
            "closed-loop",
            vec![
                Opt("--scenario", Scenario, 0.35),
                Opt("--scheme", Scheme, 0.35),
                Opt("--steps", Size, 0.92),
                Opt("--seed", Seed, 0.35),
                Opt("--csv", OutFile, 0.35),
                Opt("--theta", Theta, 0.35),
            ],
        ),
        (
            "evaluate",
            vec![
                Opt("--scenario", Scenario, 0.35),
                Opt("--theta", Theta, 0.35),
                Opt("--theta", Theta, 0.1),
                Opt("--eval-seeds", EvalSeeds, 0.92),
                Opt("--first-eval-seed", Seed, 0.35),
                Opt("--laps", Size, 0.92),
                Opt("--sweep", Flag, 0.1),
                Opt("--jobs", Jobs, 0.35),
                Opt("--out", OutDir, 0.35),
            ],
        ),
        (
            "learn",
            vec![
                Opt("--scenario", Scenario, 0.35),
                Opt("--method", Method, 0.35),
                Opt("--transitions", Transitions, 0.92),
                Opt("--hessian", Hessian, 0.35),
                Opt("--seed", Seed, 0.35),
                Opt("--alpha", Float, 0.35),
                Opt("--max-step", Float, 0.35),
                Opt("--symmetric-m", Flag, 0.35),
                Opt("--theta", Theta, 0.35),
                Opt("--first-update", Count, 0.35),
                Opt("--resume", Checkpoint, 0.35),
                Opt("--out", OutDir, 0.92),
            ],
        ),
        (
            "study",
            vec![
                Opt("--scenario", Scenario, 0.35),
                Opt("--out", OutDir, 0.92),
                Opt("--laps", Size, 0.92),
                Opt("--transitions", Transitions, 0.92),
                Opt("--seed", Seed, 0.35),
                Opt("--seeds", Size, 0.35),
                Opt("--hessian", Hessian, 0.35),
                Opt("--alpha", Float, 0.35),
                Opt("--max-step", Float, 0.35),
                Opt("--methods", Methods, 0.35),
                Opt("--eval-seeds", EvalSeeds, 0.92),
                Opt("--first-eval-seed", Seed, 0.35),
                Opt("--eval-laps", Size, 0.92),
                Opt("--no-evaluation", Flag, 0.7),
                Opt("--no-sweep", Flag, 0.35),
                Opt("--jobs", Jobs, 0.35),
                Opt("--quick", Flag, 0.35),
            ],
        ),
        (
            "solve",
            vec![
                Opt("--scenario", Scenario, 0.35),
                Opt("--state", State, 0.92),
                Opt("--k0", Count, 0.92),
                Opt("--theta", Theta, 0.35),
                Opt("--action", Action, 0.35),
                Opt("--scheme", Scheme, 0.35),
                Opt("--margin", Margin, 0.35),
                Opt("--hessian", Hessian, 0.35),
                Opt("--json", Flag, 0.35),
            ],
        ),
    ]
}

/// Values that are wrong for most options.
const WILD: &[&str] = &[
    "-1",
    "-0.5",
    "0",
    "18446744073709551615",
    "18446744073709551616",
    "1e308",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "",
    " ",
    "abc",
    "+3",
    "0x10",
    "1_000",
    "--",
    "\u{e9}",
];

/// The temporary working folder of the runs and the files the vocabulary names.
struct Sandbox {
    root: PathBuf,
}

impl Sandbox {
    fn new() -> Self {
        let root = std::env::temp_dir().join(format!("rl-rnmpc-cli-argv-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(root.join("scenarios")).expect("the sandbox");
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        for f in ["wmr_paper.ron", "wmr_mismatch.ron"] {
            std::fs::copy(
                repo.join("scenarios").join(f),
                root.join("scenarios").join(f),
            )
            .expect("copy a scenario");
        }
        // Batches of 20: a learning run of 20 transitions makes an update.
        let mut small = Scenario::paper().expect("the shipped scenario");
        small.learning.batch_size = 20;
        std::fs::write(root.join("small.ron"), small.to_ron_string()).expect("small.ron");
        let theta = small.theta.to_canonical();
        std::fs::write(
            root.join("theta.ron"),
            rl_rnmpc::learn::theta_ron(small.horizon, &theta).expect("theta as RON"),
        )
        .expect("theta.ron");
        std::fs::write(
            root.join("theta_plain.ron"),
            ron::to_string(&theta).expect("plain theta"),
        )
        .expect("theta_plain.ron");
        std::fs::write(root.join("theta_short.ron"), "[1.0, 2.0, 3.0]").expect("short theta");
        std::fs::write(root.join("bad.ron"), "(m: [1.0, 2.0").expect("bad.ron");
        std::fs::write(root.join("empty.ron"), "").expect("empty.ron");
        std::fs::write(root.join("binary.ron"), [0xff, 0xfe, 0x00, 0x9f, 0x28]).expect("binary");
        std::fs::write(root.join("file.txt"), "a file where a folder belongs\n").expect("file");
        // A learning run to resume from, and a damaged copy of its checkpoint.
        let run = root.join("run");
        let (code, stderr, _) = run_cli(
            &root,
            &[
                "learn",
                "--scenario",
                "small.ron",
                "--transitions",
                "40",
                "--out",
                "run",
            ]
            .map(String::from),
            Duration::from_secs(60),
        );
        assert_eq!(code, Some(0), "the run to resume: {stderr}");
        let checkpoint = std::fs::read_to_string(run.join("checkpoint_000.ron")).expect("ckpt");
        std::fs::write(
            root.join("truncated_checkpoint.ron"),
            &checkpoint[..checkpoint.len() / 2],
        )
        .expect("truncated checkpoint");
        Self { root }
    }

    /// A value of `kind`: a good one (valid files, small sizes) or, with `good` false,
    /// one that is wrong for it or for any option.
    fn value(&self, rng: &mut ChaCha8Rng, kind: Kind, case: usize, good: bool) -> String {
        let pick = |rng: &mut ChaCha8Rng, v: &[&str]| v[rng.random_range(0..v.len())].to_string();
        if !good && kind != Kind::Flag && rng.random_bool(0.5) {
            return pick(rng, WILD);
        }
        let out = |name: &str| format!("out/{case}/{name}");
        let abs = |p: &str| self.root.join(p).display().to_string();
        let (good_values, bad_values): (Vec<String>, Vec<String>) = match kind {
            Kind::Size => (
                vec!["1".into()],
                ["0", "2", "1000000", "4294967296", "18446744073709551615"]
                    .map(String::from)
                    .to_vec(),
            ),
            Kind::EvalSeeds => (
                vec!["2".into()],
                ["0", "1", "3", "4294967296", "18446744073709551615"]
                    .map(String::from)
                    .to_vec(),
            ),
            Kind::Transitions => (
                ["20", "40", "100", "100"].map(String::from).to_vec(),
                ["0", "1", "19", "99", "50000001"]
                    .map(String::from)
                    .to_vec(),
            ),
            Kind::Count => (
                ["0", "1", "2", "5", "319", "320", "1000000"]
                    .map(String::from)
                    .to_vec(),
                ["4294967296", "100000000000", "18446744073709551615"]
                    .map(String::from)
                    .to_vec(),
            ),
            Kind::Jobs => (
                ["1", "2"].map(String::from).to_vec(),
                ["0", "1000", "4294967296"].map(String::from).to_vec(),
            ),
            Kind::Seed => (
                ["0", "1", "7", "20240601", "18446744073709551615"]
                    .map(String::from)
                    .to_vec(),
                ["18446744073709551614", "-7"].map(String::from).to_vec(),
            ),
            Kind::Float => (
                ["0.1", "1e-3", "0.05", "1"].map(String::from).to_vec(),
                ["0", "-0.0", "1e-320", "1e300", "5e-324"]
                    .map(String::from)
                    .to_vec(),
            ),
            Kind::Scenario => (
                vec![
                    "scenarios/wmr_paper.ron".into(),
                    "scenarios/wmr_mismatch.ron".into(),
                    "small.ron".into(),
                    "small.ron".into(),
                    abs("scenarios/wmr_mismatch.ron"),
                ],
                [
                    "missing.ron",
                    "bad.ron",
                    "empty.ron",
                    "binary.ron",
                    "theta.ron",
                    "scenarios",
                ]
                .map(String::from)
                .to_vec(),
            ),
            Kind::Theta => (
                vec![
                    "theta.ron".into(),
                    "theta_plain.ron".into(),
                    abs("theta.ron"),
                    "run/theta_000.ron".into(),
                ],
                [
                    "theta_short.ron",
                    "run/checkpoint_000.ron",
                    "small.ron",
                    "missing.ron",
                    "bad.ron",
                    "binary.ron",
                    "scenarios",
                ]
                .map(String::from)
                .to_vec(),
            ),
            Kind::Checkpoint => (
                ["run/checkpoint_000.ron", "run/checkpoint_001.ron"]
                    .map(String::from)
                    .to_vec(),
                [
                    "truncated_checkpoint.ron",
                    "theta.ron",
                    "missing.ron",
                    "scenarios",
                ]
                .map(String::from)
                .to_vec(),
            ),
            Kind::OutFile => (
                vec![out("trajectory.csv"), abs(&out("trajectory.csv"))],
                vec![
                    abs(&out("deep/er/x.csv")),
                    "file.txt/x.csv".into(),
                    "scenarios".into(),
                ],
            ),
            Kind::OutDir => (
                vec![out("dir"), abs(&out("dir")), out("a/b/c")],
                ["file.txt", "file.txt/sub", "."].map(String::from).to_vec(),
            ),
            Kind::Scheme => (
                ["rnmpc", "nominal"].map(String::from).to_vec(),
                ["robust", "RNMPC"].map(String::from).to_vec(),
            ),
            Kind::Method => (
                ["lstdq", "dpg"].map(String::from).to_vec(),
                ["LSTDQ", "sgd"].map(String::from).to_vec(),
            ),
            Kind::Methods => (
                ["lstdq", "lstdq", "dpg", "lstdq,dpg", "lstdq,lstdq"]
                    .map(String::from)
                    .to_vec(),
                [",", "lstdq,", "x", "lstdq,,dpg"]
                    .map(String::from)
                    .to_vec(),
            ),
            Kind::Hessian => (
                ["exact", "paper"].map(String::from).to_vec(),
                ["none", "Exact"].map(String::from).to_vec(),
            ),
            Kind::Margin => (
                ["paper", "radius"].map(String::from).to_vec(),
                ["sqrt"].map(String::from).to_vec(),
            ),
            Kind::State => (
                [
                    "-1,2,0",
                    "0,0,0",
                    "3.26,2.0,1.57",
                    " -1 , 2 , 0 ",
                    "1e300,2,0",
                    "-0,-0,-0",
                ]
                .map(String::from)
                .to_vec(),
                [
                    "1e308,0,0",
                    "nan,0,0",
                    "inf,0,0",
                    "1,2",
                    "1,2,3,4",
                    "a,b,c",
                    ",,",
                    "1e400,0,0",
                ]
                .map(String::from)
                .to_vec(),
            ),
            Kind::Action => (
                ["0.3,0.5", "0,0", "-1,0", "2,2", "1e308,1e308"]
                    .map(String::from)
                    .to_vec(),
                ["nan,0", "1", ",", "inf,0"].map(String::from).to_vec(),
            ),
            Kind::Flag => (vec![String::new()], vec![String::new()]),
        };
        let v = if good { &good_values } else { &bad_values };
        v[rng.random_range(0..v.len())].clone()
    }

    /// A random argument vector, and whether it should end quickly if valid.
    fn vector(&self, rng: &mut ChaCha8Rng, case: usize) -> Vec<String> {
        std::fs::create_dir_all(self.root.join(format!("out/{case}"))).expect("out/CASE");
        let subs = subcommands();
        let roll = rng.random_range(0..100);
        if roll < 4 {
            let odd: &[&[&str]] = &[
                &[],
                &["--help"],
                &["--version"],
                &["help", "learn"],
                &["bogus"],
                &["learn", "--help"],
                &["solve"],
                &["--scenario", "small.ron"],
            ];
            return odd[rng.random_range(0..odd.len())]
                .iter()
                .map(|s| s.to_string())
                .collect();
        }
        // Most vectors keep a valid run short; a few leave a size at its default or wild.
        let sane = rng.random_bool(0.95);
        // `evaluate` and `study` at half the weight: their valid runs are the long ones.
        let weighted = [0, 0, 1, 2, 2, 3, 4, 5, 5];
        let (name, opts) = &subs[weighted[rng.random_range(0..weighted.len())]];
        let mut args: Vec<Vec<String>> = Vec::new();
        for Opt(opt, kind, p) in opts {
            let keeps_short = matches!(kind, Kind::Size | Kind::EvalSeeds | Kind::Transitions);
            let include = if keeps_short && sane {
                true
            } else {
                rng.random_bool(*p)
            };
            if !include {
                continue;
            }
            // A wrong size is refused at once (or is a finding): only the good ones are
            // kept small.
            let valid = if keeps_short && sane {
                rng.random_bool(0.92)
            } else {
                rng.random_bool(0.85)
            };
            let v = self.value(rng, *kind, case, valid);
            if *kind == Kind::Flag {
                args.push(vec![opt.to_string()]);
            } else if rng.random_bool(0.3) {
                args.push(vec![format!("{opt}={v}")]);
            } else {
                args.push(vec![opt.to_string(), v]);
            }
        }
        // Shuffle the options.
        for i in (1..args.len()).rev() {
            args.swap(i, rng.random_range(0..=i));
        }
        let mut v = vec![name.to_string()];
        v.extend(args.into_iter().flatten());
        match rng.random_range(0..40) {
            // An option without its value at the end.
            0 => v.push(opts[rng.random_range(0..opts.len())].0.to_string()),
            // An unknown option, or a stray positional argument.
            1 => v.push("--bogus".into()),
            2 => v.push("stray".into()),
            // An option twice.
            3 => {
                let Opt(opt, kind, _) = &opts[rng.random_range(0..opts.len())];
                v.push(opt.to_string());
                if *kind != Kind::Flag {
                    v.push(self.value(rng, *kind, case, true));
                }
            }
            _ => {}
        }
        v
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// Runs the binary in `dir` with `args`, killed after `limit`: its exit code (`None` for
/// a signal), its standard error, and whether it was killed for the limit.
fn run_cli(dir: &Path, args: &[String], limit: Duration) -> (Option<i32>, String, bool) {
    use std::os::unix::process::ExitStatusExt as _;
    let mut child = Command::new(env!("CARGO_BIN_EXE_rl-rnmpc"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rl-rnmpc");
    // Standard error on a thread, so that a chatty child never blocks on a full pipe.
    let mut pipe = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = pipe.read_to_end(&mut s);
        String::from_utf8_lossy(&s).into_owned()
    });
    let start = Instant::now();
    let (status, timed_out) = loop {
        if let Some(status) = child.try_wait().expect("poll rl-rnmpc") {
            break (status, false);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            break (child.wait().expect("reap rl-rnmpc"), true);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut stderr = reader.join().expect("the stderr reader");
    if let Some(signal) = status.signal().filter(|_| !timed_out) {
        let _ = write!(stderr, "\n(killed by signal {signal})");
    }
    (status.code(), stderr, timed_out)
}

/// Vectors at the edges of the counts and seeds, each worth a run of its own: the
/// largest `u64`/`usize`, and counts whose allocation cannot succeed.
fn edge_vectors() -> Vec<Vec<String>> {
    let max = "18446744073709551615";
    let short = ["--laps", "1", "--transitions", "100", "--no-evaluation"];
    let mut v: Vec<Vec<&str>> = vec![
        vec!["study", "--seeds", max, "--out", "out/edge/1"],
        vec!["study", "--seeds", "4294967296", "--out", "out/edge/2"],
        vec![
            "study",
            "--seed",
            max,
            "--seeds",
            "2",
            "--out",
            "out/edge/3",
        ],
        vec!["study", "--eval-seeds", max, "--out", "out/edge/4"],
        vec!["study", "--jobs", max, "--out", "out/edge/5"],
        vec!["evaluate", "--eval-seeds", max, "--laps", "1"],
        vec!["evaluate", "--eval-seeds", "4294967296", "--laps", "1"],
        vec![
            "evaluate",
            "--first-eval-seed",
            max,
            "--eval-seeds",
            "2",
            "--laps",
            "1",
        ],
        vec![
            "learn",
            "--first-update",
            max,
            "--transitions",
            "200",
            "--out",
            "out/edge/6",
        ],
        vec![
            "learn",
            "--first-update",
            max,
            "--transitions",
            "100",
            "--out",
            "out/edge/7",
        ],
        vec![
            "learn",
            "--seed",
            max,
            "--transitions",
            "100",
            "--out",
            "out/edge/8",
        ],
        vec![
            "learn",
            "--max-step",
            "5e-324",
            "--transitions",
            "100",
            "--out",
            "out/edge/9",
        ],
        vec![
            "learn",
            "--alpha",
            "1e308",
            "--transitions",
            "100",
            "--out",
            "out/edge/10",
        ],
        vec!["solve", "--state", "-1,2,0", "--k0", max],
        vec![
            "solve",
            "--state",
            "1e300,2,0",
            "--k0",
            "0",
            "--hessian",
            "exact",
        ],
        vec![
            "solve",
            "--state",
            "-1,2,0",
            "--k0",
            "0",
            "--action",
            "1e308,1e308",
        ],
        vec!["closed-loop", "--steps", max],
        vec!["closed-loop", "--steps", "1", "--seed", max],
        vec!["simulate", "--laps", max],
        vec!["simulate", "--laps", "1", "--seed", max],
    ];
    for e in v.iter_mut().filter(|e| e[0] == "study") {
        e.extend(short);
    }
    v.into_iter()
        .map(|e| e.into_iter().map(String::from).collect())
        .collect()
}

/// `args` as a shell would take them.
fn shell(args: &[String]) -> String {
    let quote = |a: &String| {
        if !a.is_empty()
            && a.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+".contains(c))
        {
            a.clone()
        } else {
            format!("'{}'", a.replace('\'', r"'\''"))
        }
    };
    let mut s = String::from("rl-rnmpc");
    for a in args {
        s.push(' ');
        s.push_str(&quote(a));
    }
    s
}

/// What is wrong with a run, if anything.
fn problem(code: Option<i32>, stderr: &str, timed_out: bool) -> Option<String> {
    let panic_line = || {
        stderr
            .lines()
            .skip_while(|l| !l.contains("panicked"))
            .take(2)
            .collect::<Vec<_>>()
            .join(" ")
    };
    if stderr.contains("panicked") {
        return Some(format!("panicked (exit {code:?}): {}", panic_line()));
    }
    if timed_out {
        return None;
    }
    match code {
        Some(0 | 3) => None,
        Some(1 | 2) if stderr.contains("error") => None,
        // clap's usage, e.g. without a subcommand.
        Some(2) if stderr.contains("Usage:") => None,
        Some(c @ (1 | 2)) => Some(format!("exit {c} without an error message: {stderr:?}")),
        Some(101) => Some(format!("exit 101 (a panic): {}", stderr.trim())),
        Some(c) => Some(format!("exit {c}: {}", stderr.trim())),
        None => Some(format!("killed by a signal: {}", stderr.trim())),
    }
}

#[test]
fn no_argument_vector_crashes_the_binary() {
    let sandbox = Sandbox::new();
    let mut rng = ChaCha8Rng::seed_from_u64(0xa46f_2025);
    let mut vectors: Vec<Vec<String>> = (0..170).map(|i| sandbox.vector(&mut rng, i)).collect();
    vectors.extend(edge_vectors());
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::new());
    let start = Instant::now();
    // Two runs at a time (the machine has two cores).
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(args) = vectors.get(i) else { break };
                    let t = Instant::now();
                    let (code, stderr, timed_out) = run_cli(&sandbox.root, args, LIMIT);
                    results.lock().expect("results").push((
                        i,
                        code,
                        stderr,
                        timed_out,
                        t.elapsed(),
                    ));
                }
            });
        }
    });
    let mut results = results.into_inner().expect("results");
    results.sort_by_key(|r| r.0);
    let mut codes = std::collections::BTreeMap::new();
    let mut failures: Vec<(String, String)> = Vec::new();
    for (i, code, stderr, timed_out, _) in &results {
        let key = if *timed_out {
            "timed out".to_string()
        } else {
            format!("{code:?}")
        };
        *codes.entry(key).or_insert(0) += 1;
        if let Some(p) = problem(*code, stderr, *timed_out) {
            failures.push((shell(&vectors[*i]), p));
        }
    }
    let slowest = results
        .iter()
        .max_by_key(|r| r.4)
        .map(|r| format!("{:?} for {}", r.4, shell(&vectors[r.0])))
        .unwrap_or_default();
    eprintln!(
        "{} vectors in {:?}; exit codes {codes:?}; slowest {slowest}",
        vectors.len(),
        start.elapsed()
    );
    // Enough of the vectors get past the parser and run to the end.
    let succeeded = codes.get("Some(0)").copied().unwrap_or(0);
    assert!(succeeded >= 20, "{succeeded} valid runs: {codes:?}");
    let mut text = String::new();
    for (argv, p) in &failures {
        let _ = writeln!(text, "- {argv}\n  {p}");
    }
    assert!(
        failures.is_empty(),
        "{} of {} vectors failed:\n{text}",
        failures.len(),
        vectors.len()
    );
}
