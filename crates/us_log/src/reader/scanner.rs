//! The second stage of the pipeline: takes in each decompressed batch in
//! file order (declarations, counts), decodes its messages on all cores,
//! hands them to the consumer, and at the end writes the report.

use std::collections::{BTreeMap, HashMap};

use mcap::records;
use rayon::prelude::*;

use super::chunk::Rec;
use super::pool::Pool;
use super::tail;
use super::walk::{Decoded, RecordWalk, TailSlot};
use super::{ChannelInfo, Problem, ProblemKind, ScanReport};

/// One batch, decoded, waiting for the consumer: messages in file order
/// (chunk offset, channel, log time, buffer, payload range) and the
/// decompressed buffers their payloads live in.
pub(super) struct Ready<T> {
    messages: Vec<(u64, u16, u64, usize, std::ops::Range<usize>)>,
    values: Vec<Option<T>>,
    bufs: Vec<Vec<u8>>,
}

/// The second stage: declarations, counts, and the ordered hand-over.
pub(super) struct Scanner {
    pub(super) report: ScanReport,
    /// The recording start subtracted from log times (0 until the walk has found it).
    pub(super) start_ns: u64,
    /// Messages handed over before any start was known.
    before_start: u64,
    schemas: HashMap<u16, (String, String)>,
    orphans: u64,
    first_orphan_offset: Option<u64>,
}

impl Scanner {
    /// A scanner of a file of `file_size` bytes, before anything is read.
    pub(super) fn new(file_size: u64) -> Self {
        Self {
            report: ScanReport {
                file_size,
                ..ScanReport::default()
            },
            start_ns: 0,
            before_start: 0,
            schemas: HashMap::new(),
            orphans: 0,
            first_orphan_offset: None,
        }
    }

    fn add_schema(&mut self, id: u16, name: String, encoding: String) {
        self.schemas.insert(id, (name, encoding));
    }

    fn add_channel(&mut self, c: records::Channel) {
        let schema = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
        self.report
            .channels
            .insert(c.id, ChannelInfo::declared(c, schema));
    }

    /// Takes in a decompressed batch in file order (declarations first, so
    /// that every message sees the channels that precede it), then decodes
    /// its messages on all cores.
    pub(super) fn register<T, D>(
        &mut self,
        decoded: Vec<Decoded>,
        decode: &D,
        tail: &mut TailSlot,
    ) -> Ready<T>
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
    pub(super) fn consume<T, C>(&mut self, ready: Ready<T>, consume: &mut C, pool: &Pool)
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

    /// The report, with what the walk learned and the problems only the
    /// whole file shows.
    pub(super) fn finish(mut self, mut walk: RecordWalk) -> ScanReport {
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
