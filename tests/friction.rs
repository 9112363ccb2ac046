//! What a user meets first: the binary runs from any folder on the scenario compiled in,
//! files as editors write them (a byte-order mark, CRLF line ends) load, and a negative
//! number given to an option is judged as a value, with a message naming the option.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rl_rnmpc::Scenario;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rl-rnmpc"))
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-rnmpc-friction-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("a temporary folder");
    d
}

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/wmr_paper.ron")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn without_a_scenario_the_shipped_one_runs_from_any_folder() {
    let d = dir("anywhere");
    let run = |scenario: Option<&Path>| {
        let mut cmd = bin();
        cmd.current_dir(&d).args(["closed-loop", "--steps", "3"]);
        if let Some(s) = scenario {
            cmd.arg("--scenario").arg(s);
        }
        cmd.output().expect("run the binary")
    };
    let compiled_in = run(None);
    assert!(compiled_in.status.success(), "{}", stderr(&compiled_in));
    let from_file = run(Some(&shipped()));
    assert!(from_file.status.success(), "{}", stderr(&from_file));
    // The same run, but for the timing lines.
    let lines = |o: &Output| {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| !l.starts_with("time per step"))
            .map(str::to_owned)
            .collect::<Vec<_>>()
    };
    assert_eq!(lines(&compiled_in), lines(&from_file));
    // A named file that is not there is still an error naming it.
    let missing = run(Some(Path::new("no/such/scenario.ron")));
    assert_eq!(missing.status.code(), Some(1));
    assert!(stderr(&missing).contains("no/such/scenario.ron"));
}

#[test]
fn files_with_a_byte_order_mark_or_crlf_line_ends_load() {
    let text = std::fs::read_to_string(shipped()).expect("the shipped scenario");
    let original = Scenario::from_ron_str(&text, "lf").expect("parse");
    let crlf = text.replace('\n', "\r\n");
    for (name, variant) in [
        ("bom", format!("\u{feff}{text}")),
        ("crlf", crlf.clone()),
        ("bom-crlf", format!("\u{feff}{crlf}")),
    ] {
        let s = Scenario::from_ron_str(&variant, name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(s, original, "{name}");
    }
    // Through the binary: a scenario and a theta file as a Windows editor saves them.
    let d = dir("bom");
    let scenario = d.join("scenario.ron");
    std::fs::write(&scenario, format!("\u{feff}{crlf}")).expect("write");
    let theta = d.join("theta.ron");
    let theta_text = rl_rnmpc::learn::theta_ron(original.horizon, &original.theta.to_canonical())
        .expect("theta as RON");
    std::fs::write(
        &theta,
        format!("\u{feff}{}", theta_text.replace('\n', "\r\n")),
    )
    .expect("write");
    let o = bin()
        .arg("solve")
        .arg("--scenario")
        .arg(&scenario)
        .arg("--theta")
        .arg(&theta)
        .args(["--state", "-1,2,0", "--k0", "0", "--json"])
        .output()
        .expect("run the binary");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("\"status\":\"Solved\""));
}

#[test]
fn a_negative_option_value_is_judged_as_a_value() {
    let d = dir("negative");
    for (args, option, value) in [
        (&["learn", "--alpha", "-1"][..], "--alpha", "-1"),
        (&["learn", "--max-step", "-0.5"][..], "--max-step", "-0.5"),
        (&["study", "--alpha", "-2", "--quick"][..], "--alpha", "-2"),
        (&["closed-loop", "--steps", "-3"][..], "--steps", "-3"),
        (&["evaluate", "--laps", "-1"][..], "--laps", "-1"),
        (&["simulate", "--seed", "-7"][..], "--seed", "-7"),
    ] {
        let o = bin()
            .current_dir(&d)
            .args(args)
            .args(["--out", "out"].iter().filter(|_| args[0] == "learn"))
            .output()
            .expect("run the binary");
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains(&format!("invalid value '{value}' for '{option}")),
            "{args:?}: {e}"
        );
        assert!(!e.contains("unexpected argument"), "{args:?}: {e}");
    }
    // A negative state is a value, as before.
    let o = bin()
        .current_dir(&d)
        .args(["solve", "--state", "-1,-2,-0.5", "--k0", "0", "--json"])
        .output()
        .expect("run the binary");
    assert!(
        o.status.code().is_some_and(|c| c == 0 || c == 3),
        "{}",
        stderr(&o)
    );
}
