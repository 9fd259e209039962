//! Finding the next intact chunk after damage the forward walk cannot step
//! over (a broken opcode or length), in a file without a usable summary.
//!
//! A chunk record is self-checking: its length must agree with the sizes in
//! its header, and its content with the header's CRC. So scanning forward
//! for an opcode byte 0x06 whose header passes both checks finds real chunks
//! only; a candidate that fails either is a byte of something else.

use std::fs::File;

use mcap::records::op;

use super::chunk::decode_chunk;
use super::tail::read_at;
use super::MAX_RECORD_LEN;

/// Bytes of a chunk header that [`chunk_header_check`] reads, at most: record
/// header, times, sizes, CRC, a compression name of up to 16 bytes, compressed size.
const CHUNK_HEAD_MAX: usize = 9 + 8 + 8 + 8 + 4 + 4 + MAX_COMPRESSION_NAME + 8;
/// Longest compression name a chunk header may carry.
const MAX_COMPRESSION_NAME: usize = 16;
/// Bytes read per step of the scan.
const BLOCK: usize = 1 << 20;

/// Checks that a chunk record body's header agrees with the body's length:
/// the compressed size must be exactly what follows the header.
pub(crate) fn chunk_header_check(body: &[u8]) -> Result<(), String> {
    const FIXED: usize = 8 + 8 + 8 + 4;
    let Some(clen) = body.get(FIXED..FIXED + 4) else {
        return Err(format!("{} bytes, shorter than a chunk header", body.len()));
    };
    let clen = u32::from_le_bytes(clen.try_into().expect("4 bytes")) as usize;
    if clen > MAX_COMPRESSION_NAME {
        return Err(format!(
            "compression name of {clen} bytes: expected at most {MAX_COMPRESSION_NAME}"
        ));
    }
    let at = FIXED + 4 + clen;
    let Some(size) = body.get(at..at + 8) else {
        return Err(format!("{} bytes, shorter than its header", body.len()));
    };
    let size = u64::from_le_bytes(size.try_into().expect("8 bytes"));
    let rest = (body.len() - at - 8) as u64;
    if size != rest {
        return Err(format!(
            "the header says {size} compressed bytes but the record holds {rest}"
        ));
    }
    let uncompressed = u64::from_le_bytes(body[16..24].try_into().expect("8 bytes"));
    if uncompressed > MAX_RECORD_LEN {
        return Err(format!("uncompressed size {uncompressed} is implausible"));
    }
    Ok(())
}

/// A plausible chunk starts at `buf[0]`: opcode, a length that fits the
/// `remaining` bytes of the file, a consistent header and a known compression.
fn plausible(buf: &[u8], remaining: u64) -> Option<u64> {
    let head = buf.get(..9)?;
    if head[0] != op::CHUNK {
        return None;
    }
    let len = u64::from_le_bytes(head[1..9].try_into().ok()?);
    if len > MAX_RECORD_LEN || len + 9 > remaining {
        return None;
    }
    let avail = buf.len().min(9 + len as usize);
    let prefix = &buf[9..avail];
    // Only the header is checked here: the prefix stands in for the whole
    // body, so the size check runs on the declared length instead.
    let clen = u32::from_le_bytes(prefix.get(28..32)?.try_into().ok()?) as usize;
    if clen > MAX_COMPRESSION_NAME {
        return None;
    }
    let name = prefix.get(32..32 + clen)?;
    if !matches!(name, b"" | b"zstd" | b"lz4") {
        return None;
    }
    let size = u64::from_le_bytes(prefix.get(32 + clen..40 + clen)?.try_into().ok()?);
    let uncompressed = u64::from_le_bytes(prefix.get(16..24)?.try_into().ok()?);
    (size == len.checked_sub(40 + clen as u64)? && uncompressed <= MAX_RECORD_LEN).then_some(len)
}

/// Offset of the first chunk at or after `from` whose header is consistent
/// and whose content matches its CRC, if any.
pub(crate) fn find_chunk(f: &mut File, from: u64, file_size: u64) -> std::io::Result<Option<u64>> {
    let mut buf = vec![0u8; BLOCK + CHUNK_HEAD_MAX];
    let mut pos = from;
    while pos + 9 < file_size {
        let n = (file_size - pos).min(buf.len() as u64) as usize;
        read_at(f, pos, &mut buf[..n])?;
        // Candidates start in the block; the overlap only completes their headers.
        let starts = n.min(BLOCK);
        let mut i = 0;
        while let Some(k) = buf[i..starts].iter().position(|&b| b == op::CHUNK) {
            let at = i + k;
            let start = pos + at as u64;
            if let Some(len) = plausible(&buf[at..n], file_size - start) {
                let mut body = vec![0u8; len as usize];
                read_at(f, start + 9, &mut body)?;
                if decode_chunk(start, &body, Vec::new()).is_ok() {
                    return Ok(Some(start));
                }
            }
            i = at + 1;
        }
        pos += starts as u64;
    }
    Ok(None)
}
