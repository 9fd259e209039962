//! Helpers of the damage tests: small recordings, their layout, and the
//! check that whatever a damaged file gives back is exactly what was written.
#![allow(dead_code)] // each test binary uses the part it needs

use std::path::Path;

use us_log::synthetic::{self, SyntheticSpec};
use us_log::EpisodeData;

/// Offsets and lengths of every chunk (the first holds schemas and
/// channels), from the official reader's summary.
pub fn chunks(bytes: &[u8]) -> Vec<mcap::records::ChunkIndex> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("a summary");
    summary.chunk_indexes.clone()
}

/// Offset and length of every metadata record, from the official reader's summary.
pub fn metadata(bytes: &[u8]) -> Vec<mcap::records::MetadataIndex> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("a summary");
    summary.metadata_indexes.clone()
}

/// Offset where the summary section starts, from the footer.
pub fn summary_start(bytes: &[u8]) -> u64 {
    mcap::read::footer(bytes).unwrap().summary_start
}

/// `(episode, sample)` of a synthetic sample from its time, if it is one.
pub fn sample_of_time(spec: &SyntheticSpec, t: u64) -> Option<(u32, u32)> {
    let k = t / synthetic::SAMPLE_PERIOD_NS;
    let per = u64::from(spec.samples) + 2;
    let (e, i) = (k / per, k % per);
    (t % synthetic::SAMPLE_PERIOD_NS == 0
        && e < u64::from(spec.episodes)
        && (1..=u64::from(spec.samples)).contains(&i))
    .then(|| (e as u32, i as u32 - 1))
}

/// Checks that every sample of `episodes` is bit-identical to the one
/// written (identified by its time, whatever episode it landed in) and that
/// none comes twice; returns how many there are.
pub fn check_recovered(spec: &SyntheticSpec, episodes: &[EpisodeData]) -> Result<usize, String> {
    let mut seen = std::collections::BTreeSet::new();
    for ep in episodes {
        let px = (ep.width * ep.height) as usize;
        for j in 0..ep.n {
            let t = ep.time_ns[j];
            let (e, i) = sample_of_time(spec, t)
                .ok_or_else(|| format!("a sample at t={t} ns that was never written"))?;
            if !seen.insert(t) {
                return Err(format!("sample e{e} s{i} recovered twice"));
            }
            let s = synthetic::sample(spec, e, i);
            let same = ep.images[j * px..(j + 1) * px] == s.image[..]
                && ep.position[j * 3..j * 3 + 3] == s.sample.position
                && ep.orientation[j * 4..j * 4 + 4] == s.sample.orientation
                && ep.wrench[j * 6..j * 6 + 6] == s.sample.wrench
                && ep.action[j * 7..j * 7 + 7] == s.action.action
                && ep.action_executed[j] == s.action.executed
                && ep.joints[j * 6..j * 6 + 6] == s.sample.joints
                && ep.joint_velocities[j * 6..j * 6 + 6] == s.sample.joint_velocities
                && ep.label[j] == s.sample.label.acceptable
                && ep.label_distance_m[j].to_bits() == s.sample.label.distance_m.to_bits()
                && ep.label_angle_rad[j].to_bits() == s.sample.label.angle_rad.to_bits()
                && ep.label_centroid_offset_mm[j].to_bits()
                    == s.sample.label.centroid_offset_mm.to_bits()
                && s.quality.map_or(ep.quality[j].is_nan(), |q| {
                    ep.quality[j].to_bits() == q.to_bits()
                });
            if !same || (ep.width, ep.height) != (s.size, s.size) {
                return Err(format!(
                    "sample e{e} s{i} (t={t} ns, in episode {}) differs from what was written",
                    ep.index
                ));
            }
        }
    }
    Ok(seen.len())
}

/// Writes the synthetic recording of `spec` with chunks of `chunk_size` bytes.
pub fn write(path: &Path, spec: &SyntheticSpec, chunk_size: u64) {
    synthetic::write_synthetic(
        path,
        spec,
        &synthetic::options(us_log::Compression::Zstd, chunk_size),
    )
    .unwrap();
}

/// Writes the recording of `spec` and leaves it unfinished (no summary, no
/// footer), as a recorder that crashed after its last flush.
pub fn write_unfinished(path: &Path, spec: &SyntheticSpec, chunk_size: u64) {
    let options = synthetic::options(us_log::Compression::Zstd, chunk_size);
    let mut w = us_log::LogWriter::create(path, &options).unwrap();
    synthetic::write_episodes(&mut w, spec, true).unwrap();
    w.flush().unwrap();
    std::mem::forget(w);
}

/// Runs `f` on another thread and fails if it takes longer than `secs`
/// (a read that blocks, e.g. on a FIFO, fails the test instead of hanging it).
pub fn within<T: Send + 'static>(
    secs: u64,
    what: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(secs))
        .unwrap_or_else(|_| panic!("{what} did not return within {secs} s"))
}
