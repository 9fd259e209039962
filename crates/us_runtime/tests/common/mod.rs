//! Helpers shared by the integration tests that run `us-runtime` as a real process.
#![allow(dead_code)] // each test binary uses the part it needs

use std::process::{Command, Output};

use serde_json::Value;

/// Runs the built `us-runtime` binary with `args` to completion.
pub fn us_runtime(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_us-runtime"))
        .args(args)
        .output()
        .expect("us-runtime runs")
}

/// Runs the built `us-testkit` binary (the test tools) with `args` to completion.
pub fn us_testkit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_us-testkit"))
        .args(args)
        .output()
        .expect("us-testkit runs")
}

/// The JSON object a successful run printed on stdout (panics with its stderr otherwise).
pub fn json_stdout(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "exit {:?}, stderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

/// A fresh scratch directory, removed when dropped.
pub fn scratch() -> tempfile::TempDir {
    tempfile::tempdir().expect("a temporary directory")
}
