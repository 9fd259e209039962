//! `us-runtime inspect` run as a real process on real logs: counts on a good
//! log, `--json`, and the exit status of damaged, foreign and missing files.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{scratch, us_runtime, us_testkit};

fn write_log(path: &Path, episodes: u32, samples: u32) {
    let out = us_testkit(&[
        "log-selftest",
        "--out",
        path.to_str().unwrap(),
        "--episodes",
        &episodes.to_string(),
        "--samples",
        &samples.to_string(),
        "--chunk-size",
        "200000",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn inspect_prints_counts_of_a_good_log() {
    let dir = scratch();
    let path = dir.path().join("good.mcap");
    write_log(&path, 2, 9);
    let p = path.to_str().unwrap();
    let out = us_runtime(&["inspect", p]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("[complete]"), "{text}");
    assert!(text.contains("episodes (2):"), "{text}");
    let image_line = text.lines().find(|l| l.contains("/us/image")).unwrap();
    assert!(
        image_line.contains("foxglove.RawImage") && image_line.trim_end().ends_with(" 18"),
        "{image_line}"
    );
    assert!(
        text.contains("seed 101") && text.contains("timeout"),
        "{text}"
    );
    assert!(
        text.contains("zstd") && text.contains("config embedded"),
        "{text}"
    );
    // 9 samples, i % 3 == 0 acceptable: 3 of 9 per episode.
    assert!(
        text.contains("labels: 6 acceptable, 12 not acceptable"),
        "{text}"
    );
    assert!(text.lines().count() < 40, "one screen: {text}");

    let out = us_runtime(&["inspect", p, "--json"]);
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["status"], "complete");
    assert_eq!(v["episodes"][1]["phantom_seed"], 101);
    assert_eq!(v["episodes"][1]["samples"], 9);
    assert_eq!(v["labels"]["acceptable"], 6);
    assert_eq!(v["compression"]["zstd"], v["chunks"]);
    assert!(v["library"].as_str().unwrap().starts_with("us-runtime "));
    let wrench = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/us/wrench")
        .unwrap();
    assert_eq!(wrench["count"], 18);
    assert_eq!(wrench["schema"], "us.Wrench");
    assert_eq!(v["force"]["max_normal_n"], 13.0);
}

#[test]
fn truncated_log_exits_2_and_says_what_was_recovered() {
    let dir = scratch();
    let path = dir.path().join("t.mcap");
    write_log(&path, 2, 9);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = us_runtime(&["inspect", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(text.contains("PARTIAL"), "{text}");
    assert!(
        text.contains("no footer: the file was not finished"),
        "{text}"
    );
    assert!(
        text.contains("the file was cut while this record was written"),
        "{text}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("partially recovered"));
    let out = us_runtime(&["inspect", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(2));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "partial");
    assert_eq!(v["problems"][0]["kind"], "no_footer");
}

#[test]
fn foreign_and_missing_files_exit_1_with_a_clear_error() {
    let dir = scratch();
    let path = dir.path().join("notes.txt");
    std::fs::write(&path, "not a recording").unwrap();
    let out = us_runtime(&["inspect", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not an MCAP file") && err.contains("expected the MCAP magic"),
        "{err}"
    );
    let missing = dir.path().join("missing.mcap");
    let out = us_runtime(&["inspect", missing.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.mcap"));
}

#[test]
fn failed_crc_end_magic_or_trailing_bytes_exit_2_naming_the_damage() {
    let dir = scratch();
    let path = dir.path().join("good.mcap");
    write_log(&path, 2, 5);
    let bytes = std::fs::read(&path).unwrap();
    // Footer record (29 bytes) then the end magic (8).
    let footer = bytes.len() - 37;
    let mut summary = bytes.clone();
    summary[footer + 17] ^= 0x01;
    let cases: Vec<(&str, Vec<u8>, &str, &str)> = vec![
        (
            "summary CRC",
            summary,
            "summary CRC mismatch",
            "summary_crc_mismatch",
        ),
        (
            "garbage appended",
            [&bytes[..], b"garbage"].concat(),
            "7 bytes follow the footer and end magic",
            "trailing_bytes",
        ),
        (
            "end magic missing",
            bytes[..bytes.len() - 8].to_vec(),
            "expected the MCAP magic",
            "bad_end_magic",
        ),
    ];
    for (what, b, message, kind) in cases {
        std::fs::write(&path, &b).unwrap();
        let p = path.to_str().unwrap();
        let out = us_runtime(&["inspect", p]);
        let text = String::from_utf8_lossy(&out.stdout);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{what}: {text} {err}");
        assert!(text.contains(message), "{what}: {text}");
        assert!(
            err.contains("partially recovered") && err.contains(message),
            "{what}: {err}"
        );
        let out = us_runtime(&["inspect", p, "--json"]);
        assert_eq!(out.status.code(), Some(2), "{what}");
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["status"], "partial", "{what}");
        assert!(
            v["problems"]
                .as_array()
                .unwrap()
                .iter()
                .any(|p| p["kind"] == kind),
            "{what}: {}",
            v["problems"]
        );
        // Every message is still there.
        assert_eq!(v["labels"]["acceptable"], 4, "{what}");
    }
}

/// Runs `us-runtime args` and fails (killing it) if it takes longer than 20 s.
fn us_runtime_within(args: &[&str]) -> std::process::Output {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_us-runtime"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("us-runtime runs");
    let start = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > std::time::Duration::from_secs(20) {
            let _ = child.kill();
            panic!("us-runtime {args:?} still running after 20 s");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

#[cfg(unix)]
#[test]
fn fifos_and_directories_exit_1_at_once_naming_what_was_expected() {
    let dir = scratch();
    let fifo = dir.path().join("pipe.mcap");
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let out = us_runtime_within(&["inspect", fifo.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("pipe.mcap")
            && err.contains("is a FIFO (named pipe): expected a regular file"),
        "{err}"
    );
    let out = us_runtime_within(&["inspect", dir.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("is a directory: expected a regular file"),
        "{err}"
    );
}

#[test]
fn a_recording_is_dated_by_its_wall_clock_start_and_inspect_prints_it_in_utc() {
    let dir = scratch();
    let cfg = dir.path().join("short.toml");
    let record = |name: &str, logging: &str| {
        std::fs::write(&cfg, format!("[sim]\nmax_episode_s = 1.0\n{logging}")).unwrap();
        let path = dir.path().join(name);
        let out = us_runtime(&[
            "--config",
            cfg.to_str().unwrap(),
            "record",
            "--demos",
            "1",
            "--out",
            path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let out = us_runtime(&["inspect", path.to_str().unwrap(), "--json"]);
        assert!(out.status.success());
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        let text = us_runtime(&["inspect", path.to_str().unwrap()]).stdout;
        (v, String::from_utf8_lossy(&text).into_owned())
    };
    let before = us_log::clock::now_ns();
    let (now, _) = record("now.mcap", "");
    let after = us_log::clock::now_ns();
    let start = now["recording_start_ns"]
        .as_u64()
        .expect("a recorded start");
    assert!(
        (before..=after).contains(&start),
        "{before} <= {start} <= {after}"
    );
    // Pinned by the config: that date, and the same sim times.
    let (pinned, text) = record(
        "pinned.mcap",
        "[logging]\nstart_time_ns = 1700000000123456789\n",
    );
    assert_eq!(pinned["recording_start_ns"], 1_700_000_000_123_456_789u64);
    assert_eq!(
        pinned["recording_start_utc"],
        "2023-11-14T22:13:20.123456789Z"
    );
    assert!(
        text.contains("recorded 2023-11-14T22:13:20.123456789Z"),
        "{text}"
    );
    assert_eq!(pinned["start_s"], 0.0);
    assert_eq!(pinned["episodes"], now["episodes"]);
    assert!(text.contains("t = 0.000 .. "), "{text}");
}
