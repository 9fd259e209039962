//! The end of a finished file: footer, trailing magic and summary section,
//! read only when the forward walk of the reader breaks.
//!
//! The summary repeats every schema and channel and indexes every chunk, so
//! a file whose first chunk (the declarations) or a record header is
//! damaged can still be read whole: channels come from here and the walk
//! jumps to the next chunk the index names. Nothing here is used unless the
//! summary's CRC matches (or the writer left it at 0), because a damaged
//! channel record would hand messages to the wrong topic.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::{self, op};

use super::{ChannelInfo, Problem, ProblemKind};

/// Footer record and trailing magic: opcode, length, summary start, summary
/// offset start, summary CRC, magic.
pub(crate) const FOOTER_AND_MAGIC_LEN: u64 = 9 + 8 + 8 + 4 + 8;
/// A summary longer than this is not read (its start offset is damaged).
const MAX_SUMMARY_LEN: u64 = 1 << 30;

/// What the end of a file says, when it has a usable summary.
#[derive(Debug, Default)]
pub(crate) struct Tail {
    /// Channels by id, with their schema names.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Chunk start offset -> chunk record length (opcode and length field included).
    pub chunks: BTreeMap<u64, u64>,
    /// Metadata records: (offset, length, name), in file order.
    pub metadata: Vec<(u64, u64, String)>,
    /// Message count of the statistics record.
    pub message_count: Option<u64>,
}

/// The outcome of reading the end of a file.
#[derive(Debug, Default)]
pub(crate) struct TailRead {
    /// The file ends in a footer and the magic.
    pub has_footer: bool,
    /// The summary, when there is one and its CRC matches.
    pub tail: Option<Tail>,
    /// Why the summary is not used, when there is a footer but no usable summary.
    pub unusable: Option<Problem>,
}

/// Reads footer and summary of `path` (a regular file of `file_size` bytes).
/// Never fails: whatever cannot be read leaves the fields empty.
pub(crate) fn read_tail(path: &Path, file_size: u64) -> TailRead {
    let mut out = TailRead::default();
    let Ok(mut f) = File::open(path) else {
        return out;
    };
    let Some(footer_at) = file_size.checked_sub(FOOTER_AND_MAGIC_LEN) else {
        return out;
    };
    let mut end = [0u8; FOOTER_AND_MAGIC_LEN as usize];
    if read_at(&mut f, footer_at, &mut end).is_err()
        || end[29..] != mcap::MAGIC[..]
        || end[0] != op::FOOTER
        || end[1..9] != 20u64.to_le_bytes()
    {
        return out;
    }
    out.has_footer = true;
    let unusable = |kind, why: String| {
        Some(Problem {
            kind,
            offset: footer_at,
            message: format!("the summary section cannot be used: {why}"),
        })
    };
    let u64_at = |i: usize| u64::from_le_bytes(end[i..i + 8].try_into().expect("8 bytes"));
    let summary_start = u64_at(9);
    let stored_crc = u32::from_le_bytes(end[25..29].try_into().expect("4 bytes"));
    if summary_start == 0 {
        out.unusable = unusable(ProblemKind::SummaryMismatch, "the file has none".into());
        return out;
    }
    if summary_start < 8
        || summary_start >= footer_at
        || footer_at - summary_start > MAX_SUMMARY_LEN
    {
        out.unusable = unusable(
            ProblemKind::SummaryMismatch,
            format!("the footer's summary start {summary_start} is not inside the file"),
        );
        return out;
    }
    // The summary CRC covers the summary and the footer up to the CRC field.
    let mut buf = vec![0u8; (footer_at + 25 - summary_start) as usize];
    if read_at(&mut f, summary_start, &mut buf).is_err() {
        return out;
    }
    let computed = crc32fast::hash(&buf);
    if stored_crc != 0 && computed != stored_crc {
        out.unusable = unusable(
            ProblemKind::SummaryCrcMismatch,
            format!("summary CRC mismatch (stored {stored_crc:08x}, computed {computed:08x})"),
        );
        return out;
    }
    out.tail = parse_summary(&buf[..(footer_at - summary_start) as usize]);
    if out.tail.is_none() {
        out.unusable = unusable(ProblemKind::SummaryMismatch, "it does not parse".into());
    }
    out
}

/// Parses the records of a summary section (CRC already checked).
fn parse_summary(mut b: &[u8]) -> Option<Tail> {
    let mut tail = Tail::default();
    let mut schemas: BTreeMap<u16, (String, String)> = BTreeMap::new();
    let mut channels = Vec::new();
    while !b.is_empty() {
        let head = b.get(..9)?;
        let opcode = head[0];
        let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
        let body = b.get(9..9usize.checked_add(len)?)?;
        b = &b[9 + len..];
        match mcap::parse_record(opcode, body).ok()? {
            records::Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            records::Record::Channel(c) => channels.push(c),
            records::Record::ChunkIndex(ci) => {
                tail.chunks.insert(ci.chunk_start_offset, ci.chunk_length);
            }
            records::Record::MetadataIndex(m) => tail.metadata.push((m.offset, m.length, m.name)),
            records::Record::Statistics(s) => tail.message_count = Some(s.message_count),
            _ => {}
        }
    }
    for c in channels {
        let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
        tail.channels.insert(c.id, ChannelInfo::declared(c, schema));
    }
    Some(tail)
}

/// Reads exactly `buf.len()` bytes at `offset`.
pub(crate) fn read_at(f: &mut File, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
    f.seek(SeekFrom::Start(offset))?;
    f.read_exact(buf)
}

/// Reads the metadata record of `len` bytes at `offset` (located by the summary).
pub(crate) fn read_metadata(
    path: &Path,
    offset: u64,
    len: u64,
) -> Option<(String, BTreeMap<String, String>)> {
    let mut f = File::open(path).ok()?;
    if !(9..MAX_SUMMARY_LEN).contains(&len) {
        return None;
    }
    let mut buf = vec![0u8; len as usize];
    read_at(&mut f, offset, &mut buf).ok()?;
    // The record's own length field may be what is damaged: the index's
    // length (under the summary CRC) is used instead.
    if buf[0] != op::METADATA {
        return None;
    }
    match mcap::parse_record(op::METADATA, &buf[9..]).ok()? {
        records::Record::Metadata(m) => Some((m.name, m.metadata)),
        _ => None,
    }
}
