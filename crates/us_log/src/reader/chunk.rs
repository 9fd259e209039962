//! One chunk: decompressed (zstd, lz4 or none) into a recycled buffer, its
//! CRC checked, and its records listed in place (payloads are ranges of the
//! buffer, never copies).

use std::io::Read;

use mcap::records::{self, op};

use super::{Problem, ProblemKind, MAX_RECORD_LEN};

/// Chunks up to this uncompressed size are decompressed into a buffer
/// reserved up front (fast); a larger stated size, which only a damaged
/// header gives in `us` files, grows the buffer as data actually comes.
const BULK_DECOMPRESS_MAX: usize = 256 << 20;

/// A record taken out of a chunk (or from the top level).
pub(super) enum Rec {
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

/// A decoded chunk: its uncompressed bytes and the records in them.
pub(super) struct DecodedChunk {
    pub(super) buf: Vec<u8>,
    pub(super) records: Vec<Rec>,
    pub(super) compression: String,
    pub(super) compressed: u64,
    pub(super) uncompressed: u64,
}

/// The record kind an opcode names, for messages about damage.
pub(super) fn opcode_name(opcode: u8) -> &'static str {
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
pub(super) fn decode_chunk(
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
    pub(super) fn empty() -> Self {
        Self {
            buf: Vec::new(),
            records: Vec::new(),
            compression: String::new(),
            compressed: 0,
            uncompressed: 0,
        }
    }

    /// Moves the records out, leaving an empty batch of loose records.
    pub(super) fn take(&mut self) -> Self {
        std::mem::replace(self, Self::empty())
    }
}
