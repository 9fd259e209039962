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
//! summary's chunk index names (module `tail`) or, in a file without a
//! usable summary, a forward scan finds (module `resync`). Messages whose
//! channel was declared in a lost chunk take their channel from the
//! summary. Only chunks whose CRC matches give messages, so whatever is
//! handed over is what was written. These fallbacks cost nothing until
//! something is damaged.
//!
//! Chunks are decompressed and their messages decoded on all cores (rayon),
//! then handed to the consumer in file order; while the consumer takes one
//! batch of chunks, the next is read and decompressed ([`scan`]).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use mcap::records::{self, op};
use rayon::prelude::*;
use serde::Serialize;

use crate::tail::{self, TailRead};
use crate::LogError;

/// Largest record the scanner accepts, bytes; a longer length field means the header is damaged.
pub(crate) const MAX_RECORD_LEN: u64 = 1 << 32;
/// Chunks up to this uncompressed size are decompressed into a buffer
/// reserved up front (fast); a larger stated size, which only a damaged
/// header gives in `us` files, grows the buffer as data actually comes.
const BULK_DECOMPRESS_MAX: usize = 256 << 20;
/// Chunks per batch of the pipeline: one batch is consumed while the next
/// is decompressed, so batches are small (overlap) but give every core a
/// chunk or two (balance). Memory stays at a few chunk sizes.
const BATCH_CHUNKS: usize = 4;

/// A channel as declared in the file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name (empty when the channel has none).
    pub schema_name: String,
    /// Schema encoding.
    pub schema_encoding: String,
    /// Message encoding.
    pub message_encoding: String,
}

/// What kind of damage a [`Problem`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProblemKind {
    /// The file has no footer: the writer never called finish (crash or kill).
    NoFooter,
    /// The file ends inside a record.
    Truncated,
    /// A chunk's CRC does not match its content.
    CrcMismatch,
    /// A chunk could not be decompressed or its records parsed.
    BadChunk,
    /// A record header (opcode or length) is invalid; nothing after it can be read.
    BadRecord,
    /// A message refers to a channel that was never declared (its chunk was lost).
    UnknownChannel,
    /// A message's payload does not parse as its schema.
    BadMessage,
    /// The summary disagrees with what was read.
    SummaryMismatch,
    /// The data section's CRC (in the data end record) does not match the file.
    DataCrcMismatch,
    /// The summary section's CRC (in the footer) does not match the file.
    SummaryCrcMismatch,
    /// The footer is not followed by the MCAP magic.
    BadEndMagic,
    /// Bytes follow the footer and its magic.
    TrailingBytes,
}

/// One thing wrong with a file, located by byte offset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Problem {
    /// Category.
    pub kind: ProblemKind,
    /// Byte offset of the record concerned (or of the end of the file).
    pub offset: u64,
    /// What is wrong, in words.
    pub message: String,
}

/// What a scan found, besides the messages it handed over.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ScanReport {
    /// File size, bytes.
    pub file_size: u64,
    /// MCAP header profile.
    pub profile: String,
    /// MCAP header library.
    pub library: String,
    /// A footer was found (the writer finished the file).
    pub has_footer: bool,
    /// Chunks read whole.
    pub chunks_ok: u64,
    /// Chunks that were damaged and skipped.
    pub chunks_bad: u64,
    /// Good chunks per compression (`""` = none).
    pub compression: BTreeMap<String, u64>,
    /// Compressed bytes of good chunks.
    pub compressed_bytes: u64,
    /// Uncompressed bytes of good chunks.
    pub uncompressed_bytes: u64,
    /// Messages handed to the consumer.
    pub messages: u64,
    /// The recording's wall-clock start, ns since the Unix epoch (metadata `us.recording`;
    /// `None` in files written before it was recorded, whose log times are sim times).
    pub recording_start_ns: Option<u64>,
    /// Earliest message sim time (log time minus the recording start), ns.
    pub first_time_ns: Option<u64>,
    /// Latest message sim time, ns.
    pub last_time_ns: Option<u64>,
    /// Channels by id.
    pub channels: BTreeMap<u16, ChannelInfo>,
    /// Metadata records (name -> key -> value), in file order.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Message count stated by the summary's statistics, if the file has one.
    pub summary_message_count: Option<u64>,
    /// Everything found wrong.
    pub problems: Vec<Problem>,
}

impl ScanReport {
    /// Metadata value `key` of the first metadata record called `name`.
    pub fn metadata_value(&self, name: &str, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .and_then(|(_, m)| m.get(key))
            .map(String::as_str)
    }

    /// The recording start a metadata list records (`us.recording` / `start_time_ns`).
    pub(crate) fn start_in(metadata: &[(String, BTreeMap<String, String>)]) -> Option<u64> {
        metadata
            .iter()
            .find(|(n, _)| n == crate::schemas::RECORDING_METADATA_NAME)
            .and_then(|(_, m)| m.get(crate::schemas::RECORDING_START_KEY))
            .and_then(|v| v.parse().ok())
    }

    /// Complete: a footer and nothing wrong.
    pub fn is_complete(&self) -> bool {
        self.has_footer && self.problems.is_empty()
    }

    /// A one-line account of what was recovered, for error messages.
    pub fn recovered_summary(&self) -> String {
        let upto = match self.last_time_ns {
            Some(t) => format!(" up to t={:.3} s", t as f64 * 1e-9),
            None => String::new(),
        };
        format!(
            "recovered {} chunks ({} damaged), {} messages{upto}",
            self.chunks_ok, self.chunks_bad, self.messages
        )
    }
}

/// A record taken out of a chunk (or from the top level).
enum Rec {
    Schema {
        id: u16,
        name: String,
        encoding: String,
    },
    Channel(records::Channel),
    Message {
        channel_id: u16,
        log_time: u64,
        /// Payload, as a range of the decoded chunk's buffer.
        data: std::ops::Range<usize>,
    },
}

/// A unit of work of one batch, in file order.
enum Item {
    Chunk { offset: u64, body: Vec<u8> },
    Loose(DecodedChunk),
}

/// A decoded chunk: its uncompressed bytes and the records in them.
pub(crate) struct DecodedChunk {
    buf: Vec<u8>,
    records: Vec<Rec>,
    compression: String,
    compressed: u64,
    uncompressed: u64,
}

fn opcode_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "private",
    }
}

thread_local! {
    /// One zstd decompression context per thread, reused for every chunk.
    static ZSTD: std::cell::RefCell<Option<zstd::bulk::Decompressor<'static>>> =
        const { std::cell::RefCell::new(None) };
}

/// Decompresses a chunk's records in one piece into `out` (a recycled
/// buffer: its pages are mapped already, so big chunks cost no page faults).
fn decompress(
    header: &records::ChunkHeader,
    data: &[u8],
    mut out: Vec<u8>,
) -> Result<Vec<u8>, String> {
    let n = usize::try_from(header.uncompressed_size)
        .ok()
        .filter(|&n| n as u64 <= MAX_RECORD_LEN)
        .ok_or_else(|| {
            format!(
                "uncompressed size {} is implausible",
                header.uncompressed_size
            )
        })?;
    out.clear();
    match header.compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" if n > BULK_DECOMPRESS_MAX => {
            zstd::stream::read::Decoder::new(data)
                .and_then(|d| d.take(n as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("damaged zstd data: {e}"))?;
        }
        "zstd" => {
            out.reserve(n);
            ZSTD.with(|z| {
                let mut z = z.borrow_mut();
                if z.is_none() {
                    *z = Some(zstd::bulk::Decompressor::new()?);
                }
                let z = z.as_mut().expect("set above");
                z.decompress_to_buffer(data, &mut out)
            })
            .map_err(|e| format!("damaged zstd data: {e}"))?;
        }
        "lz4" => {
            out.reserve(n.min(BULK_DECOMPRESS_MAX));
            lz4::Decoder::new(data)
                .and_then(|d| d.take(n as u64 + 1).read_to_end(&mut out))
                .map_err(|e| format!("damaged lz4 data: {e}"))?;
        }
        other => {
            return Err(format!(
                "unsupported compression {other:?}: expected \"zstd\", \"lz4\" or none"
            ))
        }
    }
    if out.len() != n {
        return Err(format!(
            "decompressed to {} bytes, the chunk header says {n}",
            out.len()
        ));
    }
    Ok(out)
}

/// Fixed part of a message record: channel id, sequence, log time, publish time.
const MESSAGE_HEADER_LEN: usize = 2 + 4 + 8 + 8;

/// Decompresses a chunk record body (at file `offset`), checks its CRC and
/// lists its records.
pub(crate) fn decode_chunk(
    offset: u64,
    body: &[u8],
    buf: Vec<u8>,
) -> Result<DecodedChunk, Problem> {
    let bad = |kind, message: String| Problem {
        kind,
        offset,
        message: format!("chunk at offset {offset}: {message}"),
    };
    let (header, data) = match mcap::parse_record(op::CHUNK, body) {
        Ok(records::Record::Chunk { header, data }) => (header, data),
        Ok(_) => unreachable!("parse_record(CHUNK) yields a chunk"),
        Err(e) => return Err(bad(ProblemKind::BadChunk, format!("malformed header: {e}"))),
    };
    let buf = decompress(&header, &data, buf).map_err(|m| bad(ProblemKind::BadChunk, m))?;
    if header.uncompressed_crc != 0 {
        let calculated = crc32fast::hash(&buf);
        if calculated != header.uncompressed_crc {
            return Err(bad(
                ProblemKind::CrcMismatch,
                format!(
                    "CRC mismatch (stored {:08x}, computed {calculated:08x})",
                    header.uncompressed_crc
                ),
            ));
        }
    }
    // Records are walked in place: message payloads stay in `buf` (no copy).
    let mut out = Vec::new();
    let mut at = 0usize;
    while at < buf.len() {
        let Some(head) = buf.get(at..at + 9) else {
            return Err(bad(
                ProblemKind::BadChunk,
                format!("record header at byte {at} of the chunk runs past its end"),
            ));
        };
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        let start = at + 9;
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| start.checked_add(l))
            .filter(|&e| e <= buf.len())
            .ok_or_else(|| {
                bad(
                    ProblemKind::BadChunk,
                    format!("record at byte {at} of the chunk declares {len} bytes, past its end"),
                )
            })?;
        let rec = &buf[start..end];
        match opcode {
            op::MESSAGE => {
                if rec.len() < MESSAGE_HEADER_LEN {
                    return Err(bad(
                        ProblemKind::BadChunk,
                        format!(
                            "message at byte {at} of the chunk is {} bytes long",
                            rec.len()
                        ),
                    ));
                }
                out.push(Rec::Message {
                    channel_id: u16::from_le_bytes([rec[0], rec[1]]),
                    log_time: u64::from_le_bytes(rec[6..14].try_into().expect("8 bytes")),
                    data: start + MESSAGE_HEADER_LEN..end,
                });
            }
            op::SCHEMA | op::CHANNEL => match mcap::parse_record(opcode, rec) {
                Ok(records::Record::Schema { header, .. }) => out.push(Rec::Schema {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                }),
                Ok(records::Record::Channel(c)) => out.push(Rec::Channel(c)),
                Ok(_) => {}
                Err(e) => {
                    return Err(bad(
                        ProblemKind::BadChunk,
                        format!(
                            "{} at byte {at} of the chunk does not parse: {e}",
                            opcode_name(opcode)
                        ),
                    ))
                }
            },
            _ => {}
        }
        at = end;
    }
    Ok(DecodedChunk {
        buf,
        records: out,
        compression: header.compression,
        compressed: header.compressed_size,
        uncompressed: header.uncompressed_size,
    })
}

impl DecodedChunk {
    /// No records (the loose records before any arrive).
    fn empty() -> Self {
        Self {
            buf: Vec::new(),
            records: Vec::new(),
            compression: String::new(),
            compressed: 0,
            uncompressed: 0,
        }
    }

    /// Moves the records out, leaving an empty batch of loose records.
    fn take(&mut self) -> Self {
        std::mem::replace(self, Self::empty())
    }
}

/// Reads exactly `buf.len()` bytes or as many as the file still has.
fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Buffers of decompressed chunks and of record bodies, recycled: both
/// stages of the pipeline take and return them.
#[derive(Default)]
struct Pool(Mutex<Vec<Vec<u8>>>);

impl Pool {
    /// An empty buffer, recycled when one is free.
    fn take(&self) -> Vec<u8> {
        self.0
            .lock()
            .map(|mut p| p.pop())
            .ok()
            .flatten()
            .unwrap_or_default()
    }

    fn give(&self, mut b: Vec<u8>) {
        if b.capacity() == 0 {
            return;
        }
        if let Ok(mut p) = self.0.lock() {
            // Bounded: two batches of chunks and bodies in flight, plus the loose records.
            if p.len() < 4 * BATCH_CHUNKS + 2 {
                b.clear();
                p.push(b);
            }
        }
    }
}

/// The first stage: walks the top-level records of the file in order and
/// hands out batches of chunks (decompressed in parallel), keeping what the
/// records outside chunks say.
struct RecordWalk {
    r: BufReader<File>,
    file_size: u64,
    offset: u64,
    in_summary: bool,
    /// Reading is over (end of file, footer, or damage nothing follows).
    done: bool,
    /// Schemas, channels and messages outside chunks since the last chunk.
    loose: DecodedChunk,
    profile: String,
    library: String,
    has_footer: bool,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    summary_message_count: Option<u64>,
    /// Damage found while walking, not yet reported.
    problems: Vec<Problem>,
    /// No damage has made the walk jump yet: records outside chunks (which
    /// carry no CRC of their own) are trusted only while this holds.
    in_sync: bool,
    /// End of the last chunk handed out (or of the magic): a resync looks
    /// for chunks from here, so none skipped by a bogus length is missed.
    last_chunk_end: u64,
    /// A byte scan found a chunk here; the next one starts past it.
    scan_floor: u64,
    /// CRC of the data section so far (only when asked for and in sync).
    data_crc: Option<crc32fast::Hasher>,
    /// The data section CRC did not match (reported unless chunks already were).
    data_crc_problem: Option<Problem>,
    /// CRC of the summary section so far (from the data end record on).
    summary_crc: Option<crc32fast::Hasher>,
    /// Where the summary section began (just after the data end record).
    summary_begin: Option<u64>,
    /// The file's footer and summary, read only once something is damaged.
    tail: TailSlot,
}

/// Footer and summary of the file, read on first use.
pub(crate) struct TailSlot {
    path: PathBuf,
    file_size: u64,
    read: Option<TailRead>,
    /// Why the summary is unusable has been reported.
    reported_unusable: bool,
}

impl TailSlot {
    /// The end of the file, read now if it has not been yet.
    fn get(&mut self) -> &TailRead {
        let (path, size) = (&self.path, self.file_size);
        self.read.get_or_insert_with(|| tail::read_tail(path, size))
    }
}

/// One decoded unit of a batch, in file order: a chunk (`offset`) or the
/// loose records before it (`None`).
type Decoded = (Option<u64>, Result<DecodedChunk, Problem>);

/// Why a record broke the walk: the problem, and the words its message
/// ends with when no chunk follows the damage.
struct Break {
    problem: Problem,
    /// Appended when no chunk follows the damage.
    if_final: &'static str,
}

impl RecordWalk {
    /// Reads up to [`BATCH_CHUNKS`] chunks and the records between them, then
    /// decompresses the chunks on all cores.
    fn next_batch(&mut self, pool: &Pool) -> Result<Vec<Decoded>, std::io::Error> {
        let mut items: Vec<Item> = Vec::new();
        let mut chunks = 0;
        while !self.done && chunks < BATCH_CHUNKS {
            chunks += usize::from(self.next_record(pool, &mut items)?);
        }
        if self.done && !self.loose.records.is_empty() {
            items.push(Item::Loose(self.loose.take()));
        }
        let inputs: Vec<(Item, Vec<u8>)> = items
            .into_iter()
            .map(|item| {
                let buf = match item {
                    Item::Chunk { .. } => pool.take(),
                    Item::Loose(_) => Vec::new(),
                };
                (item, buf)
            })
            .collect();
        Ok(inputs
            .into_par_iter()
            .map(|(item, buf)| match item {
                Item::Chunk { offset, body } => {
                    let d = decode_chunk(offset, &body, buf);
                    pool.give(body);
                    (Some(offset), d)
                }
                Item::Loose(d) => (None, Ok(d)),
            })
            .collect())
    }

    /// Reads one top-level record: a chunk goes to `items` (after the loose
    /// records before it, if any), anything else is taken in. True when a
    /// chunk was handed out.
    fn next_record(&mut self, pool: &Pool, items: &mut Vec<Item>) -> Result<bool, std::io::Error> {
        let offset = self.offset;
        let mut head = [0u8; 9];
        let n = read_full(&mut self.r, &mut head)?;
        if n == 0 {
            self.done = true;
            return Ok(false);
        }
        if n < head.len() {
            let problem = Problem {
                kind: ProblemKind::Truncated,
                offset,
                message: format!(
                    "file ends at offset {} inside a record header ({n} of 9 bytes)",
                    offset + n as u64
                ),
            };
            return self.resync(
                pool,
                items,
                Break {
                    problem,
                    if_final: "",
                },
            );
        }
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        let remaining = self.file_size.saturating_sub(offset + 9);
        if opcode == 0 || (0x10..0x80).contains(&opcode) || len > MAX_RECORD_LEN {
            let problem = Problem {
                kind: ProblemKind::BadRecord,
                offset,
                message: format!(
                    "record at offset {offset}: invalid header (opcode {opcode:#04x}, length {len}): \
                     the file is damaged here"
                ),
            };
            let if_final = " and nothing after it can be located";
            return self.resync(pool, items, Break { problem, if_final });
        }
        if len > remaining {
            let problem = Problem {
                kind: ProblemKind::Truncated,
                offset,
                message: format!(
                    "{} at offset {offset} declares {len} bytes but the file ends after {remaining}",
                    opcode_name(opcode)
                ),
            };
            let if_final = ": the file was cut while this record was written";
            return self.resync(pool, items, Break { problem, if_final });
        }
        let mut body = pool.take();
        // `len <= remaining` (checked above), so this reads the whole record.
        (&mut self.r).take(len).read_to_end(&mut body)?;
        if body.len() as u64 != len {
            let problem = Problem {
                kind: ProblemKind::Truncated,
                offset,
                message: format!(
                    "{} at offset {offset}: the file ended after {} of its {len} bytes",
                    opcode_name(opcode),
                    body.len()
                ),
            };
            pool.give(body);
            return self.resync(
                pool,
                items,
                Break {
                    problem,
                    if_final: "",
                },
            );
        }
        if let Err(why) = check_structure(opcode, &body) {
            pool.give(body);
            let problem = Problem {
                kind: ProblemKind::BadRecord,
                offset,
                message: format!(
                    "{} at offset {offset}: {why}: the file is damaged here",
                    opcode_name(opcode)
                ),
            };
            let if_final = " and nothing after it can be located";
            return self.resync(pool, items, Break { problem, if_final });
        }
        self.offset += 9 + len;
        self.hash(opcode, &head, &body);
        match opcode {
            op::CHUNK if !self.in_summary => {
                if !self.loose.records.is_empty() {
                    items.push(Item::Loose(self.loose.take()));
                }
                self.last_chunk_end = self.offset;
                items.push(Item::Chunk { offset, body });
                return Ok(true);
            }
            op::DATA_END => {
                if let Some(h) = self.data_crc.take() {
                    let computed = h.finalize();
                    let stored = u32::from_le_bytes(body[..4].try_into().expect("4 bytes"));
                    if stored != 0 && stored != computed {
                        self.data_crc_problem = Some(Problem {
                            kind: ProblemKind::DataCrcMismatch,
                            offset,
                            message: format!(
                                "data section CRC mismatch (data end record at offset {offset}: \
                                 stored {stored:08x}, computed {computed:08x}): \
                                 bytes outside the chunks were changed"
                            ),
                        });
                    }
                }
                self.in_summary = true;
                self.summary_begin = Some(self.offset);
                self.summary_crc = Some(crc32fast::Hasher::new());
            }
            op::FOOTER => {
                self.has_footer = true;
                self.done = true;
                self.check_footer(offset, &body)?;
            }
            op::HEADER | op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA | op::STATISTICS => {
                if let Err(message) = self.take_in(opcode, offset, &body) {
                    pool.give(body);
                    let problem = Problem {
                        kind: ProblemKind::BadRecord,
                        offset,
                        message,
                    };
                    let if_final = "; nothing after it can be located";
                    return self.resync(pool, items, Break { problem, if_final });
                }
            }
            _ => {}
        }
        pool.give(body);
        Ok(false)
    }

    /// Adds a record to the CRC of the section it is in (the data end
    /// record itself is in neither).
    fn hash(&mut self, opcode: u8, head: &[u8], body: &[u8]) {
        if opcode == op::DATA_END {
            return;
        }
        let h = if self.in_summary {
            self.summary_crc.as_mut()
        } else {
            self.data_crc.as_mut()
        };
        if let Some(h) = h {
            h.update(head);
            // The footer's CRC covers the footer itself up to the CRC field.
            let n = if opcode == op::FOOTER { 16 } else { body.len() };
            h.update(&body[..n.min(body.len())]);
        }
    }

    /// Checks the summary CRC, the summary start, the end magic and that nothing follows.
    fn check_footer(&mut self, offset: u64, body: &[u8]) -> std::io::Result<()> {
        let summary_start = u64::from_le_bytes(body[..8].try_into().expect("8 bytes"));
        let stored = u32::from_le_bytes(body[16..20].try_into().expect("4 bytes"));
        match (self.summary_crc.take(), self.summary_begin) {
            (Some(h), Some(begin)) => {
                let computed = h.finalize();
                if stored != 0 && stored != computed {
                    self.problems.push(Problem {
                        kind: ProblemKind::SummaryCrcMismatch,
                        offset,
                        message: format!(
                            "summary CRC mismatch (footer at offset {offset}: stored {stored:08x}, \
                             computed {computed:08x}): the summary section was changed"
                        ),
                    });
                }
                if summary_start != 0 && summary_start != begin {
                    self.problems.push(Problem {
                        kind: ProblemKind::SummaryMismatch,
                        offset,
                        message: format!(
                            "the footer says the summary starts at offset {summary_start}, \
                             but it starts at {begin}, after the data end record"
                        ),
                    });
                }
            }
            _ => self.problems.push(Problem {
                kind: ProblemKind::SummaryMismatch,
                offset,
                message: format!(
                    "footer at offset {offset} without a data end record before it: \
                     the data section's end was damaged"
                ),
            }),
        }
        let at = self.offset;
        let mut magic = [0u8; 8];
        let n = read_full(&mut self.r, &mut magic)?;
        if magic[..n] != mcap::MAGIC[..] || n < magic.len() {
            self.problems.push(Problem {
                kind: ProblemKind::BadEndMagic,
                offset: at,
                message: format!(
                    "the footer is followed by {:02x?} at offset {at}: expected the MCAP magic {:02x?}",
                    &magic[..n],
                    mcap::MAGIC
                ),
            });
            return Ok(());
        }
        let end = at + magic.len() as u64;
        if end != self.file_size {
            self.problems.push(Problem {
                kind: ProblemKind::TrailingBytes,
                offset: end,
                message: format!(
                    "{} bytes follow the footer and end magic (offset {end}): expected the file to end there",
                    self.file_size.saturating_sub(end)
                ),
            });
        }
        Ok(())
    }

    /// Resumes after damage at the next chunk: the one the summary's chunk
    /// index names after the last chunk handed out, or else the next one a
    /// forward scan finds whose CRC matches. Stops when there is none. True
    /// when a chunk was handed out.
    fn resync(
        &mut self,
        pool: &Pool,
        items: &mut Vec<Item>,
        b: Break,
    ) -> Result<bool, std::io::Error> {
        let Break {
            mut problem,
            if_final,
        } = b;
        // Nothing outside chunks can be trusted from here on, nor the CRC of the whole.
        self.in_sync = false;
        self.data_crc = None;
        let from = self.last_chunk_end.max(self.scan_floor);
        let file_size = self.file_size;
        let reported = std::mem::replace(&mut self.tail.reported_unusable, true);
        let tail = self.tail.get();
        // Why the summary cannot help, once: it may be what is damaged.
        if let (Some(p), false) = (&tail.unusable, reported) {
            self.problems.push(p.clone());
        }
        let index = tail.tail.as_ref().map(|t| {
            t.chunks
                .range(from..)
                .map(|(&s, &l)| (s, l))
                .find(|&(s, l)| {
                    l > 9 && l - 9 <= MAX_RECORD_LEN && s.saturating_add(l) <= file_size
                })
        });
        if let Some(next) = index {
            let Some((start, len)) = next else {
                problem.message.push_str(if_final);
                self.stop(problem);
                return Ok(false);
            };
            problem.message.push_str(&format!(
                "; reading resumed at the chunk at offset {start}, located by the summary's chunk index"
            ));
            self.problems.push(problem);
            // The chunk's CRC checks what the index points at.
            self.r.seek(SeekFrom::Start(start + 9))?;
            let mut body = pool.take();
            (&mut self.r).take(len - 9).read_to_end(&mut body)?;
            if !self.loose.records.is_empty() {
                items.push(Item::Loose(self.loose.take()));
            }
            self.offset = start + len;
            self.last_chunk_end = self.offset;
            items.push(Item::Chunk {
                offset: start,
                body,
            });
            return Ok(true);
        }
        let found = crate::resync::find_chunk(self.r.get_mut(), from, file_size)?;
        match found {
            Some(start) => {
                problem.message.push_str(&format!(
                    "; reading resumed at offset {start}, the next chunk whose CRC matches"
                ));
                self.problems.push(problem);
                self.r.seek(SeekFrom::Start(start))?;
                self.offset = start;
                self.scan_floor = start + 1;
            }
            None => {
                problem.message.push_str(if_final);
                self.stop(problem);
            }
        }
        Ok(false)
    }

    /// Ends the walk at damage nothing after can be located past.
    fn stop(&mut self, p: Problem) {
        self.problems.push(p);
        self.done = true;
    }

    /// A top-level record outside chunks; an error when it does not parse
    /// (a record header that only looks valid: the walk is off track).
    fn take_in(&mut self, opcode: u8, offset: u64, body: &[u8]) -> Result<(), String> {
        let rec = mcap::parse_record(opcode, body).map_err(|e| {
            format!(
                "{} record at offset {offset} does not parse: {e}",
                opcode_name(opcode)
            )
        })?;
        match rec {
            records::Record::Header(h) => {
                self.profile = h.profile;
                self.library = h.library;
            }
            records::Record::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            records::Record::Statistics(st) => self.summary_message_count = Some(st.message_count),
            // The summary repeats schemas and channels: known already. Past
            // damage, a record outside a chunk has nothing that vouches for
            // it (no CRC), so declarations and messages come from chunks only.
            _ if self.in_summary || !self.in_sync => {}
            records::Record::Schema { header, .. } => self.loose.records.push(Rec::Schema {
                id: header.id,
                name: header.name,
                encoding: header.encoding,
            }),
            records::Record::Channel(c) => self.loose.records.push(Rec::Channel(c)),
            records::Record::Message { header, data } => {
                let start = self.loose.buf.len();
                self.loose.buf.extend_from_slice(&data);
                self.loose.records.push(Rec::Message {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    data: start..self.loose.buf.len(),
                })
            }
            _ => {}
        }
        Ok(())
    }
}

/// Cheap checks that a record's body agrees with its kind, so that a walk
/// knocked off track by a damaged length notices at once.
fn check_structure(opcode: u8, body: &[u8]) -> Result<(), String> {
    match opcode {
        op::CHUNK => crate::resync::chunk_header_check(body),
        op::MESSAGE_INDEX => {
            let n = body
                .get(2..6)
                .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize);
            match n {
                Some(n) if n % 16 == 0 && body.len() == 6 + n => Ok(()),
                _ => Err(format!(
                    "{} bytes do not hold a channel id and whole (time, offset) pairs",
                    body.len()
                )),
            }
        }
        op::DATA_END if body.len() != 4 => Err(format!("{} bytes: expected 4", body.len())),
        op::FOOTER if body.len() != 20 => Err(format!("{} bytes: expected 20", body.len())),
        _ => Ok(()),
    }
}

/// One batch, decoded, waiting for the consumer: messages in file order
/// (chunk offset, channel, log time, buffer, payload range) and the
/// decompressed buffers their payloads live in.
struct Ready<T> {
    messages: Vec<(u64, u16, u64, usize, std::ops::Range<usize>)>,
    values: Vec<Option<T>>,
    bufs: Vec<Vec<u8>>,
}

/// The second stage: declarations, counts, and the ordered hand-over.
struct Scanner {
    report: ScanReport,
    /// The recording start subtracted from log times (0 until the walk has found it).
    start_ns: u64,
    /// Messages handed over before any start was known.
    before_start: u64,
    schemas: HashMap<u16, (String, String)>,
    orphans: u64,
    first_orphan_offset: Option<u64>,
}

impl Scanner {
    fn add_schema(&mut self, id: u16, name: String, encoding: String) {
        self.schemas.insert(id, (name, encoding));
    }

    fn add_channel(&mut self, c: records::Channel) {
        let (schema_name, schema_encoding) =
            self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
        self.report.channels.insert(
            c.id,
            ChannelInfo {
                id: c.id,
                topic: c.topic,
                schema_name,
                schema_encoding,
                message_encoding: c.message_encoding,
            },
        );
    }

    /// Takes in a decompressed batch in file order (declarations first, so
    /// that every message sees the channels that precede it), then decodes
    /// its messages on all cores.
    fn register<T, D>(&mut self, decoded: Vec<Decoded>, decode: &D, tail: &mut TailSlot) -> Ready<T>
    where
        T: Send,
        D: Fn(&ChannelInfo, u64, &[u8]) -> T + Sync,
    {
        let mut bufs: Vec<Vec<u8>> = Vec::new();
        let mut messages = Vec::new();
        for (offset, d) in decoded {
            match d {
                Err(p) => {
                    self.report.chunks_bad += 1;
                    self.report.problems.push(p);
                }
                Ok(d) => {
                    if offset.is_some() {
                        self.report.chunks_ok += 1;
                        *self.report.compression.entry(d.compression).or_insert(0) += 1;
                        self.report.compressed_bytes += d.compressed;
                        self.report.uncompressed_bytes += d.uncompressed;
                    }
                    let b = bufs.len();
                    for r in d.records {
                        match r {
                            Rec::Schema { id, name, encoding } => {
                                self.add_schema(id, name, encoding)
                            }
                            Rec::Channel(c) => self.add_channel(c),
                            Rec::Message {
                                channel_id,
                                log_time,
                                data,
                            } => messages.push((
                                offset.unwrap_or(u64::MAX),
                                channel_id,
                                // Consumers see sim time: log time minus the recording start.
                                log_time.saturating_sub(self.start_ns),
                                b,
                                data,
                            )),
                        }
                    }
                    bufs.push(d.buf);
                }
            }
        }
        let decode_all = |channels: &BTreeMap<u16, ChannelInfo>, values: &mut Vec<Option<T>>| {
            values
                .par_iter_mut()
                .zip(&messages)
                .filter(|(v, _)| v.is_none())
                .for_each(|(v, (_, id, t, b, range))| {
                    *v = channels
                        .get(id)
                        .map(|c| decode(c, *t, &bufs[*b][range.clone()]))
                });
        };
        let mut values: Vec<Option<T>> = messages.iter().map(|_| None).collect();
        decode_all(&self.report.channels, &mut values);
        // A message of an undeclared channel: its declarations were lost.
        if values.iter().any(Option::is_none) && self.adopt_summary_channels(tail) {
            decode_all(&self.report.channels, &mut values);
        }
        Ready {
            messages,
            values,
            bufs,
        }
    }

    /// Channels the chunks did not declare (their chunk was lost), from the
    /// summary, which repeats every one.
    /// True when it added any.
    fn adopt_summary_channels(&mut self, tail: &mut TailSlot) -> bool {
        let Some(t) = &tail.get().tail else {
            return false;
        };
        let before = self.report.channels.len();
        for (id, c) in &t.channels {
            self.report.channels.entry(*id).or_insert_with(|| c.clone());
        }
        self.report.channels.len() > before
    }

    /// Hands a decoded batch to `consume` in file order.
    fn consume<T, C>(&mut self, ready: Ready<T>, consume: &mut C, pool: &Pool)
    where
        C: FnMut(&ChannelInfo, u64, &[u8], T),
    {
        let Ready {
            messages,
            values,
            bufs,
        } = ready;
        for ((offset, id, t, b, range), v) in messages.into_iter().zip(values) {
            match v {
                None => {
                    self.orphans += 1;
                    self.first_orphan_offset.get_or_insert(offset);
                }
                Some(v) => {
                    self.before_start += u64::from(self.start_ns == 0);
                    let r = &mut self.report;
                    r.messages += 1;
                    r.first_time_ns = Some(r.first_time_ns.map_or(t, |f| f.min(t)));
                    r.last_time_ns = Some(r.last_time_ns.map_or(t, |l| l.max(t)));
                    let c = &self.report.channels[&id];
                    consume(c, t, &bufs[b][range], v);
                }
            }
        }
        for b in bufs {
            pool.give(b);
        }
    }
}

/// How [`scan_with`] reads a file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanOptions {
    /// Also check the data section's CRC (every byte outside the summary,
    /// chunk headers and indexes included); chunk CRCs are always checked.
    pub verify_data_crc: bool,
}

/// Opens `path` for reading if it is a regular file. Anything else (a
/// FIFO, whose open would block until a writer comes; a directory; a
/// device) is refused from its metadata, before any open.
pub fn open_regular(path: &Path) -> Result<File, LogError> {
    let refuse = |what: &str| {
        LogError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("is {what}: expected a regular file (an MCAP recording)"),
            ),
        )
    };
    let meta = std::fs::metadata(path).map_err(|e| LogError::io(path, e))?;
    if !meta.is_file() {
        return Err(refuse(file_kind(&meta.file_type())));
    }
    let file = File::open(path).map_err(|e| LogError::io(path, e))?;
    // Swapped for something else between the two calls: still refused.
    let meta = file.metadata().map_err(|e| LogError::io(path, e))?;
    if !meta.is_file() {
        return Err(refuse(file_kind(&meta.file_type())));
    }
    Ok(file)
}

/// "a directory", "a FIFO (named pipe)", ...: what a path that is not a regular file is.
fn file_kind(t: &std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_char_device() {
            return "a character device";
        }
        if t.is_block_device() {
            return "a block device";
        }
    }
    if t.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    }
}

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
    let mut walk = RecordWalk {
        r,
        file_size,
        offset: magic.len() as u64,
        in_summary: false,
        done: false,
        loose: DecodedChunk::empty(),
        profile: String::new(),
        library: String::new(),
        has_footer: false,
        metadata: Vec::new(),
        summary_message_count: None,
        problems: Vec::new(),
        in_sync: true,
        last_chunk_end: magic.len() as u64,
        scan_floor: 0,
        data_crc,
        data_crc_problem: None,
        summary_crc: None,
        summary_begin: None,
        tail: TailSlot {
            path: path.to_path_buf(),
            file_size,
            read: None,
            reported_unusable: false,
        },
    };
    let mut s = Scanner {
        report: ScanReport {
            file_size,
            ..ScanReport::default()
        },
        start_ns: 0,
        before_start: 0,
        schemas: HashMap::new(),
        orphans: 0,
        first_orphan_offset: None,
    };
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

impl Scanner {
    /// The report, with what the walk learned and the problems only the
    /// whole file shows.
    fn finish(mut self, mut walk: RecordWalk) -> ScanReport {
        let r = &mut self.report;
        r.problems.append(&mut walk.problems);
        if let Some(p) = walk.data_crc_problem.take() {
            // A damaged chunk explains the mismatch already.
            if r.chunks_bad == 0 {
                r.problems.push(p);
            }
        }
        if (!walk.has_footer && !r.problems.is_empty()) || !walk.in_sync {
            // The walk broke (before the footer, or jumped over damage): the
            // end of the file may still say the file was finished, and
            // locate metadata the walk missed.
            let path = walk.tail.path.clone();
            let t = walk.tail.get();
            walk.has_footer |= t.has_footer;
            if let Some(t) = &t.tail {
                walk.summary_message_count = walk.summary_message_count.or(t.message_count);
                for (offset, len, name) in &t.metadata {
                    if !walk.metadata.iter().any(|(n, _)| n == name) {
                        if let Some(m) = tail::read_metadata(&path, *offset, *len) {
                            walk.metadata.push(m);
                        }
                    }
                }
            }
        }
        r.profile = walk.profile;
        r.library = walk.library;
        r.has_footer = walk.has_footer;
        r.metadata = walk.metadata;
        r.recording_start_ns = ScanReport::start_in(&r.metadata);
        if let Some(start) = r.recording_start_ns.filter(|&s| s != self.start_ns) {
            if self.before_start > 0 {
                r.problems.push(Problem {
                    kind: ProblemKind::BadMessage,
                    offset: 0,
                    message: format!(
                        "the recording start ({start} ns, metadata {}) was found only at the end \
                         of the file: {} messages read before it carry log times, not sim times",
                        crate::schemas::RECORDING_METADATA_NAME,
                        self.before_start
                    ),
                });
            }
        }
        r.summary_message_count = walk.summary_message_count;
        if self.orphans > 0 {
            let offset = self.first_orphan_offset.unwrap_or(0);
            r.problems.push(Problem {
                kind: ProblemKind::UnknownChannel,
                offset,
                message: format!(
                    "{} messages (first in the chunk at offset {offset}) refer to channels that are \
                     not declared in any readable chunk: skipped",
                    self.orphans
                ),
            });
        }
        if !r.has_footer {
            let summary = r.recovered_summary();
            r.problems.insert(
                0,
                Problem {
                    kind: ProblemKind::NoFooter,
                    offset: r.file_size,
                    message: format!("no footer: the file was not finished (writer crashed or was killed); {summary}"),
                },
            );
        } else if let Some(stated) = r.summary_message_count {
            if stated != r.messages + self.orphans && r.chunks_bad == 0 {
                r.problems.push(Problem {
                    kind: ProblemKind::SummaryMismatch,
                    offset: r.file_size,
                    message: format!(
                        "the summary states {stated} messages but {} were read",
                        r.messages
                    ),
                });
            }
        }
        self.report
    }
}
