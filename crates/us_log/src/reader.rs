//! A recovering, chunk-parallel scanner of MCAP files.
//!
//! The scanner walks the top-level records itself instead of trusting the
//! summary, so it reads files that were never finished (no footer: the
//! writer crashed or was killed), files truncated in the middle of a record,
//! and files with damaged chunks: a chunk whose CRC or compression stream is
//! broken is reported by offset and skipped, and reading goes on with the
//! next record. Only a damaged record *header* (opcode or length) stops the
//! walk, because nothing after it can be located.
//!
//! Chunks are decompressed and their messages decoded on all cores (rayon),
//! then handed to the consumer in file order; while the consumer takes one
//! batch of chunks, the next is read and decompressed ([`scan`]).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Mutex;

use mcap::records::{self, op};
use rayon::prelude::*;
use serde::Serialize;

use crate::LogError;

/// Largest record the scanner accepts, bytes; a longer length field means the header is damaged.
const MAX_RECORD_LEN: u64 = 1 << 32;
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
    /// Earliest message log time, ns.
    pub first_time_ns: Option<u64>,
    /// Latest message log time, ns.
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
struct DecodedChunk {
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
            out.reserve(n);
            lz4::Decoder::new(data)
                .and_then(|mut d| std::io::Read::read_to_end(&mut d, &mut out))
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

fn decode_chunk(offset: u64, body: &[u8], buf: Vec<u8>) -> Result<DecodedChunk, Problem> {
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
struct RecordWalk<R> {
    r: R,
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
}

/// One decoded unit of a batch, in file order: a chunk (`offset`) or the
/// loose records before it (`None`).
type Decoded = (Option<u64>, Result<DecodedChunk, Problem>);

impl<R: Read> RecordWalk<R> {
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
    /// records before it, if any), anything else is taken in. True when it
    /// was a chunk.
    fn next_record(&mut self, pool: &Pool, items: &mut Vec<Item>) -> Result<bool, std::io::Error> {
        let offset = self.offset;
        let mut head = [0u8; 9];
        let n = read_full(&mut self.r, &mut head)?;
        if n == 0 {
            self.done = true;
            return Ok(false);
        }
        if n < head.len() {
            self.stop(Problem {
                kind: ProblemKind::Truncated,
                offset,
                message: format!(
                    "file ends at offset {} inside a record header ({n} of 9 bytes)",
                    offset + n as u64
                ),
            });
            return Ok(false);
        }
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        let remaining = self.file_size.saturating_sub(offset + 9);
        if opcode == 0 || (0x10..0x80).contains(&opcode) || len > MAX_RECORD_LEN {
            self.stop(Problem {
                kind: ProblemKind::BadRecord,
                offset,
                message: format!(
                    "record at offset {offset}: invalid header (opcode {opcode:#04x}, length {len}): \
                     the file is damaged here and nothing after it can be located"
                ),
            });
            return Ok(false);
        }
        if len > remaining {
            self.stop(Problem {
                kind: ProblemKind::Truncated,
                offset,
                message: format!(
                    "{} at offset {offset} declares {len} bytes but the file ends after {remaining}: \
                     the file was cut while this record was written",
                    opcode_name(opcode)
                ),
            });
            return Ok(false);
        }
        let mut body = pool.take();
        // `len <= remaining` (checked above), so this reads the whole record.
        (&mut self.r).take(len).read_to_end(&mut body)?;
        if body.len() as u64 != len {
            self.stop(Problem {
                kind: ProblemKind::Truncated,
                offset,
                message: format!(
                    "{} at offset {offset}: the file ended after {} of its {len} bytes",
                    opcode_name(opcode),
                    body.len()
                ),
            });
            pool.give(body);
            return Ok(false);
        }
        self.offset += 9 + len;
        match opcode {
            op::CHUNK if !self.in_summary => {
                if !self.loose.records.is_empty() {
                    items.push(Item::Loose(self.loose.take()));
                }
                items.push(Item::Chunk { offset, body });
                return Ok(true);
            }
            op::DATA_END => self.in_summary = true,
            op::FOOTER => {
                self.has_footer = true;
                self.done = true;
            }
            op::HEADER | op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA | op::STATISTICS => {
                self.take_in(opcode, offset, &body)
            }
            _ => {}
        }
        pool.give(body);
        Ok(false)
    }

    /// Ends the walk at damage nothing after can be located past.
    fn stop(&mut self, p: Problem) {
        self.problems.push(p);
        self.done = true;
    }

    /// A top-level record outside chunks.
    fn take_in(&mut self, opcode: u8, offset: u64, body: &[u8]) {
        match mcap::parse_record(opcode, body) {
            Err(e) => self.problems.push(Problem {
                kind: ProblemKind::BadRecord,
                offset,
                message: format!(
                    "{} record at offset {offset} does not parse: {e}",
                    opcode_name(opcode)
                ),
            }),
            Ok(records::Record::Header(h)) => {
                self.profile = h.profile;
                self.library = h.library;
            }
            Ok(records::Record::Metadata(m)) => self.metadata.push((m.name, m.metadata)),
            Ok(records::Record::Statistics(st)) => {
                self.summary_message_count = Some(st.message_count)
            }
            // The summary repeats schemas and channels: known already.
            Ok(_) if self.in_summary => {}
            Ok(records::Record::Schema { header, .. }) => self.loose.records.push(Rec::Schema {
                id: header.id,
                name: header.name,
                encoding: header.encoding,
            }),
            Ok(records::Record::Channel(c)) => self.loose.records.push(Rec::Channel(c)),
            Ok(records::Record::Message { header, data }) => {
                let start = self.loose.buf.len();
                self.loose.buf.extend_from_slice(&data);
                self.loose.records.push(Rec::Message {
                    channel_id: header.channel_id,
                    log_time: header.log_time,
                    data: start..self.loose.buf.len(),
                })
            }
            Ok(_) => {}
        }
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
    fn register<T, D>(&mut self, decoded: Vec<Decoded>, decode: &D) -> Ready<T>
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
                                log_time,
                                b,
                                data,
                            )),
                        }
                    }
                    bufs.push(d.buf);
                }
            }
        }
        let channels = &self.report.channels;
        let values = messages
            .par_iter()
            .map(|(_, id, t, b, range)| {
                channels
                    .get(id)
                    .map(|c| decode(c, *t, &bufs[*b][range.clone()]))
            })
            .collect();
        Ready {
            messages,
            values,
            bufs,
        }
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

/// Scans `path`, decoding every message with `decode` (in parallel) and
/// handing the results to `consume` in file order, together with the
/// message's payload (so large fields can be copied straight from the
/// decompressed chunk into their final place).
///
/// The work is a two-stage pipeline: while `consume` takes one batch of
/// chunks, the next batch is read and decompressed on the other cores.
///
/// Errors only when nothing can be read at all (the file cannot be opened,
/// or does not start with the MCAP magic); every other kind of damage is
/// listed in [`ScanReport::problems`] and reading goes on where it can.
pub fn scan<T, D, C>(path: &Path, decode: D, mut consume: C) -> Result<ScanReport, LogError>
where
    T: Send,
    D: Fn(&ChannelInfo, u64, &[u8]) -> T + Sync,
    C: FnMut(&ChannelInfo, u64, &[u8], T) + Send,
{
    let file = File::open(path).map_err(|e| LogError::io(path, e))?;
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
    };
    let mut s = Scanner {
        report: ScanReport {
            file_size,
            ..ScanReport::default()
        },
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
        ready = Some(s.register(batch, &decode));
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
    fn finish<R>(mut self, walk: RecordWalk<R>) -> ScanReport {
        let r = &mut self.report;
        r.profile = walk.profile;
        r.library = walk.library;
        r.has_footer = walk.has_footer;
        r.metadata = walk.metadata;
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
