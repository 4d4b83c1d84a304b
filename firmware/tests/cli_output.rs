//! The commands' stdout: a reader that goes away early (`gazegrasp run --json
//! | head -n 1`) ends the process quietly with success, and any other write
//! failure is an error message and a failing status, never a panic.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gazegrasp"))
}

#[test]
fn a_closed_stdout_ends_a_trial_quietly() {
    let mut child = bin()
        .args(["run", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    {
        let mut out = BufReader::new(child.stdout.take().unwrap());
        out.read_line(&mut first).unwrap();
        // Dropping the reader closes the pipe while the trial is still
        // planning: its next trace line meets a closed pipe.
    }
    assert!(first.contains("\"Started\""), "first line: {first}");
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "status {:?}, stderr: {err}", o.status);
    assert!(!err.contains("panicked"), "stderr: {err}");
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_stdout_is_an_error_not_a_panic() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = bin()
        .arg("scenes")
        .stdout(Stdio::from(full))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "stderr: {err}");
    assert!(err.contains("error: writing to stdout"), "stderr: {err}");
    assert!(!err.contains("panicked"), "stderr: {err}");
}
