//! Progress output never stops the work: `rl-rnmpc learn` with its standard error closed
//! at once (as `2>&1 | head -1` does once `head` exits) finishes its run and writes every
//! output.

use std::process::{Command, Stdio};

#[test]
fn learn_finishes_with_a_closed_stderr() {
    let out = std::env::temp_dir().join(format!("rl-rnmpc-closed-stderr-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/wmr_paper.ron");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rl-rnmpc"))
        .arg("learn")
        .arg("--scenario")
        .arg(&scenario)
        .args(["--transitions", "200"])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rl-rnmpc");
    drop(child.stderr.take());
    let status = child.wait().expect("wait for rl-rnmpc");
    assert!(status.success(), "exit status {status}");
    for f in [
        "theta_000.ron",
        "theta_001.ron",
        "checkpoint_001.ron",
        "learning.csv",
        "laps.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("learning.csv")).expect("learning.csv");
    assert_eq!(csv.lines().count(), 3, "header and two updates");
    assert!(
        std::fs::read_dir(&out).expect("the folder").all(|e| !e
            .expect("an entry")
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp")),
        "no temporary file is left"
    );
    let _ = std::fs::remove_dir_all(&out);
}
