//! The first stage of the pipeline: the walk over the file's top-level
//! records, in order. Chunks go out in batches (decompressed on all cores);
//! what the records outside chunks say is kept; section CRCs are checked on
//! the way; damage that breaks the walk is stepped over (`resync`, `tail`).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use mcap::records::{self, op};
use rayon::prelude::*;

use super::chunk::{decode_chunk, opcode_name, DecodedChunk, Rec};
use super::file::read_full;
use super::pool::Pool;
use super::resync;
use super::tail::{self, TailRead};
use super::{Problem, ProblemKind, BATCH_CHUNKS, MAX_RECORD_LEN};

/// A unit of work of one batch, in file order.
enum Item {
    Chunk { offset: u64, body: Vec<u8> },
    Loose(DecodedChunk),
}

/// The first stage: walks the top-level records of the file in order and
/// hands out batches of chunks (decompressed in parallel), keeping what the
/// records outside chunks say.
pub(super) struct RecordWalk {
    r: BufReader<File>,
    file_size: u64,
    offset: u64,
    in_summary: bool,
    /// Reading is over (end of file, footer, or damage nothing follows).
    pub(super) done: bool,
    /// Schemas, channels and messages outside chunks since the last chunk.
    loose: DecodedChunk,
    pub(super) profile: String,
    pub(super) library: String,
    pub(super) has_footer: bool,
    pub(super) metadata: Vec<(String, BTreeMap<String, String>)>,
    pub(super) summary_message_count: Option<u64>,
    /// Damage found while walking, not yet reported.
    pub(super) problems: Vec<Problem>,
    /// No damage has made the walk jump yet: records outside chunks (which
    /// carry no CRC of their own) are trusted only while this holds.
    pub(super) in_sync: bool,
    /// End of the last chunk handed out (or of the magic): a resync looks
    /// for chunks from here, so none skipped by a bogus length is missed.
    last_chunk_end: u64,
    /// A byte scan found a chunk here; the next one starts past it.
    scan_floor: u64,
    /// CRC of the data section so far (only when asked for and in sync).
    data_crc: Option<crc32fast::Hasher>,
    /// The data section CRC did not match (reported unless chunks already were).
    pub(super) data_crc_problem: Option<Problem>,
    /// CRC of the summary section so far (from the data end record on).
    summary_crc: Option<crc32fast::Hasher>,
    /// Where the summary section began (just after the data end record).
    summary_begin: Option<u64>,
    /// The file's footer and summary, read only once something is damaged.
    pub(super) tail: TailSlot,
}

/// Footer and summary of the file, read on first use.
pub(super) struct TailSlot {
    pub(super) path: PathBuf,
    file_size: u64,
    read: Option<TailRead>,
    /// Why the summary is unusable has been reported.
    reported_unusable: bool,
}

impl TailSlot {
    /// The end of the file, read now if it has not been yet.
    pub(super) fn get(&mut self) -> &TailRead {
        let (path, size) = (&self.path, self.file_size);
        self.read.get_or_insert_with(|| tail::read_tail(path, size))
    }
}

/// One decoded unit of a batch, in file order: a chunk (`offset`) or the
/// loose records before it (`None`).
pub(super) type Decoded = (Option<u64>, Result<DecodedChunk, Problem>);

/// Why a record broke the walk: the problem, and the words its message
/// ends with when no chunk follows the damage.
struct Break {
    problem: Problem,
    /// Appended when no chunk follows the damage.
    if_final: &'static str,
}

impl RecordWalk {
    /// A walk of the file `r` reads (at `path`, `file_size` bytes long), from
    /// `start`, just past the magic; `data_crc` hashes the data section when asked to.
    pub(super) fn new(
        r: BufReader<File>,
        path: &Path,
        file_size: u64,
        start: u64,
        data_crc: Option<crc32fast::Hasher>,
    ) -> Self {
        Self {
            r,
            file_size,
            offset: start,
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
            last_chunk_end: start,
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
        }
    }

    /// Reads up to [`BATCH_CHUNKS`] chunks and the records between them, then
    /// decompresses the chunks on all cores.
    pub(super) fn next_batch(&mut self, pool: &Pool) -> Result<Vec<Decoded>, std::io::Error> {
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
        let found = resync::find_chunk(self.r.get_mut(), from, file_size)?;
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
        op::CHUNK => resync::chunk_header_check(body),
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
