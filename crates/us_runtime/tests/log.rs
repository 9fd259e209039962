//! A recorder killed with SIGKILL leaves a log that is readable up to its
//! last complete chunk: a real child process is killed and its file read.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

mod common;
use common::scratch;
use us_runtime::log::{self, reader::ProblemKind, synthetic};

/// Kills the child if the test fails before it does.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn sigkilled_writer_leaves_a_log_readable_up_to_its_last_chunk() {
    let dir = scratch();
    let path = dir.path().join("killed.mcap");
    let (episodes, samples) = (2u32, 40u32);
    let child = Command::new(env!("CARGO_BIN_EXE_us-testkit"))
        .args(["log-selftest", "--out"])
        .arg(&path)
        .args([
            "--episodes",
            &episodes.to_string(),
            "--samples",
            &samples.to_string(),
        ])
        // ~3 samples (one 224x224 image each) per chunk.
        .args(["--chunk-size", "200000", "--hang"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("us-testkit starts");
    let mut child = KillOnDrop(child);
    let mut line = String::new();
    BufReader::new(child.0.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("ready"), "child said {line:?}");
    // Child::kill is SIGKILL on Unix: no destructor, no flush, no footer.
    child.0.kill().unwrap();
    let status = child.0.wait().unwrap();
    assert!(!status.success());

    let r = log::episodes::read_episodes_with_report(&path).unwrap();
    assert!(!r.report.has_footer);
    assert_eq!(r.report.problems[0].kind, ProblemKind::NoFooter);
    assert!(
        r.report.problems[0].message.contains("not finished"),
        "{:?}",
        r.report.problems
    );
    assert_eq!(r.episodes.len(), 2);
    // The first episode was ended (which flushes) before the kill: all of it is there.
    assert_eq!(r.episodes[0].outcome.as_deref(), Some("reached"));
    assert_eq!(r.episodes[0].n, samples as usize);
    // The second lost only its open chunk.
    let last = &r.episodes[1];
    assert_eq!(last.outcome, None);
    assert!(
        last.n < samples as usize && last.n + 5 >= samples as usize,
        "{} samples",
        last.n
    );
    let spec = synthetic::SyntheticSpec {
        episodes,
        samples,
        image_size: 224,
        with_quality: true,
        speckle: false,
    };
    for (e, ep) in r.episodes.iter().enumerate() {
        for i in 0..ep.n {
            let s = synthetic::sample(&spec, e as u32, i as u32);
            assert_eq!(ep.time_ns[i], s.sample.time_ns);
            assert!(ep.images[i * 224 * 224..(i + 1) * 224 * 224] == s.image[..]);
            assert_eq!(ep.wrench[i * 6..i * 6 + 6], s.sample.wrench);
            assert_eq!(ep.action[i * 7..i * 7 + 7], s.action.action);
        }
    }

    let out = Command::new(env!("CARGO_BIN_EXE_us-runtime"))
        .arg("inspect")
        .arg(&path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(2), "stdout: {stdout}");
    assert!(
        stdout.contains("no footer") && stdout.contains("(unfinished)"),
        "{stdout}"
    );
}

#[test]
fn writer_killed_while_writing_leaves_an_exact_prefix() {
    let dir = scratch();
    let path = dir.path().join("busy.mcap");
    let spec = synthetic::SyntheticSpec {
        episodes: 1,
        samples: 100_000,
        image_size: 224,
        with_quality: true,
        speckle: false,
    };
    let child = Command::new(env!("CARGO_BIN_EXE_us-testkit"))
        .args(["log-selftest", "--out"])
        .arg(&path)
        .args([
            "--episodes",
            "1",
            "--samples",
            "100000",
            "--chunk-size",
            "100000",
        ])
        .args(["--sample-delay-ms", "1", "--hang"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("us-testkit starts");
    let mut child = KillOnDrop(child);
    let mut line = String::new();
    BufReader::new(child.0.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert_eq!(line.trim(), "started");
    // Kill it mid-stream, wherever it is: between messages, inside a chunk write...
    let start = std::time::Instant::now();
    while std::fs::metadata(&path).map_or(0, |m| m.len()) < 1_000_000 {
        assert!(
            start.elapsed().as_secs() < 60,
            "the writer makes no progress"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.0.kill().unwrap();
    child.0.wait().unwrap();

    let r = log::episodes::read_episodes_with_report(&path).unwrap();
    assert!(!r.report.has_footer);
    assert_eq!(r.episodes.len(), 1);
    let ep = &r.episodes[0];
    assert_eq!(ep.outcome, None);
    assert!(
        ep.n >= 5,
        "{} samples recovered from {} bytes",
        ep.n,
        r.report.file_size
    );
    for i in 0..ep.n {
        let s = synthetic::sample(&spec, 0, i as u32);
        assert_eq!(ep.time_ns[i], s.sample.time_ns, "sample {i}");
        assert!(
            ep.images[i * 224 * 224..(i + 1) * 224 * 224] == s.image[..],
            "image {i}"
        );
        assert_eq!(ep.position[i * 3..i * 3 + 3], s.sample.position);
    }
    let out = Command::new(env!("CARGO_BIN_EXE_us-runtime"))
        .arg("inspect")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}
