//! A recovering, chunk-parallel scanner of MCAP files.
//!
//! The scanner walks the top-level records itself instead of trusting the
//! summary, so it reads files that were never finished (no footer: the
//! writer crashed or was killed), files truncated in the middle of a record,
//! and files with damaged chunks: a chunk whose CRC or compression stream is
//! broken is reported by offset and skipped, and reading goes on with the
//! next record.
//!
//! When the walk itself breaks (a damaged opcode or length: nothing after it
//! can be located by walking), it resumes at the next chunk, which the
//! summary's chunk index names (`tail`) or, in a file without a
//! usable summary, a forward scan finds (`resync`). Messages whose
//! channel was declared in a lost chunk take their channel from the
//! summary. Only chunks whose CRC matches give messages, so whatever is
//! handed over is what was written. These fallbacks cost nothing until
//! something is damaged.
//!
//! Chunks are decompressed and their messages decoded on all cores (rayon),
//! then handed to the consumer in file order; while the consumer takes one
//! batch of chunks, the next is read and decompressed ([`scan`]).
//!
//! The files, one idea each:
//!
//! - `report`: what a scan hands back besides the messages (channels, problems, options).
//! - `file`: opening a recording (regular files only) and reading it whole.
//! - `chunk`: one chunk decompressed, its CRC checked, its records listed in place.
//! - `walk`: the first stage, the walk over the top-level records and its recovery.
//! - `tail`, `resync`: where the walk resumes after damage (summary, or a forward scan).
//! - `pool`: the buffers both stages recycle.
//! - `scanner`: the second stage, declarations, counts, the ordered hand-over, the report.
//! - `pipeline`: [`scan`] and [`scan_with`], the two stages overlapped.

mod chunk;
mod file;
mod pipeline;
mod pool;
mod report;
mod resync;
mod scanner;
mod tail;
mod walk;

pub use file::open_regular;
pub use pipeline::{scan, scan_with};
pub use report::{ChannelInfo, Problem, ProblemKind, ScanOptions, ScanReport};

/// Largest record the scanner accepts, bytes; a longer length field means the header is damaged.
const MAX_RECORD_LEN: u64 = 1 << 32;
/// Chunks per batch of the pipeline: one batch is consumed while the next
/// is decompressed, so batches are small (overlap) but give every core a
/// chunk or two (balance). Memory stays at a few chunk sizes.
const BATCH_CHUNKS: usize = 4;
