//! The two stages tied together: while the consumer takes one batch of
//! chunks (`scanner`), the walk reads and decompresses the next (`walk`).

use std::io::BufReader;
use std::path::Path;

use super::file::{open_regular, read_full};
use super::pool::Pool;
use super::scanner::{Ready, Scanner};
use super::walk::RecordWalk;
use super::{ChannelInfo, ScanOptions, ScanReport};
use crate::LogError;

/// Scans `path`, decoding every message with `decode` (in parallel) and
/// handing the results to `consume` in file order, together with the
/// message's payload (so large fields can be copied straight from the
/// decompressed chunk into their final place).
///
/// The work is a two-stage pipeline: while `consume` takes one batch of
/// chunks, the next batch is read and decompressed on the other cores.
///
/// Errors only when nothing can be read at all (the file cannot be opened,
/// is not a regular file, or does not start with the MCAP magic); every
/// other kind of damage is listed in [`ScanReport::problems`] and reading
/// goes on where it can.
pub fn scan<T, D, C>(path: &Path, decode: D, consume: C) -> Result<ScanReport, LogError>
where
    T: Send,
    D: Fn(&ChannelInfo, u64, &[u8]) -> T + Sync,
    C: FnMut(&ChannelInfo, u64, &[u8], T) + Send,
{
    scan_with(path, ScanOptions::default(), decode, consume)
}

/// [`scan`] with options.
pub fn scan_with<T, D, C>(
    path: &Path,
    options: ScanOptions,
    decode: D,
    mut consume: C,
) -> Result<ScanReport, LogError>
where
    T: Send,
    D: Fn(&ChannelInfo, u64, &[u8]) -> T + Sync,
    C: FnMut(&ChannelInfo, u64, &[u8], T) + Send,
{
    let file = open_regular(path)?;
    let file_size = file.metadata().map_err(|e| LogError::io(path, e))?.len();
    let mut r = BufReader::with_capacity(1 << 20, file);
    let mut magic = [0u8; 8];
    let n = read_full(&mut r, &mut magic).map_err(|e| LogError::io(path, e))?;
    if n < magic.len() || magic != mcap::MAGIC {
        return Err(LogError::NotMcap(format!(
            "{}: not an MCAP file: the first 8 bytes are {:02x?}, expected the MCAP magic {:02x?}",
            path.display(),
            &magic[..n],
            mcap::MAGIC
        )));
    }
    let data_crc = options.verify_data_crc.then(|| {
        let mut h = crc32fast::Hasher::new();
        h.update(&magic);
        h
    });
    let start = magic.len() as u64;
    let mut walk = RecordWalk::new(r, path, file_size, start, data_crc);
    let mut s = Scanner::new(file_size);
    let pool = Pool::default();
    let mut ready: Option<Ready<T>> = None;
    loop {
        let (batch, ()) = rayon::join(
            || walk.next_batch(&pool),
            || {
                if let Some(b) = ready.take() {
                    s.consume(b, &mut consume, &pool);
                }
            },
        );
        let batch = batch.map_err(|e| LogError::io(path, e))?;
        s.report.problems.append(&mut walk.problems);
        // The start precedes every message chunk (the writer's layout): known before they are.
        if s.start_ns == 0 {
            s.start_ns = ScanReport::start_in(&walk.metadata).unwrap_or(0);
        }
        ready = Some(s.register(batch, &decode, &mut walk.tail));
        if walk.done {
            break;
        }
    }
    if let Some(b) = ready.take() {
        s.consume(b, &mut consume, &pool);
    }
    Ok(s.finish(walk))
}
