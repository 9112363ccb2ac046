//! A learning run killed with SIGKILL at random points, each time resumed from its newest
//! checkpoint, ends as the run that was never interrupted. `rl-rnmpc learn` on the
//! shipped scenario with batches of 20 and 400 transitions (20 updates, and a lap of 320
//! steps finished, so that `laps.csv` has a row and a resume crosses the lap's end) runs
//! once straight through; then, in 8 (up to 16) fresh folders, the same command is started
//! (with `--resume DIR/checkpoint_NNN.ron` of the newest checkpoint once there is one) and
//! killed after a seeded random delay drawn from the straight run's wall time, until a run
//! finishes by itself. Checked: every run that was not killed succeeds; the folders end
//! with the straight run's `learning.csv`, `laps.csv` and last `theta_NNN.ron`, byte for
//! byte, the same set of `theta_NNN.ron` and `checkpoint_NNN.ron` files (each byte for
//! byte), and no `*.tmp` file left behind; enough kills land mid-run and enough runs
//! resume for the test to mean something.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl_rnmpc::Scenario;

/// Transitions of the run: 20 updates of 20, one lap of 320 steps finished.
const TRANSITIONS: usize = 400;
/// Runs started per killed folder at most.
const MAX_ATTEMPTS: usize = 40;
/// Killed folders: at least the first, more (up to the second) until enough kills landed
/// mid-run and enough runs resumed (a loaded machine's straight run is slow, and with it
/// the delays drawn from its time).
const TRIALS: (u64, u64) = (8, 16);
/// Kills mid-run and resumed runs wanted over all folders.
const ENOUGH: (usize, usize) = (6, 4);

/// `scenarios/wmr_paper.ron` with the LSTDQ learner's `learning.batch_size` (not the
/// `learning.dpg.batch_size`) set to 20.
fn small_batch_scenario() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/wmr_paper.ron");
    let text = std::fs::read_to_string(&path).expect("read scenarios/wmr_paper.ron");
    let learning = text
        .find("\n    learning: (")
        .expect("a `learning` section");
    let dpg = learning + text[learning..].find("dpg: (").expect("a `dpg` subsection");
    let field = "\n        batch_size: ";
    let start = learning
        + text[learning..dpg]
            .find(field)
            .expect("learning.batch_size")
        + field.len();
    let end = start + text[start..].find(',').expect("the end of the batch size");
    let small = format!("{}20{}", &text[..start], &text[end..]);
    let s = Scenario::from_ron_str(&small, "small batch").expect("the modified scenario");
    let original = Scenario::from_ron_str(&text, "wmr_paper").expect("the shipped scenario");
    assert_eq!(s.learning.batch_size, 20);
    assert_eq!(s.learning.dpg.batch_size, original.learning.dpg.batch_size);
    small
}

fn learn(scenario: &Path, out: &Path, resume: Option<&Path>) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rl-rnmpc"));
    c.arg("learn")
        .arg("--scenario")
        .arg(scenario)
        .args(["--transitions", &TRANSITIONS.to_string()])
        .arg("--out")
        .arg(out);
    if let Some(r) = resume {
        c.arg("--resume").arg(r);
    }
    c.current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    c
}

/// The `NNN` of `prefix_NNN.ron` (not of a `.tmp`).
fn number(name: &str, prefix: &str) -> Option<usize> {
    name.strip_prefix(prefix)?
        .strip_suffix(".ron")?
        .parse()
        .ok()
}

fn names(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("list {}: {e}", dir.display()))
        .map(|e| {
            e.expect("a folder entry")
                .file_name()
                .to_string_lossy()
                .into_owned()
        })
        .collect()
}

/// The newest `checkpoint_NNN.ron` of `dir`, if any.
fn newest_checkpoint(dir: &Path) -> Option<PathBuf> {
    if !dir.exists() {
        return None;
    }
    names(dir)
        .iter()
        .filter_map(|n| number(n, "checkpoint_").map(|k| (k, n.clone())))
        .max()
        .map(|(_, n)| dir.join(n))
}

/// The theta and checkpoint files of `dir`.
fn outputs(dir: &Path) -> BTreeSet<String> {
    names(dir)
        .into_iter()
        .filter(|n| number(n, "theta_").is_some() || number(n, "checkpoint_").is_some())
        .collect()
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

/// What one folder's killed and resumed runs did.
#[derive(Debug, Default)]
struct Trial {
    /// Runs killed while still running.
    kills: usize,
    /// Runs started with `--resume`.
    resumed: usize,
    /// The newest checkpoint's number each run started from (`None`: a fresh start).
    starts: Vec<Option<usize>>,
    finished: bool,
}

fn kill_and_resume(
    scenario: &Path,
    dir: &Path,
    straight_time: Duration,
    seed: u64,
    problems: &mut Vec<String>,
) -> Trial {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut trial = Trial::default();
    for attempt in 0..MAX_ATTEMPTS {
        let resume = newest_checkpoint(dir);
        trial.starts.push(
            resume
                .as_ref()
                .and_then(|p| number(&p.file_name()?.to_string_lossy(), "checkpoint_")),
        );
        trial.resumed += usize::from(resume.is_some());
        let delay = straight_time.mul_f64(rng.random_range(0.0..1.0));
        std::fs::create_dir_all(dir).expect("the run's folder");
        let log = dir.join(format!("stderr_{attempt}.log"));
        let mut child = learn(scenario, dir, resume.as_deref())
            .stderr(std::fs::File::create(&log).expect("the stderr log"))
            .spawn()
            .expect("start rl-rnmpc learn");
        let start = Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().expect("poll rl-rnmpc") {
                break Some(status);
            }
            if start.elapsed() >= delay {
                break None;
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        match status {
            None => {
                child.kill().expect("SIGKILL rl-rnmpc");
                child.wait().expect("reap rl-rnmpc");
                trial.kills += 1;
            }
            Some(status) => {
                let stderr = String::from_utf8_lossy(&read(&log)).into_owned();
                if !status.success() {
                    problems.push(format!(
                        "{}: attempt {attempt} (resume from {:?}) failed with {status}: {}",
                        dir.display(),
                        resume,
                        stderr.trim()
                    ));
                }
                trial.finished = true;
                break;
            }
        }
    }
    if !trial.finished {
        problems.push(format!(
            "{}: no run finished in {MAX_ATTEMPTS} attempts",
            dir.display()
        ));
    }
    trial
}

/// The differences between the killed folder `dir` and the straight run's `straight`.
fn compare(straight: &Path, dir: &Path, problems: &mut Vec<String>) {
    let want = outputs(straight);
    let got = outputs(dir);
    if want != got {
        problems.push(format!(
            "{}: theta/checkpoint files differ: missing {:?}, extra {:?}",
            dir.display(),
            want.difference(&got).collect::<Vec<_>>(),
            got.difference(&want).collect::<Vec<_>>()
        ));
    }
    let last_theta = want
        .iter()
        .filter_map(|n| number(n, "theta_").map(|k| (k, n.clone())))
        .max()
        .map(|(_, n)| n)
        .expect("the straight run's last theta");
    for file in ["learning.csv", "laps.csv", last_theta.as_str()] {
        if !dir.join(file).exists() {
            problems.push(format!("{}: {file} is missing", dir.display()));
        } else if read(&straight.join(file)) != read(&dir.join(file)) {
            problems.push(format!(
                "{}: {file} differs from the straight run's",
                dir.display()
            ));
        }
    }
    // Every earlier theta and checkpoint too.
    let differing: Vec<_> = want
        .intersection(&got)
        .filter(|f| read(&straight.join(f)) != read(&dir.join(f)))
        .collect();
    if !differing.is_empty() {
        problems.push(format!(
            "{}: files differ from the straight run's: {differing:?}",
            dir.display()
        ));
    }
    let tmp: Vec<_> = names(dir)
        .into_iter()
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    if !tmp.is_empty() {
        problems.push(format!(
            "{}: temporary files left after the final run: {tmp:?}",
            dir.display()
        ));
    }
}

#[test]
fn a_learning_run_killed_and_resumed_many_times_ends_as_the_straight_run() {
    let root = std::env::temp_dir().join(format!("rl-rnmpc-kill-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).expect("the temp folder");
    let scenario = root.join("scenario.ron");
    std::fs::write(&scenario, small_batch_scenario()).expect("write the scenario");

    let straight = root.join("straight");
    let t = Instant::now();
    let out = learn(&scenario, &straight, None)
        .stderr(Stdio::piped())
        .output()
        .expect("run rl-rnmpc learn");
    let straight_time = t.elapsed();
    assert!(
        out.status.success(),
        "the straight run: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let laps = String::from_utf8_lossy(&read(&straight.join("laps.csv"))).into_owned();
    assert_eq!(laps.lines().count(), 2, "one finished lap: {laps}");
    assert_eq!(
        outputs(&straight).len(),
        2 * TRANSITIONS / 20,
        "a theta and a checkpoint per update"
    );

    let mut problems = Vec::new();
    let mut report = format!("straight run: {straight_time:?}\n");
    let (mut kills, mut resumed) = (0, 0);
    for trial in 0..TRIALS.1 {
        if trial >= TRIALS.0 && kills >= ENOUGH.0 && resumed >= ENOUGH.1 {
            break;
        }
        let dir = root.join(format!("killed_{trial}"));
        let t = Instant::now();
        let r = kill_and_resume(
            &scenario,
            &dir,
            straight_time,
            0x6b11_0000 + trial,
            &mut problems,
        );
        let _ = writeln!(
            report,
            "{}: {} kills, {} resumed runs, started from {:?}, {:?}",
            dir.display(),
            r.kills,
            r.resumed,
            r.starts,
            t.elapsed()
        );
        kills += r.kills;
        resumed += r.resumed;
        if r.finished {
            compare(&straight, &dir, &mut problems);
        }
    }
    eprint!("{report}");
    assert!(
        problems.is_empty(),
        "{report}{} problems:\n{}",
        problems.len(),
        problems.join("\n")
    );
    assert!(
        kills >= ENOUGH.0,
        "only {kills} kills landed mid-run:\n{report}"
    );
    assert!(
        resumed >= ENOUGH.1,
        "only {resumed} runs resumed:\n{report}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
