//! Fuzzing of the reader and `inspect` on damaged copies of a real
//! recording written by the project's own writer: bit flips, byte
//! overwrites, truncations, insertions, removals and broken record lengths.
//!
//! Every case must return (no panic, no hang), give back only samples that
//! are bit-identical to what was written, and `inspect` must agree: complete
//! (exit 0) exactly when the file is unchanged, unreadable (exit 1) exactly
//! when nothing was recovered.
//!
//! Cases: `PROPTEST_CASES` (default 256, a few seconds). A long run:
//! `PROPTEST_CASES=20000 cargo test --release -p us_log --test fuzz_mcap`.

use std::path::Path;
use std::sync::OnceLock;

use proptest::prelude::*;
use proptest::sample::Index;
use us_log::synthetic::SyntheticSpec;
use us_log::{Compression, Status};

mod common;
use common::{check_recovered, within};

/// Cases per run when `PROPTEST_CASES` is not set.
const DEFAULT_CASES: u32 = 256;
/// Longest a single read of a small damaged file may take, seconds.
const READ_TIMEOUT_S: u64 = 30;

fn spec() -> SyntheticSpec {
    SyntheticSpec {
        episodes: 2,
        samples: 6,
        image_size: 16,
        with_quality: true,
        speckle: false,
    }
}

/// A seed recording and the offsets and lengths of its top-level records.
struct Seed {
    bytes: Vec<u8>,
    records: Vec<(usize, u64)>,
}

/// The seeds: the same recording with zstd and with uncompressed chunks
/// (small chunks: many records to damage).
fn seeds() -> &'static [Seed; 2] {
    static SEEDS: OnceLock<[Seed; 2]> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let seed = |c: Compression| {
            let path = dir.path().join("seed.mcap");
            us_log::synthetic::write_synthetic(
                &path,
                &spec(),
                &us_log::synthetic::options(c, 2048),
            )
            .unwrap();
            let bytes = std::fs::read(&path).unwrap();
            Seed {
                records: records(&bytes),
                bytes,
            }
        };
        [seed(Compression::Zstd), seed(Compression::None)]
    })
}

/// Top-level records of an intact file, up to the footer.
fn records(bytes: &[u8]) -> Vec<(usize, u64)> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() - 8 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap());
        out.push((at, len));
        at += 9 + len as usize;
    }
    out
}

/// One change to a file.
#[derive(Clone, Debug)]
enum Mutation {
    FlipBit(Index, u8),
    Overwrite(Index, Vec<u8>),
    Truncate(Index),
    Insert(Index, Vec<u8>),
    Remove(Index, usize),
    /// Sets the length field of a top-level record: to a value near the
    /// true one, or to any value.
    RecordLength(Index, i64, bool, u64),
    /// Sets a record's opcode.
    Opcode(Index, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let bytes = prop::collection::vec(any::<u8>(), 1..24);
    prop_oneof![
        3 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::FlipBit(i, b)),
        2 => (any::<Index>(), bytes.clone()).prop_map(|(i, b)| Mutation::Overwrite(i, b)),
        2 => any::<Index>().prop_map(Mutation::Truncate),
        1 => (any::<Index>(), bytes).prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => (any::<Index>(), 1usize..64).prop_map(|(i, n)| Mutation::Remove(i, n)),
        3 => (any::<Index>(), -40i64..40, any::<bool>(), any::<u64>())
            .prop_map(|(i, d, any, v)| Mutation::RecordLength(i, d, any, v)),
        1 => (any::<Index>(), any::<u8>()).prop_map(|(i, o)| Mutation::Opcode(i, o)),
    ]
}

/// Applies `m` to `b` (record offsets are those of the intact seed).
fn apply(b: &mut Vec<u8>, records: &[(usize, u64)], m: &Mutation) {
    if b.is_empty() {
        return;
    }
    match m {
        Mutation::FlipBit(i, bit) => {
            let at = i.index(b.len());
            b[at] ^= 1 << bit;
        }
        Mutation::Overwrite(i, bytes) => {
            let at = i.index(b.len());
            let n = bytes.len().min(b.len() - at);
            b[at..at + n].copy_from_slice(&bytes[..n]);
        }
        Mutation::Truncate(i) => b.truncate(i.index(b.len())),
        Mutation::Insert(i, bytes) => {
            let at = i.index(b.len() + 1);
            b.splice(at..at, bytes.iter().copied());
        }
        Mutation::Remove(i, n) => {
            let at = i.index(b.len());
            b.drain(at..(at + n).min(b.len()));
        }
        Mutation::RecordLength(i, delta, any, value) => {
            let (at, len) = records[i.index(records.len())];
            let new = if *any {
                *value
            } else {
                len.wrapping_add(*delta as u64)
            };
            if at + 9 <= b.len() {
                b[at + 1..at + 9].copy_from_slice(&new.to_le_bytes());
            }
        }
        Mutation::Opcode(i, op) => {
            let (at, _) = records[i.index(records.len())];
            if at < b.len() {
                b[at] = *op;
            }
        }
    }
}

/// Reads a damaged file both ways and checks every property; `Err` names the broken one.
fn check(path: &Path, bytes: &[u8], original: &[u8]) -> Result<(), String> {
    std::fs::write(path, bytes).unwrap();
    let p = path.to_path_buf();
    let read = within(READ_TIMEOUT_S, "read_episodes_with_report", move || {
        us_log::episodes::read_episodes_with_report(&p)
    });
    let p = path.to_path_buf();
    let inspected = within(READ_TIMEOUT_S, "inspect", move || us_log::inspect(&p));
    let recovered = match &read {
        Ok(r) => check_recovered(&spec(), &r.episodes)?,
        Err(_) => 0,
    };
    let unchanged = bytes == original;
    match (&inspected, &read) {
        (Err(e), Ok(r)) => {
            return Err(format!(
                "inspect fails ({e}) where the reader reads {} messages",
                r.report.messages
            ))
        }
        (Err(_), Err(_)) if unchanged => return Err("the intact file does not read".into()),
        (Err(_), Err(_)) => {}
        (Ok(i), r) => {
            let messages = r.as_ref().map_or(0, |r| r.report.messages);
            if i.messages != messages {
                return Err(format!(
                    "inspect counts {} messages, the reader {messages}",
                    i.messages
                ));
            }
            let complete = i.status == Status::Complete;
            if complete != unchanged {
                return Err(format!(
                    "inspect says {:?} (exit {}) for a file that is {} ({:?})",
                    i.status,
                    i.exit_code(),
                    if unchanged { "intact" } else { "damaged" },
                    i.problems
                ));
            }
            if (i.exit_code() == 1) != (i.messages == 0) {
                return Err(format!(
                    "exit {} with {} messages recovered",
                    i.exit_code(),
                    i.messages
                ));
            }
            if unchanged && recovered != (spec().episodes * spec().samples) as usize {
                return Err(format!("the intact file gives {recovered} samples"));
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(DEFAULT_CASES),
        // Failures become plain tests in this file, not files in the tree.
        failure_persistence: None,
        max_shrink_iters: 256,
        ..ProptestConfig::default()
    })]

    #[test]
    fn damaged_recordings_give_back_only_what_was_written(
        uncompressed in any::<bool>(),
        mutations in prop::collection::vec(mutation(), 1..4),
    ) {
        let seed = &seeds()[usize::from(uncompressed)];
        let mut bytes = seed.bytes.clone();
        for m in &mutations {
            apply(&mut bytes, &seed.records, m);
        }
        let dir = tempfile::tempdir().unwrap();
        let r = check(&dir.path().join("damaged.mcap"), &bytes, &seed.bytes);
        prop_assert!(r.is_ok(), "{}", r.unwrap_err());
    }
}

#[test]
fn the_intact_seeds_are_complete() {
    let dir = tempfile::tempdir().unwrap();
    for s in seeds() {
        check(&dir.path().join("seed.mcap"), &s.bytes, &s.bytes).unwrap();
    }
}
