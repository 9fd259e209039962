//! `/us/image` in protobuf: Foxglove's official `foxglove.RawImage` schema,
//! encoded and decoded by hand (one message type does not need a protobuf
//! code generator).
//!
//! The MCAP schema of the channel is what Foxglove's own SDK writes: schema
//! encoding `protobuf`, name `foxglove.RawImage`, and as data a serialized
//! `google.protobuf.FileDescriptorSet` holding `google/protobuf/timestamp.proto`
//! and `foxglove/RawImage.proto` (from github.com/foxglove/foxglove-sdk):
//!
//! ```proto
//! syntax = "proto3";
//! import "google/protobuf/timestamp.proto";
//! package foxglove;
//! message RawImage {
//!   google.protobuf.Timestamp timestamp = 1;
//!   string frame_id = 7;
//!   fixed32 width = 2;
//!   fixed32 height = 3;
//!   string encoding = 4;
//!   fixed32 step = 5;
//!   bytes data = 6;
//! }
//! ```
//!
//! The pixels are raw bytes in the message (no base64), so a reader copies
//! them straight out of the decompressed chunk, and zstd sees the pixels
//! themselves, which compress better than their base64 text.

use std::ops::Range;

/// Wire types of the protobuf encoding.
const VARINT: u8 = 0;
const I64: u8 = 1;
const LEN: u8 = 2;
const I32: u8 = 5;

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn put_tag(out: &mut Vec<u8>, field: u32, wire: u8) {
    put_varint(out, (u64::from(field) << 3) | u64::from(wire));
}

fn put_len(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    put_tag(out, field, LEN);
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

fn put_uint(out: &mut Vec<u8>, field: u32, v: u64) {
    put_tag(out, field, VARINT);
    put_varint(out, v);
}

fn put_fixed32(out: &mut Vec<u8>, field: u32, v: u32) {
    put_tag(out, field, I32);
    out.extend_from_slice(&v.to_le_bytes());
}

/// `google.protobuf.FieldDescriptorProto` types used here.
const TYPE_INT64: u64 = 3;
const TYPE_INT32: u64 = 5;
const TYPE_FIXED32: u64 = 7;
const TYPE_STRING: u64 = 9;
const TYPE_MESSAGE: u64 = 11;
const TYPE_BYTES: u64 = 12;
/// `LABEL_OPTIONAL` (every proto3 singular field).
const LABEL_OPTIONAL: u64 = 1;

/// A `FieldDescriptorProto`: name, number, type, type name, JSON name.
fn field(name: &str, number: u64, ty: u64, type_name: Option<&str>, json_name: &str) -> Vec<u8> {
    let mut f = Vec::new();
    put_len(&mut f, 1, name.as_bytes());
    put_uint(&mut f, 3, number);
    put_uint(&mut f, 4, LABEL_OPTIONAL);
    put_uint(&mut f, 5, ty);
    if let Some(t) = type_name {
        put_len(&mut f, 6, t.as_bytes());
    }
    put_len(&mut f, 10, json_name.as_bytes());
    f
}

/// A `FileDescriptorProto` with one message type.
fn file(name: &str, package: &str, deps: &[&str], message: &str, fields: &[Vec<u8>]) -> Vec<u8> {
    let mut m = Vec::new();
    put_len(&mut m, 1, message.as_bytes());
    for f in fields {
        put_len(&mut m, 2, f);
    }
    let mut out = Vec::new();
    put_len(&mut out, 1, name.as_bytes());
    put_len(&mut out, 2, package.as_bytes());
    for d in deps {
        put_len(&mut out, 3, d.as_bytes());
    }
    put_len(&mut out, 4, &m);
    put_len(&mut out, 12, b"proto3");
    out
}

/// Schema data of `foxglove.RawImage`: a serialized `FileDescriptorSet` of
/// `google/protobuf/timestamp.proto` and `foxglove/RawImage.proto`
/// (dependency first).
pub fn raw_image_descriptor_set() -> Vec<u8> {
    let timestamp = file(
        "google/protobuf/timestamp.proto",
        "google.protobuf",
        &[],
        "Timestamp",
        &[
            field("seconds", 1, TYPE_INT64, None, "seconds"),
            field("nanos", 2, TYPE_INT32, None, "nanos"),
        ],
    );
    let raw_image = file(
        "foxglove/RawImage.proto",
        "foxglove",
        &["google/protobuf/timestamp.proto"],
        "RawImage",
        &[
            field(
                "timestamp",
                1,
                TYPE_MESSAGE,
                Some(".google.protobuf.Timestamp"),
                "timestamp",
            ),
            field("frame_id", 7, TYPE_STRING, None, "frameId"),
            field("width", 2, TYPE_FIXED32, None, "width"),
            field("height", 3, TYPE_FIXED32, None, "height"),
            field("encoding", 4, TYPE_STRING, None, "encoding"),
            field("step", 5, TYPE_FIXED32, None, "step"),
            field("data", 6, TYPE_BYTES, None, "data"),
        ],
    );
    let mut set = Vec::new();
    put_len(&mut set, 1, &timestamp);
    put_len(&mut set, 1, &raw_image);
    set
}

/// Appends a `foxglove.RawImage` message to `out` (fields in number order;
/// proto3 defaults, zeros and empty strings, are left out as protoc does).
#[allow(clippy::too_many_arguments)]
pub fn encode_raw_image(
    out: &mut Vec<u8>,
    time_ns: u64,
    frame_id: &str,
    width: u32,
    height: u32,
    encoding: &str,
    step: u32,
    data: &[u8],
) {
    let sec = time_ns / 1_000_000_000;
    let nsec = time_ns % 1_000_000_000;
    let mut ts = Vec::with_capacity(16);
    if sec != 0 {
        put_uint(&mut ts, 1, sec);
    }
    if nsec != 0 {
        put_uint(&mut ts, 2, nsec);
    }
    out.reserve(data.len() + 64 + frame_id.len() + encoding.len());
    put_len(out, 1, &ts);
    if width != 0 {
        put_fixed32(out, 2, width);
    }
    if height != 0 {
        put_fixed32(out, 3, height);
    }
    if !encoding.is_empty() {
        put_len(out, 4, encoding.as_bytes());
    }
    if step != 0 {
        put_fixed32(out, 5, step);
    }
    if !data.is_empty() {
        put_len(out, 6, data);
    }
    if !frame_id.is_empty() {
        put_len(out, 7, frame_id.as_bytes());
    }
}

/// A decoded `foxglove.RawImage`; `data` is a range of the message bytes.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RawImageRef<'a> {
    /// Timestamp, ns.
    pub time_ns: u64,
    /// Frame.
    pub frame_id: &'a str,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pixel encoding.
    pub encoding: &'a str,
    /// Bytes per row.
    pub step: u32,
    /// The pixels, as a range of the message passed to [`decode_raw_image`].
    pub data: Range<usize>,
}

struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn varint(&mut self) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self
                .b
                .get(self.at)
                .ok_or_else(|| format!("varint runs past the end at byte {}", self.at))?;
            self.at += 1;
            v |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(format!("varint longer than 10 bytes at byte {}", self.at))
    }

    fn take(&mut self, n: u64) -> Result<Range<usize>, String> {
        let start = self.at;
        let end = usize::try_from(n)
            .ok()
            .and_then(|n| start.checked_add(n))
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| format!("field of {n} bytes at byte {start} runs past the end"))?;
        self.at = end;
        Ok(start..end)
    }

    /// Next field: (number, wire type, value as varint / fixed or range).
    fn field(&mut self) -> Result<(u64, u8, u64, Range<usize>), String> {
        let tag = self.varint()?;
        let wire = (tag & 7) as u8;
        let number = tag >> 3;
        match wire {
            VARINT => Ok((number, wire, self.varint()?, 0..0)),
            I64 => {
                let r = self.take(8)?;
                let v = u64::from_le_bytes(self.b[r].try_into().expect("8 bytes"));
                Ok((number, wire, v, 0..0))
            }
            LEN => {
                let n = self.varint()?;
                Ok((number, wire, 0, self.take(n)?))
            }
            I32 => {
                let r = self.take(4)?;
                let v = u32::from_le_bytes(self.b[r].try_into().expect("4 bytes"));
                Ok((number, wire, u64::from(v), 0..0))
            }
            w => Err(format!("unsupported wire type {w} (field {number})")),
        }
    }
}

fn utf8<'a>(b: &'a [u8], what: &str) -> Result<&'a str, String> {
    std::str::from_utf8(b).map_err(|e| format!("{what} is not UTF-8: {e}"))
}

/// Decodes a `foxglove.RawImage` message (unknown fields are skipped).
pub fn decode_raw_image(msg: &[u8]) -> Result<RawImageRef<'_>, String> {
    let mut c = Cursor { b: msg, at: 0 };
    let mut img = RawImageRef::default();
    while c.at < msg.len() {
        let (number, wire, v, r) = c.field()?;
        let expect = |w: u8, name: &str| {
            if wire == w {
                Ok(())
            } else {
                Err(format!(
                    "field {number} ({name}) has wire type {wire}, expected {w}"
                ))
            }
        };
        match number {
            1 => {
                expect(LEN, "timestamp")?;
                let mut t = Cursor {
                    b: &msg[r.clone()],
                    at: 0,
                };
                let (mut sec, mut nsec) = (0u64, 0u64);
                while t.at < t.b.len() {
                    match t.field()? {
                        (1, VARINT, v, _) => sec = v,
                        (2, VARINT, v, _) => nsec = v,
                        _ => {}
                    }
                }
                // int64 seconds: negative times are not ours to log.
                if (sec as i64) < 0 || nsec >= 1_000_000_000 {
                    return Err(format!("timestamp {sec} s {nsec} ns is out of range"));
                }
                img.time_ns = sec
                    .checked_mul(1_000_000_000)
                    .and_then(|s| s.checked_add(nsec))
                    .ok_or_else(|| format!("timestamp {sec} s does not fit in u64 ns"))?;
            }
            2 => {
                expect(I32, "width")?;
                img.width = v as u32;
            }
            3 => {
                expect(I32, "height")?;
                img.height = v as u32;
            }
            4 => {
                expect(LEN, "encoding")?;
                img.encoding = utf8(&msg[r], "encoding")?;
            }
            5 => {
                expect(I32, "step")?;
                img.step = v as u32;
            }
            6 => {
                expect(LEN, "data")?;
                img.data = r;
            }
            7 => {
                expect(LEN, "frame_id")?;
                img.frame_id = utf8(&msg[r], "frame_id")?;
            }
            _ => {}
        }
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_image_round_trips() {
        let pixels: Vec<u8> = (0..12u8).collect();
        let mut buf = vec![0xAA];
        encode_raw_image(&mut buf, 12_345_678_901, "probe", 4, 3, "mono8", 4, &pixels);
        let img = decode_raw_image(&buf[1..]).unwrap();
        assert_eq!(img.time_ns, 12_345_678_901);
        assert_eq!((img.width, img.height, img.step), (4, 3, 4));
        assert_eq!((img.encoding, img.frame_id), ("mono8", "probe"));
        assert_eq!(&buf[1..][img.data], &pixels[..]);
    }

    #[test]
    fn truncated_message_is_an_error() {
        let mut buf = Vec::new();
        encode_raw_image(&mut buf, 5, "probe", 2, 2, "mono8", 2, &[1, 2, 3, 4]);
        for cut in 1..buf.len() {
            // Every cut either fails or loses a trailing field; never panics.
            let _ = decode_raw_image(&buf[..cut]);
        }
        assert!(decode_raw_image(&buf[..buf.len() - 8]).is_err());
    }

    #[test]
    fn descriptor_set_names_both_files() {
        let d = raw_image_descriptor_set();
        let text = String::from_utf8_lossy(&d);
        for s in [
            "google/protobuf/timestamp.proto",
            "foxglove/RawImage.proto",
            ".google.protobuf.Timestamp",
            "RawImage",
            "frame_id",
        ] {
            assert!(text.contains(s), "{s}");
        }
    }
}
