//! Fuzzing of the two text inputs a user hands the runtime: URDF files and
//! TOML configs. The seed corpus is the project's own files (`assets/*.urdf`,
//! `configs/*.toml`, `configs/demo/*.toml`); proptest mutates them (bit flips,
//! truncation, duplicated and deleted lines, duplicated markup, key and value
//! edits) and checks that loading never panics, that every accepted config
//! passes validation and survives its own TOML round trip, and that every
//! accepted URDF gives finite forward kinematics at zero joints.
//!
//! Cases per property: `PROPTEST_CASES` (default [`DEFAULT_CASES`], a few
//! seconds). A long run:
//! `PROPTEST_CASES=20000 cargo test -p us_core --test fuzz_inputs -- --nocapture`
//! (about 25 s; us_core is optimised in the dev profile too).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config as ProptestConfig, TestRunner};
use us_core::config::Config;
use us_core::robot::Robot;

/// Cases per property when `PROPTEST_CASES` is not set (about a second in all).
const DEFAULT_CASES: u32 = 512;

/// Values a mutated config line may take: boundaries, wrong types, non-numbers.
const VALUES: &[&str] = &[
    "0",
    "-1",
    "0.1",
    "1000",
    "1e-4",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "-0.0",
    "9223372036854775807",
    "18446744073709551616",
    "\"\"",
    "\"x\"",
    "\"onnx\"",
    "\"sonographer\"",
    "true",
    "[]",
    "[1, 2]",
    "{}",
    "{ a = 1 }",
    "1979-05-27",
    "'''x'''",
];

/// The repository root (two levels above this crate).
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Every file in `dir` (relative to the repo root) whose name ends in `ext`, sorted.
fn corpus(dir: &str, ext: &str) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<_> = std::fs::read_dir(repo_root().join(dir))
        .unwrap_or_else(|e| panic!("seed corpus {dir}: {e}"))
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| (p.display().to_string(), std::fs::read(&p).unwrap()))
        .collect()
}

/// The runner: `PROPTEST_CASES` cases (or the default), no regression files
/// (a failure found is turned into a plain test instead).
fn runner() -> TestRunner {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_CASES);
    TestRunner::new(ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    })
}

/// One edit of a seed file.
#[derive(Clone, Debug)]
enum Mutation {
    /// Flip one bit of one byte.
    FlipBit(Index, u8),
    /// Cut the text short.
    Truncate(Index),
    /// Copy one line to another place.
    DuplicateLine(Index, Index),
    /// Remove one line.
    DeleteLine(Index),
    /// Copy a span from one `<` to a later `>` (an element, a tag or a fragment) to another `<`.
    DuplicateMarkup(Index, Index, Index),
    /// Replace the value of a `key = value` line.
    SetValue(Index, &'static str),
    /// Give a `key = value` line the key of another such line (or a misspelt one).
    RenameKey(Index, Index, bool),
    /// Replace one byte by a structural character.
    Poke(Index, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        any::<Index>().prop_map(Mutation::Truncate),
        (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::DuplicateLine(a, b)),
        any::<Index>().prop_map(Mutation::DeleteLine),
        (any::<Index>(), any::<Index>(), any::<Index>())
            .prop_map(|(a, b, c)| Mutation::DuplicateMarkup(a, b, c)),
        (any::<Index>(), proptest::sample::select(VALUES))
            .prop_map(|(i, v)| Mutation::SetValue(i, v)),
        (any::<Index>(), any::<Index>(), any::<bool>())
            .prop_map(|(a, b, m)| Mutation::RenameKey(a, b, m)),
        (
            any::<Index>(),
            proptest::sample::select(&b"<>/=\"'[]{}#\n.-0"[..])
        )
            .prop_map(|(i, c)| Mutation::Poke(i, c)),
    ]
}

/// Byte offsets of each line start (0 included).
fn line_starts(b: &[u8]) -> Vec<usize> {
    std::iter::once(0)
        .chain(
            b.iter()
                .enumerate()
                .filter(|(_, &c)| c == b'\n')
                .map(|(i, _)| i + 1),
        )
        .filter(|&i| i < b.len())
        .collect()
}

/// The line starting at `start`, newline included.
fn line_at(b: &[u8], start: usize) -> std::ops::Range<usize> {
    let end = b[start..]
        .iter()
        .position(|&c| c == b'\n')
        .map_or(b.len(), |p| start + p + 1);
    start..end
}

/// The `key = value` lines, as (key range, value range without the newline).
fn assignments(b: &[u8]) -> Vec<(std::ops::Range<usize>, std::ops::Range<usize>)> {
    line_starts(b)
        .into_iter()
        .filter_map(|s| {
            let line = line_at(b, s);
            let eq = s + b[line.clone()].iter().position(|&c| c == b'=')?;
            let end = if b[line.end - 1] == b'\n' {
                line.end - 1
            } else {
                line.end
            };
            Some((s..eq, eq + 1..end))
        })
        .collect()
}

/// Replaces the value of the `line`-th `key = value` line of `b` by `v`.
fn set_value(b: &mut Vec<u8>, line: usize, v: &str) {
    let (_, value) = assignments(b)[line].clone();
    b.splice(value, format!(" {v}").into_bytes());
}

/// Applies `m` to `b` (a no-op where it has nothing to act on).
fn apply(b: &mut Vec<u8>, m: &Mutation) {
    if b.is_empty() {
        return;
    }
    match m {
        Mutation::FlipBit(i, bit) => {
            let k = i.index(b.len());
            b[k] ^= 1 << bit;
        }
        Mutation::Truncate(i) => b.truncate(i.index(b.len())),
        Mutation::DuplicateLine(from, to) => {
            let starts = line_starts(b);
            let line = b[line_at(b, starts[from.index(starts.len())])].to_vec();
            let at = starts[to.index(starts.len())];
            b.splice(at..at, line);
        }
        Mutation::DeleteLine(i) => {
            let starts = line_starts(b);
            let line = line_at(b, starts[i.index(starts.len())]);
            b.drain(line);
        }
        Mutation::DuplicateMarkup(open, close, to) => {
            let lts: Vec<usize> = (0..b.len()).filter(|&k| b[k] == b'<').collect();
            if lts.is_empty() {
                return;
            }
            let start = lts[open.index(lts.len())];
            let gts: Vec<usize> = (start..b.len()).filter(|&k| b[k] == b'>').collect();
            if gts.is_empty() {
                return;
            }
            let span = b[start..=gts[close.index(gts.len())]].to_vec();
            let at = lts[to.index(lts.len())];
            b.splice(at..at, span);
        }
        Mutation::SetValue(i, v) => {
            let n = assignments(b).len();
            if n > 0 {
                set_value(b, i.index(n), v);
            }
        }
        Mutation::RenameKey(i, other, misspell) => {
            let lines = assignments(b);
            if !lines.is_empty() {
                let (key, _) = lines[i.index(lines.len())].clone();
                let mut new = b[lines[other.index(lines.len())].0.clone()].to_vec();
                if *misspell {
                    new.insert(new.len().saturating_sub(1), b'x');
                }
                b.splice(key, new);
            }
        }
        Mutation::Poke(i, c) => {
            let k = i.index(b.len());
            b[k] = *c;
        }
    }
}

/// A seed from `seeds` with one to four mutations applied.
fn mutated(seeds: Vec<(String, Vec<u8>)>) -> impl Strategy<Value = (String, Vec<u8>)> {
    (
        proptest::sample::select(seeds),
        proptest::collection::vec(mutation(), 1..=4),
    )
        .prop_map(|((name, mut bytes), ms)| {
            for m in &ms {
                apply(&mut bytes, m);
            }
            (name, bytes)
        })
}

/// The config property: an accepted config is valid and reads back equal from its own
/// TOML; true when it was accepted.
fn check_config(text: &str) -> bool {
    let Ok(cfg) = Config::parse(text, "<fuzz>") else {
        return false;
    };
    cfg.validate()
        .unwrap_or_else(|e| panic!("accepted but invalid: {e}"));
    let again = Config::parse(&cfg.to_toml(), "<to_toml>")
        .unwrap_or_else(|e| panic!("accepted, but its own TOML is rejected: {e}"));
    assert_eq!(again, cfg, "to_toml does not round-trip");
    true
}

/// The URDF property: an accepted URDF has finite FK of every link at zero joints; true
/// when it was accepted.
fn check_urdf(text: &str) -> bool {
    let Ok(robot) = Robot::from_urdf_str(text) else {
        return false;
    };
    let q = vec![0.0; robot.dof()];
    for link in robot.link_names() {
        let t = robot.fk(&q, link).unwrap();
        let finite = t.translation.vector.iter().all(|v| v.is_finite())
            && t.rotation.coords.iter().all(|v| v.is_finite());
        assert!(finite, "FK of `{link}` at zero joints is not finite: {t:?}");
    }
    true
}

/// Runs `check` on mutated `seeds` and reports how many inputs were accepted
/// (a run that accepts nothing exercises only the error paths).
fn fuzz(what: &str, seeds: Vec<(String, Vec<u8>)>, check: fn(&str) -> bool) {
    let (runs, accepted) = (AtomicUsize::new(0), AtomicUsize::new(0));
    runner()
        .run(&mutated(seeds), |(_, bytes)| {
            runs.fetch_add(1, Ordering::Relaxed);
            if check(&String::from_utf8_lossy(&bytes)) {
                accepted.fetch_add(1, Ordering::Relaxed);
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "{what}: {} of {} mutated inputs accepted, every one checked",
        accepted.load(Ordering::Relaxed),
        runs.load(Ordering::Relaxed)
    );
}

#[test]
fn mutated_configs_are_rejected_or_valid() {
    let mut seeds = corpus("configs", "toml");
    seeds.extend(corpus("configs/demo", "toml"));
    assert!(seeds.len() >= 3, "seed corpus: {seeds:?}");
    fuzz("configs", seeds, check_config);
}

#[test]
fn mutated_urdfs_are_rejected_or_have_finite_kinematics() {
    let seeds = corpus("assets", "urdf");
    assert!(!seeds.is_empty(), "no assets/*.urdf");
    fuzz("URDFs", seeds, check_urdf);
}

#[test]
fn the_unmutated_seeds_pass_the_properties() {
    for (name, bytes) in corpus("assets", "urdf") {
        let text = String::from_utf8(bytes).unwrap();
        Robot::from_urdf_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(check_urdf(&text), "{name}");
    }
    for (name, bytes) in corpus("configs", "toml") {
        assert!(check_config(&String::from_utf8(bytes).unwrap()), "{name}");
    }
}

#[test]
fn every_single_value_edit_of_the_shipped_configs_is_rejected_or_valid() {
    // Exhaustive where it is cheap: each `key = value` line of each config, each value.
    let mut seeds = corpus("configs", "toml");
    seeds.extend(corpus("configs/demo", "toml"));
    let mut accepted = 0;
    for (name, bytes) in seeds {
        for (line, _) in assignments(&bytes).iter().enumerate() {
            for value in VALUES {
                let mut b = bytes.clone();
                set_value(&mut b, line, value);
                let text = String::from_utf8_lossy(&b);
                let ok = std::panic::catch_unwind(|| check_config(&text))
                    .unwrap_or_else(|_| panic!("{name}, line {line} = {value}:\n{text}"));
                accepted += usize::from(ok);
            }
        }
    }
    eprintln!("single value edits: {accepted} accepted, every one checked");
}
