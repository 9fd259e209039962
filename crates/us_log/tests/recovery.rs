//! Damage the forward walk cannot step over, recovered from the summary
//! (channels, chunk index) or by a forward scan for the next intact chunk;
//! what makes `inspect` refuse to call a file complete; files that are not
//! regular; truncation inside an episode's first megabytes.

use std::path::{Path, PathBuf};

use us_log::episodes::read_episodes_with_report;
use us_log::synthetic::SyntheticSpec;
use us_log::Status;

mod common;
use common::{check_recovered, chunks, metadata, summary_start, within};

fn spec() -> SyntheticSpec {
    SyntheticSpec {
        episodes: 3,
        samples: 12,
        image_size: 64,
        with_quality: true,
        speckle: false,
    }
}

fn total(spec: &SyntheticSpec) -> usize {
    (spec.episodes * spec.samples) as usize
}

/// A finished recording with ~4 samples a chunk, and its bytes.
fn recording(dir: &Path) -> (PathBuf, Vec<u8>) {
    let path = dir.join("r.mcap");
    common::write(&path, &spec(), 16_384);
    let bytes = std::fs::read(&path).unwrap();
    (path, bytes)
}

/// Writes `bytes` to `path` and returns the samples read back (checked bit
/// for bit) and the problems' messages.
fn recover(path: &Path, bytes: &[u8]) -> (usize, Vec<String>) {
    std::fs::write(path, bytes).unwrap();
    let r = read_episodes_with_report(path).unwrap();
    let n = check_recovered(&spec(), &r.episodes).unwrap();
    let problems = r
        .report
        .problems
        .iter()
        .map(|p| p.message.clone())
        .collect();
    (n, problems)
}

fn set_len(bytes: &mut [u8], record: u64, len: u64) {
    let at = record as usize + 1;
    bytes[at..at + 8].copy_from_slice(&len.to_le_bytes());
}

#[test]
fn a_flipped_bit_in_the_declarations_chunk_loses_only_that_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let (path, mut bytes) = recording(dir.path());
    let first = &chunks(&bytes)[0];
    let mid = (first.chunk_start_offset + first.chunk_length / 2) as usize;
    bytes[mid] ^= 0x10;
    let (n, problems) = recover(&path, &bytes);
    // Every channel is declared again in the summary.
    assert_eq!(n, total(&spec()), "{problems:?}");
    assert!(
        problems
            .iter()
            .any(|p| p.contains(&format!("chunk at offset {}", first.chunk_start_offset))),
        "{problems:?}"
    );
}

#[test]
fn a_broken_length_in_the_header_record_loses_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let (path, mut bytes) = recording(dir.path());
    for len in [u64::MAX, 1 << 31, 0x1f + 1000, 3] {
        set_len(&mut bytes, 8, len);
        let (n, problems) = recover(&path, &bytes);
        assert_eq!(n, total(&spec()), "length {len}: {problems:?}");
        assert!(
            problems.iter().any(|p| p.contains("reading resumed at")),
            "{problems:?}"
        );
    }
}

#[test]
fn a_broken_length_in_the_first_chunk_is_read_by_the_chunk_index() {
    let dir = tempfile::tempdir().unwrap();
    let (path, mut bytes) = recording(dir.path());
    let first = chunks(&bytes)[0].chunk_start_offset;
    for len in [u64::MAX, bytes.len() as u64, 17] {
        set_len(&mut bytes, first, len);
        let (n, problems) = recover(&path, &bytes);
        assert_eq!(n, total(&spec()), "length {len}: {problems:?}");
        assert!(
            problems
                .iter()
                .any(|p| p.contains("located by the summary's chunk index")),
            "{problems:?}"
        );
    }
}

#[test]
fn a_broken_length_in_the_metadata_keeps_samples_and_config() {
    let dir = tempfile::tempdir().unwrap();
    let (path, mut bytes) = recording(dir.path());
    let meta = metadata(&bytes)[0].offset;
    set_len(&mut bytes, meta, u64::MAX / 3);
    std::fs::write(&path, &bytes).unwrap();
    let r = read_episodes_with_report(&path).unwrap();
    assert_eq!(check_recovered(&spec(), &r.episodes), Ok(total(&spec())));
    // The metadata index in the summary still locates the record.
    assert_eq!(
        r.report.metadata_value("us.config", "toml"),
        Some("[sim]\nseed = 7\n"),
        "{:?}",
        r.report.problems
    );
}

#[test]
fn a_bad_opcode_mid_file_loses_nothing_when_the_index_locates_the_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let (path, mut bytes) = recording(dir.path());
    let idx = chunks(&bytes);
    let c = &idx[idx.len() / 2];
    bytes[c.chunk_start_offset as usize] = 0x42;
    std::fs::write(&path, &bytes).unwrap();
    let r = read_episodes_with_report(&path).unwrap();
    assert_eq!(check_recovered(&spec(), &r.episodes), Ok(total(&spec())));
    assert_eq!(r.report.chunks_ok as usize, idx.len());
    let p = &r.report.problems[0];
    assert!(
        p.message.contains("opcode 0x42") && p.offset == c.chunk_start_offset,
        "{p:?}"
    );
}

#[test]
fn without_a_summary_a_scan_finds_the_next_intact_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u.mcap");
    common::write_unfinished(&path, &spec(), 16_384);
    let clean = std::fs::read(&path).unwrap();
    // The chunk offsets of the unfinished file: the same as when finished.
    let finished = dir.path().join("f.mcap");
    common::write(&finished, &spec(), 16_384);
    let idx = chunks(&std::fs::read(&finished).unwrap());
    assert_eq!(
        clean[..],
        std::fs::read(&finished).unwrap()[..clean.len()],
        "same data section"
    );

    // Header length broken: everything is in the chunks after it.
    let mut bytes = clean.clone();
    set_len(&mut bytes, 8, 1 << 40);
    let (n, problems) = recover(&path, &bytes);
    assert_eq!(n, total(&spec()), "{problems:?}");
    assert!(
        problems
            .iter()
            .any(|p| p.contains("the next chunk whose CRC matches")),
        "{problems:?}"
    );

    // A chunk's length broken: that chunk's samples are lost, no other.
    let mut bytes = clean.clone();
    let c = &idx[idx.len() / 2];
    set_len(&mut bytes, c.chunk_start_offset, 12_345_678);
    let (n, problems) = recover(&path, &bytes);
    assert!(
        n >= total(&spec()) - 5 && n < total(&spec()),
        "{n}: {problems:?}"
    );

    // The declarations chunk broken and no summary: nothing can be decoded.
    let mut bytes = clean;
    bytes[(idx[0].chunk_start_offset + idx[0].chunk_length / 2) as usize] ^= 1;
    let (n, problems) = recover(&path, &bytes);
    assert_eq!(n, 0, "{problems:?}");
}

#[test]
fn inspect_is_complete_only_when_every_crc_and_the_end_match() {
    let dir = tempfile::tempdir().unwrap();
    let (path, bytes) = recording(dir.path());
    assert_eq!(us_log::inspect(&path).unwrap().status, Status::Complete);
    let start = summary_start(&bytes) as usize;
    // Footer record (29 bytes) and end magic (8).
    let footer = bytes.len() - 37;
    let first = chunks(&bytes)[0].chunk_start_offset as usize;
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "a byte of the summary changed",
            {
                let mut b = bytes.clone();
                b[(start + footer) / 2] ^= 0x01;
                b
            },
            "summary CRC mismatch",
        ),
        (
            "the footer's summary offset start changed",
            {
                let mut b = bytes.clone();
                b[footer + 17] ^= 0x01;
                b
            },
            "summary CRC mismatch",
        ),
        (
            "garbage appended",
            [&bytes[..], b"trailing garbage"].concat(),
            "bytes follow the footer and end magic",
        ),
        (
            "end magic missing",
            bytes[..bytes.len() - 8].to_vec(),
            "expected the MCAP magic",
        ),
        (
            "end magic damaged",
            {
                let mut b = bytes.clone();
                let n = b.len();
                b[n - 3] ^= 0x20;
                b
            },
            "expected the MCAP magic",
        ),
        (
            // The header record's library string: covered by no chunk CRC.
            "a byte outside the chunks changed",
            {
                let mut b = bytes.clone();
                b[first - 3] ^= 0x01;
                b
            },
            "data section CRC mismatch",
        ),
    ];
    for (what, b, expected) in cases {
        std::fs::write(&path, &b).unwrap();
        let r = us_log::inspect(&path).unwrap();
        assert_eq!(r.status, Status::Partial, "{what}: {:?}", r.problems);
        assert_eq!(r.exit_code(), 2, "{what}");
        assert!(
            r.problems.iter().any(|p| p.message.contains(expected)),
            "{what}: expected {expected:?} in {:?}",
            r.problems
        );
        // The samples are all there all the same.
        let (n, _) = recover(&path, &b);
        assert_eq!(n, total(&spec()), "{what}");
    }
}

#[cfg(unix)]
#[test]
fn fifos_and_directories_are_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.mcap");
    let ok = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(ok.success());
    let f = fifo.clone();
    let err = within(10, "read_episodes on a FIFO", move || {
        us_log::read_episodes(&f).unwrap_err().to_string()
    });
    assert!(
        err.contains("pipe.mcap")
            && err.contains("is a FIFO")
            && err.contains("expected a regular file"),
        "{err}"
    );
    let f = fifo.clone();
    let err = within(10, "inspect on a FIFO", move || {
        us_log::inspect(&f).unwrap_err().to_string()
    });
    assert!(err.contains("expected a regular file"), "{err}");
    let d = dir.path().to_path_buf();
    let err = within(10, "inspect on a directory", move || {
        us_log::inspect(&d).unwrap_err().to_string()
    });
    assert!(
        err.contains("is a directory: expected a regular file"),
        "{err}"
    );
}

#[test]
fn a_cut_inside_the_first_episode_keeps_its_first_samples() {
    let dir = tempfile::tempdir().unwrap();
    // Incompressible 224x224 images (50 kB a sample) and the default 4 MiB
    // chunks: the first episode is 1.5 MB, one chunk before the fix.
    let spec = SyntheticSpec {
        episodes: 2,
        samples: 30,
        image_size: 224,
        with_quality: true,
        speckle: true,
    };
    let path = dir.path().join("big.mcap");
    us_log::synthetic::write_synthetic(
        &path,
        &spec,
        &us_log::synthetic::options(us_log::Compression::Zstd, 4 * 1024 * 1024),
    )
    .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut_path = dir.path().join("cut.mcap");
    let mut last = 0;
    let mut figures = Vec::new();
    for cut in [400_000usize, 700_000, 1_000_000, 1_300_000, 1_500_000] {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let r = read_episodes_with_report(&cut_path).unwrap();
        let n = check_recovered(&spec, &r.episodes).unwrap();
        figures.push((cut, n));
        assert!(
            n > 0 && n >= last,
            "cut at {cut}: {n} samples ({figures:?})"
        );
        last = n;
    }
    eprintln!("samples kept by a cut at (offset, samples): {figures:?}");
}
