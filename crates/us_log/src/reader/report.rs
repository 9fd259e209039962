//! What a scan hands back besides the messages: the file's channels, what is
//! wrong with it (by offset), and the options of a scan.

use std::collections::BTreeMap;

use serde::Serialize;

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

impl ChannelInfo {
    /// The channel record `c` with its schema's `(name, encoding)` (empty for none).
    pub(crate) fn declared(
        c: mcap::records::Channel,
        (schema_name, schema_encoding): (String, String),
    ) -> Self {
        Self {
            id: c.id,
            topic: c.topic,
            schema_name,
            schema_encoding,
            message_encoding: c.message_encoding,
        }
    }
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
    pub(super) fn start_in(metadata: &[(String, BTreeMap<String, String>)]) -> Option<u64> {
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

/// How [`scan_with`](super::scan_with) reads a file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScanOptions {
    /// Also check the data section's CRC (every byte outside the summary,
    /// chunk headers and indexes included); chunk CRCs are always checked.
    pub verify_data_crc: bool,
}
