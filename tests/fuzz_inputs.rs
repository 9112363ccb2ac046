//! Damaged input files are errors, never panics. Seeded random mutations (bit flips,
//! random bytes, deleted, duplicated and truncated spans, numbers replaced by extreme
//! values such as `1e308`, `-1`, `NaN`, `0`, inserted tokens, deleted and duplicated
//! lines, a UTF-8 BOM, CRLF line endings) of the shipped scenarios, of a theta file (the
//! learner's structured form and the plain sequence) and of a learning checkpoint, and
//! random bytes, go through the readers a user's file goes through:
//! `Scenario::from_ron_str` (which validates), `solve::read_theta`, and
//! `LearningCheckpoint::from_ron` followed by `check_compatible`. Checked:
//!
//! * no reader panics (the input that made one is written to a file named in the
//!   assertion message, with the mutations that made it);
//! * every rejection's message points at the problem: a `line:column` inside the text,
//!   or a field name in backticks (`reference.lap_steps`, `theta.sigma`, ...);
//! * an accepted scenario equals itself (no NaN got through `validate`) and reads back
//!   from its own RON; a few accepted mutants build the robust NMPC and solve once, and
//!   a few accepted checkpoints resume their run, without a panic or a hang;
//! * a scenario, theta or checkpoint file saved with a UTF-8 BOM and/or CRLF line
//!   endings (as some Windows editors save it) reads as the original.

use std::fmt::Write as _;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::mpsc;
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_rnmpc::Scenario;
use rl_rnmpc::checkpoint::LearningCheckpoint;
use rl_rnmpc::learn::{LearningConfig, run_learning_resumable, theta_ron};
use rl_rnmpc::mpc::{MpcController, closed_loop_settings};
use rl_rnmpc::solve::read_theta;
use rnmpc_ocp::ocp::Scheme;

/// Values a damaged or hand-edited file may hold where a number was.
const EXTREMES: &[&str] = &[
    "1e308",
    "-1e308",
    "-1",
    "NaN",
    "0",
    "-0.0",
    "inf",
    "-inf",
    "18446744073709551615",
    "18446744073709551616",
    "-9223372036854775809",
    "4294967296",
    "1e-320",
    "1e999",
    "0.5",
    "-0.5",
    "1",
];

/// Fragments of RON (and of what editors put into files) inserted at random places.
const TOKENS: &[&str] = &[
    "(", ")", "[", "]", ",", ":", "\"", "Some(", "None", "//", "/*", "*/", "r#\"", "'", "#", "-",
    ".", "e", "\u{feff}", "\r", "\0", "\u{e9}", "true", "()", "[]", "x: 1,", "1e308", "NaN",
];

/// A mutated text and how it was made.
struct Mutant {
    bytes: Vec<u8>,
    what: Vec<String>,
}

/// The spans `(start, end)` of the numbers in `b` (a leading `-` included; digits inside
/// identifiers such as `std_d1` excluded), and whether each is the value of a field
/// (`name: 12`) rather than an element of a sequence.
fn numbers(b: &[u8]) -> Vec<(usize, usize, bool)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            && (i == 0
                || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_' || b[i - 1] == b'.'));
        if !starts {
            i += 1;
            continue;
        }
        let start = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
        let mut j = i;
        while j < b.len()
            && (b[j].is_ascii_digit()
                || b[j] == b'.'
                || b[j] == b'e'
                || b[j] == b'E'
                || ((b[j] == b'-' || b[j] == b'+') && matches!(b[j - 1], b'e' | b'E')))
        {
            j += 1;
        }
        let before = b[..start].trim_ascii_end();
        out.push((start, j, before.ends_with(b":")));
        i = j;
    }
    out
}

/// The spans of the lines of `b` (newline included).
fn lines(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < b.len() {
        out.push((start, b.len()));
    }
    out
}

/// ` (in `policy.solved`)`: the dotted path of the field open at byte `offset` of a RON
/// text, or nothing outside every field.
fn field_path(text: &[u8], offset: usize) -> String {
    let path = open_fields(text, offset);
    if path.is_empty() {
        String::new()
    } else {
        format!(" (in `{path}`)")
    }
}

fn open_fields(text: &[u8], offset: usize) -> String {
    let mut stack: Vec<Option<String>> = vec![None];
    let (mut start, mut ident) = (None, None);
    for (i, &c) in text[..offset.min(text.len())].iter().enumerate() {
        if c.is_ascii_alphanumeric() || c == b'_' {
            start.get_or_insert(i);
            continue;
        }
        if let Some(b) = start.take() {
            ident = Some(String::from_utf8_lossy(&text[b..i]).into_owned());
        }
        match c {
            b':' => {
                if let (Some(name), Some(top)) = (ident.take(), stack.last_mut()) {
                    *top = Some(name);
                }
            }
            b'(' | b'[' => {
                stack.push(None);
                ident = None;
            }
            b')' | b']' => {
                if stack.len() > 1 {
                    stack.pop();
                }
                ident = None;
            }
            c if c.is_ascii_whitespace() => {}
            _ => ident = None,
        }
    }
    stack.into_iter().flatten().collect::<Vec<_>>().join(".")
}

fn show(b: &[u8]) -> String {
    let s = String::from_utf8_lossy(b);
    let s: String = s.chars().take(40).collect();
    format!("{s:?}")
}

/// One to three random mutations of `text`.
fn mutate(rng: &mut ChaCha8Rng, text: &[u8]) -> Mutant {
    let mut b = text.to_vec();
    let mut what = Vec::new();
    let rounds = match rng.random_range(0..10) {
        0..=5 => 1,
        6..=8 => 2,
        _ => 3,
    };
    for _ in 0..rounds {
        let len = b.len();
        let op = rng.random_range(0..15);
        if len == 0 && op != 8 {
            b = TOKENS[rng.random_range(0..TOKENS.len())]
                .as_bytes()
                .to_vec();
            what.push(format!("replaced the empty text by {}", show(&b)));
            continue;
        }
        match op {
            // Numbers by extreme values: the most frequent change, half of them the
            // value of a field (few against the many sequence elements).
            0..=4 => {
                let all = numbers(&b);
                let fields: Vec<_> = all.iter().filter(|n| n.2).copied().collect();
                let pool = if op <= 1 && !fields.is_empty() {
                    &fields
                } else {
                    &all
                };
                if pool.is_empty() {
                    continue;
                }
                let (s, e, _) = pool[rng.random_range(0..pool.len())];
                let v = EXTREMES[rng.random_range(0..EXTREMES.len())];
                what.push(format!(
                    "replaced the number {} at byte {s}{} by `{v}`",
                    show(&b[s..e]),
                    field_path(&b, s)
                ));
                b.splice(s..e, v.bytes());
            }
            5 => {
                let p = rng.random_range(0..len);
                let bit = rng.random_range(0..8);
                b[p] ^= 1 << bit;
                what.push(format!("flipped bit {bit} of byte {p}"));
            }
            6 => {
                let p = rng.random_range(0..len);
                let v: u8 = rng.random();
                what.push(format!("set byte {p} from {:#04x} to {v:#04x}", b[p]));
                b[p] = v;
            }
            7 => {
                let s = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - s).min(64));
                what.push(format!(
                    "deleted bytes {s}..{} ({})",
                    s + n,
                    show(&b[s..s + n])
                ));
                b.drain(s..s + n);
            }
            8 => {
                let cut = if len == 0 {
                    0
                } else {
                    rng.random_range(0..len)
                };
                what.push(format!("truncated at byte {cut} of {len}"));
                b.truncate(cut);
            }
            9 => {
                let s = rng.random_range(0..len);
                let n = rng.random_range(1..=(len - s).min(64));
                let copy = b[s..s + n].to_vec();
                what.push(format!("duplicated bytes {s}..{} ({})", s + n, show(&copy)));
                b.splice(s + n..s + n, copy);
            }
            10 => {
                let p = rng.random_range(0..=len);
                let t = TOKENS[rng.random_range(0..TOKENS.len())];
                what.push(format!("inserted {t:?} at byte {p}"));
                b.splice(p..p, t.bytes());
            }
            11 => {
                let ls = lines(&b);
                let (s, e) = ls[rng.random_range(0..ls.len())];
                what.push(format!("deleted the line at byte {s} ({})", show(&b[s..e])));
                b.drain(s..e);
            }
            12 => {
                let ls = lines(&b);
                let (s, e) = ls[rng.random_range(0..ls.len())];
                let copy = b[s..e].to_vec();
                what.push(format!("duplicated the line at byte {s} ({})", show(&copy)));
                b.splice(e..e, copy);
            }
            13 => {
                what.push("inserted a UTF-8 BOM at the start".into());
                b.splice(0..0, "\u{feff}".bytes());
            }
            _ => {
                what.push("converted the line endings to CRLF".into());
                let mut crlf = Vec::with_capacity(b.len() + b.len() / 20);
                for &c in &b {
                    if c == b'\n' {
                        crlf.push(b'\r');
                    }
                    crlf.push(c);
                }
                b = crlf;
            }
        }
    }
    Mutant { bytes: b, what }
}

/// Random bytes: raw, or drawn from the characters RON is made of.
fn random_text(rng: &mut ChaCha8Rng) -> Mutant {
    let n = rng.random_range(0..200);
    const RON: &[u8] = b"()[]{}:,.\"'#-+_ \n\r\teE0123456789abcdefxyzSomeNoneNaNinf/*";
    let raw = rng.random_bool(0.5);
    let bytes: Vec<u8> = (0..n)
        .map(|_| {
            if raw {
                rng.random()
            } else {
                RON[rng.random_range(0..RON.len())]
            }
        })
        .collect();
    Mutant {
        bytes,
        what: vec![format!(
            "{n} random {} bytes",
            if raw { "raw" } else { "RON-alphabet" }
        )],
    }
}

/// The message of a panic's payload.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(a non-string panic payload)".into()
    }
}

/// Whether `message` has a `line:column` with the line inside `text` (1-based).
fn has_position(message: &str, text: &str) -> bool {
    let lines = text.split('\n').count();
    let b = message.as_bytes();
    (0..b.len()).filter(|&i| b[i] == b':').any(|i| {
        let before = b[..i]
            .iter()
            .rev()
            .take_while(|c| c.is_ascii_digit())
            .count();
        let after = b[i + 1..].iter().take_while(|c| c.is_ascii_digit()).count();
        if before == 0 || after == 0 {
            return false;
        }
        let line: usize = message[i - before..i].parse().unwrap_or(0);
        let col: usize = message[i + 1..i + 1 + after].parse().unwrap_or(0);
        (1..=lines).contains(&line) && col >= 1
    })
}

/// Whether `message` names a field in backticks: `reference.lap_steps`, `theta.dbar[3]`.
fn has_field(message: &str) -> bool {
    message.split('`').skip(1).step_by(2).any(|quoted| {
        quoted.starts_with(|c: char| c.is_ascii_alphabetic())
            && quoted
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "_.[]".contains(c))
    })
}

/// Whether a rejection's `message` points into `text`; `path` (the file's name, which
/// the message may quote) does not count as a field.
fn points_at_the_problem(message: &str, text: &str, path: &str) -> bool {
    let m = message.replace(&format!("`{path}`"), "");
    has_position(&m, text) || has_field(&m)
}

/// A problem found: what, and the input (written to a file for a long one).
struct Finding {
    kind: &'static str,
    case: usize,
    what: Vec<String>,
    problem: String,
    file: PathBuf,
}

fn findings_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-rnmpc-fuzz-inputs-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("a folder for the failing inputs");
    d
}

fn finding(kind: &'static str, case: usize, m: &Mutant, problem: impl Into<String>) -> Finding {
    let file = findings_dir().join(format!("{kind}_{case}.ron"));
    std::fs::write(&file, &m.bytes).expect("write the failing input");
    Finding {
        kind,
        case,
        what: m.what.clone(),
        problem: problem.into(),
        file,
    }
}

/// The kind of a problem: its message with the temporary paths and the numbers left out.
fn problem_kind(problem: &str) -> String {
    let mut out = String::new();
    let mut quoted_path = false;
    for (i, part) in problem.split('`').enumerate() {
        if i % 2 == 1 && part.starts_with('/') {
            quoted_path = true;
            out.push_str("`PATH`");
            continue;
        }
        if i > 0 && !quoted_path {
            out.push('`');
        }
        quoted_path = false;
        let mut digits = false;
        for c in part.chars() {
            if c.is_ascii_digit() {
                if !digits {
                    out.push('N');
                }
                digits = true;
            } else {
                digits = false;
                out.push(c);
            }
        }
    }
    out
}

/// Fails listing every kind of finding (how many, and the first input of each), or does
/// nothing.
fn assert_none(findings: &[Finding], cases: usize) {
    if findings.is_empty() {
        return;
    }
    let mut kinds: Vec<(String, Vec<&Finding>)> = Vec::new();
    for f in findings {
        let k = problem_kind(&f.problem);
        match kinds.iter_mut().find(|(kind, _)| *kind == k) {
            Some((_, v)) => v.push(f),
            None => kinds.push((k, vec![f])),
        }
    }
    let mut text = format!(
        "{} of {cases} inputs failed, {} kinds of failure:\n",
        findings.len(),
        kinds.len()
    );
    for (_, v) in kinds.iter().take(20) {
        let f = v[0];
        let _ = writeln!(
            text,
            "- {} inputs like {} case {}: {}",
            v.len(),
            f.kind,
            f.case,
            f.problem
        );
        for f in v.iter().take(8) {
            let _ = writeln!(text, "  input {} ({})", f.file.display(), f.what.join("; "));
        }
    }
    if kinds.len() > 20 {
        let _ = writeln!(text, "... and {} more kinds", kinds.len() - 20);
    }
    panic!("{text}");
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn read(path: &str) -> String {
    std::fs::read_to_string(repo(path)).unwrap_or_else(|e| panic!("read {path}: {e}"))
}

/// The shipped scenario with batches of 20 (as tests/resume.rs), a learning run of 40
/// transitions on it, its checkpoint after update 0 (step 20) and the theta learned
/// then.
struct Fixtures {
    scenario: Scenario,
    config: LearningConfig,
    checkpoint: LearningCheckpoint,
    checkpoint_ron: String,
    theta: Vec<f64>,
}

fn fixtures() -> &'static Fixtures {
    static F: OnceLock<Fixtures> = OnceLock::new();
    F.get_or_init(|| {
        let mut scenario = Scenario::paper().expect("the shipped scenario");
        scenario.learning.batch_size = 20;
        let mut config = LearningConfig::from_scenario(&scenario);
        config.transitions = 40;
        let mut checkpoints = Vec::new();
        run_learning_resumable(
            &scenario,
            &config,
            None,
            &mut |_, c| {
                checkpoints.push(c.clone());
                Ok(())
            },
            &mut |_| {},
        )
        .expect("the short learning run");
        let checkpoint = checkpoints.into_iter().next().expect("a checkpoint");
        let checkpoint_ron = checkpoint.to_ron().expect("the checkpoint as RON");
        let theta = checkpoint.learner.theta.clone();
        Fixtures {
            scenario,
            config,
            checkpoint,
            checkpoint_ron,
            theta,
        }
    })
}

fn lossy(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn mutated_scenarios_are_errors_naming_a_field_or_a_position() {
    let originals = [
        ("wmr_paper", read("scenarios/wmr_paper.ron")),
        ("wmr_mismatch", read("scenarios/wmr_mismatch.ron")),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(0x5ce9_a410);
    let (mut findings, mut cases, mut accepted) = (Vec::new(), 0, 0);
    for (name, original) in &originals {
        Scenario::from_ron_str(original, name).expect("the shipped scenario loads");
        for case in 0..1500 {
            let m = if case % 10 == 9 {
                random_text(&mut rng)
            } else {
                mutate(&mut rng, original.as_bytes())
            };
            cases += 1;
            let text = lossy(&m.bytes);
            let result = catch_unwind(AssertUnwindSafe(|| {
                let s = Scenario::from_ron_str(&text, "<fuzz>")?;
                // Already validated by from_ron_str; validate again as a caller would.
                s.validate()?;
                Ok::<_, rl_rnmpc::ScenarioError>(s)
            }));
            match result {
                Err(payload) => findings.push(finding(
                    "scenario",
                    case,
                    &m,
                    format!("panicked: {}", panic_message(&*payload)),
                )),
                Ok(Err(e)) => {
                    let msg = e.to_string();
                    if !points_at_the_problem(&msg, &text, "<fuzz>") {
                        findings.push(finding(
                            "scenario",
                            case,
                            &m,
                            format!("rejected without a field or position: {msg}"),
                        ));
                    }
                }
                Ok(Ok(s)) => {
                    accepted += 1;
                    #[allow(clippy::eq_op)]
                    if s != s {
                        findings.push(finding(
                            "scenario",
                            case,
                            &m,
                            "accepted a scenario that is not equal to itself (a NaN passed \
                             validate)",
                        ));
                        continue;
                    }
                    match Scenario::from_ron_str(&s.to_ron_string(), "<roundtrip>") {
                        Ok(back) if back == s => {}
                        Ok(_) => findings.push(finding(
                            "scenario",
                            case,
                            &m,
                            "accepted, but its own RON reads back as another scenario",
                        )),
                        Err(e) => findings.push(finding(
                            "scenario",
                            case,
                            &m,
                            format!("accepted, but its own RON is refused: {e}"),
                        )),
                    }
                }
            }
        }
    }
    eprintln!("scenario: {cases} inputs, {accepted} accepted");
    assert!(
        accepted > 50,
        "the mutations reach validation ({accepted} accepted)"
    );
    assert_none(&findings, cases);
}

/// Runs `f` on a thread, waiting at most `limit`: `Err` with the panic's message, or
/// `timed out`.
fn bounded<T: Send + 'static>(
    limit: Duration,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let r = catch_unwind(AssertUnwindSafe(f)).map_err(|p| panic_message(&*p));
        let _ = tx.send(r);
    });
    match rx.recv_timeout(limit) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(p)) => Err(format!("panicked: {p}")),
        Err(_) => Err(format!("did not finish in {limit:?}")),
    }
}

#[test]
fn accepted_scenario_mutants_build_the_nmpc_and_solve_without_a_panic() {
    // Numbers replaced by extreme values that pass validation (a huge obstacle, a
    // weight of 1e308, a zero bound, ...) reach the OCP's construction and the solver.
    let original = read("scenarios/wmr_paper.ron");
    let base = Scenario::from_ron_str(&original, "wmr_paper").expect("the shipped scenario");
    let mut rng = ChaCha8Rng::seed_from_u64(0xacce_97ed);
    let (mut findings, mut tried) = (Vec::new(), 0);
    for case in 0..3000 {
        if tried == 30 {
            break;
        }
        let m = mutate(&mut rng, original.as_bytes());
        if !m.what.iter().all(|w| w.starts_with("replaced the number")) {
            continue;
        }
        let Ok(s) = Scenario::from_ron_str(&lossy(&m.bytes), "<fuzz>") else {
            continue;
        };
        if s == base {
            continue;
        }
        tried += 1;
        let r = bounded(Duration::from_secs(20), move || {
            let mut c = MpcController::new(&s, Scheme::Robust, &closed_loop_settings())
                .map_err(|e| e.to_string())?;
            c.evaluate_one_off(&s.initial_state, 0, None, None)
                .map(|e| e.status.is_success())
                .map_err(|e| e.to_string())
        });
        if let Err(problem) = r {
            findings.push(finding("scenario_solve", case, &m, problem));
        }
    }
    eprintln!("scenario_solve: {tried} accepted mutants solved");
    assert!(tried >= 10, "enough accepted mutants ({tried})");
    assert_none(&findings, tried);
}

#[test]
fn mutated_theta_files_are_errors_naming_a_field_or_a_position() {
    let f = fixtures();
    let horizon = f.scenario.horizon;
    let structured = theta_ron(horizon, &f.theta).expect("the theta as RON");
    let plain = ron::to_string(&f.theta).expect("the plain theta");
    let dir = std::env::temp_dir().join(format!("rl-rnmpc-fuzz-theta-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("the temp folder");
    let path = dir.join("theta.ron");
    let path_text = path.display().to_string();
    for original in [&structured, &plain] {
        std::fs::write(&path, original).expect("write theta");
        let back = read_theta(&path, horizon).expect("the theta file reads");
        assert_eq!(back, f.theta, "the theta file reads back as written");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0x7e7a);
    let (mut findings, mut cases, mut accepted) = (Vec::new(), 0, 0);
    for (form, original) in [("structured", &structured), ("plain", &plain)] {
        for case in 0..1200 {
            let m = if case % 10 == 9 {
                random_text(&mut rng)
            } else {
                mutate(&mut rng, original.as_bytes())
            };
            cases += 1;
            std::fs::write(&path, &m.bytes).expect("write the mutated theta");
            let result = catch_unwind(AssertUnwindSafe(|| read_theta(&path, horizon)));
            let text = lossy(&m.bytes);
            match result {
                Err(payload) => findings.push(finding(
                    "theta",
                    case,
                    &m,
                    format!("{form}: panicked: {}", panic_message(&*payload)),
                )),
                Ok(Err(e)) => {
                    let msg = e.to_string();
                    // Not UTF-8: the whole file is wrong, and std's message says so.
                    let not_text = std::str::from_utf8(&m.bytes).is_err() && msg.contains("UTF-8");
                    // A plain sequence of the wrong length has no field to name: its
                    // count is the message.
                    let plain_count =
                        ron::from_str::<Vec<f64>>(text.trim_start_matches('\u{feff}')).is_ok()
                            && msg.contains("entries")
                            && msg.contains("horizon");
                    if !(not_text || plain_count || points_at_the_problem(&msg, &text, &path_text))
                    {
                        findings.push(finding(
                            "theta",
                            case,
                            &m,
                            format!("{form}: rejected without a field or position: {msg}"),
                        ));
                    }
                }
                Ok(Ok(theta)) => {
                    accepted += 1;
                    if theta.len() != f.theta.len() || theta.iter().any(|v| !v.is_finite()) {
                        findings.push(finding(
                            "theta",
                            case,
                            &m,
                            format!("{form}: accepted {} entries, not all finite", theta.len()),
                        ));
                    }
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("theta: {cases} inputs, {accepted} accepted");
    assert!(
        accepted > 50,
        "the mutations reach validation ({accepted} accepted)"
    );
    assert_none(&findings, cases);
}

#[test]
fn mutated_checkpoints_are_errors_naming_a_field_or_a_position() {
    let f = fixtures();
    let path = Path::new("<fuzz>/checkpoint_000.ron");
    let path_text = path.display().to_string();
    let back = LearningCheckpoint::from_ron(&f.checkpoint_ron, path).expect("reads back");
    back.check_compatible(&f.scenario, &f.config)
        .expect("the run's own checkpoint fits it");
    let mut rng = ChaCha8Rng::seed_from_u64(0xc4ec_4b01);
    let (mut findings, mut cases, mut compatible) = (Vec::new(), 0, 0);
    let mut resumed = 0;
    for case in 0..1200 {
        let m = if case % 20 == 19 {
            random_text(&mut rng)
        } else {
            mutate(&mut rng, f.checkpoint_ron.as_bytes())
        };
        cases += 1;
        let text = lossy(&m.bytes);
        let result = catch_unwind(AssertUnwindSafe(|| {
            let c = LearningCheckpoint::from_ron(&text, path)?;
            c.check_compatible(&f.scenario, &f.config)?;
            Ok::<_, rl_rnmpc::AppError>(c)
        }));
        match result {
            Err(payload) => findings.push(finding(
                "checkpoint",
                case,
                &m,
                format!("panicked: {}", panic_message(&*payload)),
            )),
            Ok(Err(e)) => {
                let msg = e.to_string();
                if !points_at_the_problem(&msg, &text, &path_text) {
                    findings.push(finding(
                        "checkpoint",
                        case,
                        &m,
                        format!("rejected without a field or position: {msg}"),
                    ));
                }
            }
            Ok(Ok(c)) => {
                compatible += 1;
                // A changed checkpoint that fits the run: resume it (20 steps, one
                // update), for a bounded number of them.
                if resumed == 40 || c.to_ron().ok() == Some(f.checkpoint_ron.clone()) {
                    continue;
                }
                resumed += 1;
                let (s, config) = (f.scenario.clone(), f.config.clone());
                let r = bounded(Duration::from_secs(20), move || {
                    run_learning_resumable(&s, &config, Some(&c), &mut |_, _| Ok(()), &mut |_| {})
                        .map(|run| run.updates.len())
                        .map_err(|e| e.to_string())
                });
                match r {
                    Err(problem) => findings.push(finding(
                        "checkpoint_resume",
                        case,
                        &m,
                        format!("resuming {problem}"),
                    )),
                    Ok(Err(msg)) if !points_at_the_problem(&msg, &text, &path_text) => {
                        findings.push(finding(
                            "checkpoint_resume",
                            case,
                            &m,
                            format!("resume refused without a field or position: {msg}"),
                        ));
                    }
                    Ok(_) => {}
                }
            }
        }
    }
    eprintln!("checkpoint: {cases} inputs, {compatible} compatible, {resumed} resumed");
    assert!(
        compatible > 50,
        "the mutations reach check_compatible ({compatible} compatible)"
    );
    assert_none(&findings, cases);
}

/// `text` with a BOM, with CRLF line endings, and with both.
fn windows_variants(text: &str) -> [(&'static str, String); 3] {
    let crlf = text.replace('\n', "\r\n");
    [
        ("a UTF-8 BOM", format!("\u{feff}{text}")),
        ("CRLF line endings", crlf.clone()),
        ("a BOM and CRLF line endings", format!("\u{feff}{crlf}")),
    ]
}

#[test]
fn a_scenario_saved_with_a_bom_or_crlf_loads_as_the_original() {
    let mut failures = Vec::new();
    for file in ["scenarios/wmr_paper.ron", "scenarios/wmr_mismatch.ron"] {
        let text = read(file);
        let original = Scenario::from_ron_str(&text, file).expect("the shipped scenario");
        for (how, variant) in windows_variants(&text) {
            match Scenario::from_ron_str(&variant, file) {
                Ok(s) if s == original => {}
                Ok(_) => failures.push(format!("{file} with {how}: another scenario")),
                Err(e) => failures.push(format!("{file} with {how}: {e}")),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn theta_and_checkpoint_files_saved_with_a_bom_or_crlf_read_as_the_original() {
    let f = fixtures();
    let horizon = f.scenario.horizon;
    let dir = std::env::temp_dir().join(format!("rl-rnmpc-fuzz-bom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("the temp folder");
    let mut failures = Vec::new();
    let structured = theta_ron(horizon, &f.theta).expect("the theta as RON");
    let plain = ron::to_string(&f.theta).expect("the plain theta");
    for (form, text) in [("structured", structured), ("plain", plain)] {
        for (how, variant) in windows_variants(&text) {
            let path = dir.join("theta.ron");
            std::fs::write(&path, &variant).expect("write theta");
            match read_theta(&path, horizon) {
                Ok(t) if t == f.theta => {}
                Ok(_) => failures.push(format!("{form} theta with {how}: another theta")),
                Err(e) => failures.push(format!("{form} theta with {how}: {e}")),
            }
        }
    }
    let want = f.checkpoint.to_ron().expect("the checkpoint as RON");
    for (how, variant) in windows_variants(&f.checkpoint_ron) {
        let path = dir.join("checkpoint_000.ron");
        std::fs::write(&path, &variant).expect("write the checkpoint");
        match LearningCheckpoint::read(&path) {
            Ok(c) if c.to_ron().ok().as_ref() == Some(&want) => {}
            Ok(_) => failures.push(format!("checkpoint with {how}: another checkpoint")),
            Err(e) => failures.push(format!("checkpoint with {how}: {e}")),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Runs the binary with `args`, killed after `limit`: its exit code (`None` when killed
/// by a signal or the limit) and its standard error.
fn run_cli(args: &[&std::ffi::OsStr], limit: Duration) -> (Option<i32>, String, bool) {
    use std::io::Read as _;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_rl-rnmpc"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rl-rnmpc");
    // Standard error on a thread, so that a chatty child never blocks on a full pipe.
    let mut pipe = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = pipe.read_to_string(&mut s);
        s
    });
    let start = std::time::Instant::now();
    let (status, timed_out) = loop {
        if let Some(status) = child.try_wait().expect("poll rl-rnmpc") {
            break (status, false);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            break (child.wait().expect("reap rl-rnmpc"), true);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let stderr = reader.join().expect("the stderr reader");
    (status.code(), stderr, timed_out)
}

#[test]
fn every_scalar_of_a_checkpoint_at_an_extreme_value_is_refused_or_resumed_by_the_cli() {
    // Each `name: number` of a real checkpoint (counters, word positions, lap numbers,
    // first_update, objective, mu, ...) set to each extreme value: `from_ron` and
    // `check_compatible` refuse it naming a field or a position, or `rl-rnmpc learn
    // --resume` resumes it (or refuses it so) without a panic or a hang.
    let f = fixtures();
    let d = std::env::temp_dir().join(format!("rl-rnmpc-fuzz-sweep-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("the temp folder");
    let scenario = d.join("scenario.ron");
    std::fs::write(&scenario, f.scenario.to_ron_string()).expect("write the scenario");
    let run = d.join("run");
    let (code, stderr, _) = run_cli(
        &[
            "learn".as_ref(),
            "--scenario".as_ref(),
            scenario.as_os_str(),
            "--transitions".as_ref(),
            "40".as_ref(),
            "--out".as_ref(),
            run.as_os_str(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(code, Some(0), "the straight run: {stderr}");
    let text = std::fs::read_to_string(run.join("checkpoint_000.ron")).expect("checkpoint_000");
    let csv = std::fs::read_to_string(run.join("learning.csv")).expect("learning.csv");
    let path = Path::new("<sweep>/checkpoint_000.ron");
    let path_text = path.display().to_string();
    LearningCheckpoint::from_ron(&text, path)
        .and_then(|c| c.check_compatible(&f.scenario, &f.config))
        .expect("the CLI's checkpoint fits the run");
    let (mut findings, mut cases, mut candidates) = (Vec::new(), 0, Vec::new());
    for (s, e, field) in numbers(text.as_bytes()) {
        if !field {
            continue;
        }
        let integer = !text[s..e].contains(['.', 'e']);
        let values: &[&str] = if integer {
            &[
                "0",
                "1",
                "-1",
                "18446744073709551615",
                "4294967296",
                "1e308",
            ]
        } else {
            &["NaN", "inf", "-inf", "-1", "0", "1e308"]
        };
        for v in values {
            let mut b = text.as_bytes().to_vec();
            b.splice(s..e, v.bytes());
            let m = Mutant {
                what: vec![format!(
                    "replaced the number {} at byte {s}{} by `{v}`",
                    show(&text.as_bytes()[s..e]),
                    field_path(text.as_bytes(), s)
                )],
                bytes: b,
            };
            cases += 1;
            let mutated = lossy(&m.bytes);
            let result = catch_unwind(AssertUnwindSafe(|| {
                LearningCheckpoint::from_ron(&mutated, path)
                    .and_then(|c| c.check_compatible(&f.scenario, &f.config))
            }));
            match result {
                Err(payload) => findings.push(finding(
                    "sweep",
                    cases,
                    &m,
                    format!("panicked: {}", panic_message(&*payload)),
                )),
                Ok(Err(e)) => {
                    let msg = e.to_string();
                    if !points_at_the_problem(&msg, &mutated, &path_text) {
                        findings.push(finding(
                            "sweep",
                            cases,
                            &m,
                            format!("rejected without a field or position: {msg}"),
                        ));
                    }
                }
                Ok(Ok(())) => candidates.push((cases, m)),
            }
        }
    }
    // Every counter at u64::MAX (an increment away from an overflow), and 30 more
    // spread over the fields: about 70 resumes of about 0.15 s.
    let (at_max, others): (Vec<_>, Vec<_>) = candidates
        .iter()
        .partition(|(_, m)| m.what[0].ends_with("`18446744073709551615`"));
    let stride = others.len().div_ceil(30).max(1);
    let chosen: Vec<_> = at_max
        .into_iter()
        .chain(others.into_iter().step_by(stride))
        .collect();
    let mut resumed = 0;
    for (case, m) in chosen {
        resumed += 1;
        let dir = d.join(format!("case_{case}"));
        std::fs::create_dir_all(&dir).expect("the case's folder");
        let checkpoint = dir.join("checkpoint_000.ron");
        std::fs::write(&checkpoint, &m.bytes).expect("write the checkpoint");
        std::fs::write(dir.join("learning.csv"), &csv).expect("write learning.csv");
        let (code, stderr, timed_out) = run_cli(
            &[
                "learn".as_ref(),
                "--scenario".as_ref(),
                scenario.as_os_str(),
                "--resume".as_ref(),
                checkpoint.as_os_str(),
                "--out".as_ref(),
                dir.as_os_str(),
            ],
            Duration::from_secs(10),
        );
        let error = stderr
            .lines()
            .find(|l| l.starts_with("error:"))
            .unwrap_or("")
            .to_string();
        let problem = if timed_out {
            Some("`learn --resume` did not finish in 10 s".to_string())
        } else if code == Some(101) || stderr.contains("panicked") {
            Some(format!(
                "`learn --resume` panicked: {}",
                stderr
                    .lines()
                    .skip_while(|l| !l.contains("panicked"))
                    .take(2)
                    .collect::<Vec<_>>()
                    .join(" ")
            ))
        } else if code.is_none() {
            Some("`learn --resume` was killed by a signal".to_string())
        } else if code != Some(0) && !points_at_the_problem(&error, &lossy(&m.bytes), "") {
            Some(format!(
                "`learn --resume` refused it without a field or position: {error}"
            ))
        } else {
            None
        };
        if let Some(p) = problem {
            findings.push(finding("sweep_resume", *case, m, p));
        }
    }
    eprintln!(
        "sweep: {cases} checkpoints, {} compatible, {resumed} resumed",
        candidates.len()
    );
    let _ = std::fs::remove_dir_all(&d);
    assert!(
        resumed >= 20,
        "enough compatible mutants resumed ({resumed})"
    );
    assert_none(&findings, cases);
}
