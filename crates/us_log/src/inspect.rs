//! [`inspect`]: what a recording holds and what is wrong with it, as a
//! serialisable report with a one-screen text rendering (`us-runtime inspect`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::latency::LatencyStats;
use crate::reader::{self, ChannelInfo, Problem, ProblemKind};
use crate::schemas;
use crate::LogError;

/// Overall state of a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Finished and undamaged.
    Complete,
    /// Damaged or unfinished, but some messages were recovered.
    Partial,
    /// Nothing could be recovered.
    Unreadable,
}

/// Messages on one channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChannelCount {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Messages read.
    pub count: u64,
}

/// One episode as seen by inspect.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeSummary {
    /// Episode index.
    pub index: u32,
    /// Start, s of sim time.
    pub start_s: f64,
    /// End, s (`None`: the recording stopped inside it).
    pub end_s: Option<f64>,
    /// End minus start, s (up to the last sample when unfinished).
    pub duration_s: f64,
    /// Phantom seed.
    pub phantom_seed: u64,
    /// Outcome (`None`: unfinished).
    pub outcome: Option<String>,
    /// Images logged in the episode.
    pub samples: u64,
}

/// Contact force statistics over every `/us/wrench` message.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ForceStats {
    /// Wrench messages.
    pub samples: u64,
    /// Mean force magnitude |F|, N.
    pub mean_force_n: f64,
    /// Largest |F|, N.
    pub max_force_n: f64,
    /// Mean normal force |fz| (ft_sensor z is the probe axis), N.
    pub mean_normal_n: f64,
    /// Largest |fz|, N.
    pub max_normal_n: f64,
}

/// Counts of `/us/label`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LabelCounts {
    /// Acceptable standard planes.
    pub acceptable: u64,
    /// Not acceptable.
    pub not_acceptable: u64,
}

/// Statistics of `/us/quality`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct QualityStats {
    /// Messages.
    pub count: u64,
    /// Mean q.
    pub mean: f64,
    /// Smallest q.
    pub min: f64,
    /// Largest q.
    pub max: f64,
}

/// Counts of `/us/action`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ActionCounts {
    /// Actions.
    pub count: u64,
    /// Actions a limit changed.
    pub not_executed_as_asked: u64,
    /// Translation clamps, total.
    pub translation_clamps: u64,
    /// Rotation clamps, total.
    pub rotation_clamps: u64,
}

/// Everything `us-runtime inspect` prints.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InspectReport {
    /// The file.
    pub path: String,
    /// Complete, partial or unreadable.
    pub status: Status,
    /// Size, bytes.
    pub file_size: u64,
    /// Header library.
    pub library: String,
    /// Header profile.
    pub profile: String,
    /// A footer was found.
    pub has_footer: bool,
    /// Good chunks per compression (`none` for uncompressed).
    pub compression: BTreeMap<String, u64>,
    /// Good chunks.
    pub chunks: u64,
    /// Damaged chunks skipped.
    pub damaged_chunks: u64,
    /// Uncompressed / compressed size of the good chunks.
    pub compression_ratio: Option<f64>,
    /// The run config (`us.config` / `toml`) is embedded.
    pub config_embedded: bool,
    /// Its length, bytes.
    pub config_bytes: usize,
    /// Messages read.
    pub messages: u64,
    /// Wall-clock start of the recording, ns since the Unix epoch (`None`: not recorded,
    /// a file from before log times were wall-clock).
    pub recording_start_ns: Option<u64>,
    /// The same start as an RFC 3339 UTC date.
    pub recording_start_utc: Option<String>,
    /// First message sim time, s.
    pub start_s: Option<f64>,
    /// Last message sim time, s.
    pub end_s: Option<f64>,
    /// Per channel, in channel-id order.
    pub channels: Vec<ChannelCount>,
    /// Episodes in file order.
    pub episodes: Vec<EpisodeSummary>,
    /// Contact force.
    pub force: Option<ForceStats>,
    /// Labels.
    pub labels: LabelCounts,
    /// q(s), when logged.
    pub quality: Option<QualityStats>,
    /// Actions.
    pub actions: ActionCounts,
    /// Control-loop latency of a live session (`/us/loop_latency`), when logged.
    pub loop_latency: Option<LatencyStats>,
    /// What is wrong.
    pub problems: Vec<Problem>,
}

enum Msg {
    Episode(schemas::Episode),
    Image,
    Wrench([f64; 3]),
    Label(bool),
    Quality(f64),
    Action(bool, u32, u32),
    Latency(f64),
    Other,
    Bad(String),
}

fn decode(c: &ChannelInfo, _t: u64, data: &[u8]) -> Msg {
    fn parse<'a, T: serde::Deserialize<'a>>(c: &ChannelInfo, d: &'a [u8]) -> Result<T, String> {
        serde_json::from_slice(d).map_err(|e| format!("{} ({}): {e}", c.topic, c.schema_name))
    }
    let t = c.topic.as_str();
    let r = if t == schemas::IMAGE.topic {
        // Decoding every image costs more than the rest of the file: counted only.
        Ok(Msg::Image)
    } else if t == schemas::WRENCH.topic {
        parse::<schemas::Wrench>(c, data).map(|w| Msg::Wrench(w.force))
    } else if t == schemas::LABEL.topic {
        parse::<schemas::Label>(c, data).map(|l| Msg::Label(l.acceptable))
    } else if t == schemas::QUALITY.topic {
        parse::<schemas::Quality>(c, data).map(|q| Msg::Quality(q.q))
    } else if t == schemas::ACTION.topic {
        parse::<schemas::Action>(c, data)
            .map(|a| Msg::Action(a.executed, a.translation_clamps, a.rotation_clamps))
    } else if t == schemas::LOOP_LATENCY.topic {
        parse::<schemas::LoopLatency>(c, data).map(|l| Msg::Latency(l.latency_s))
    } else if t == schemas::EPISODE.topic {
        parse(c, data).map(Msg::Episode)
    } else {
        Ok(Msg::Other)
    };
    r.unwrap_or_else(Msg::Bad)
}

/// Running sums of the statistics.
#[derive(Default)]
struct Acc {
    counts: BTreeMap<u16, u64>,
    episodes: Vec<EpisodeSummary>,
    open: Option<usize>,
    force_n: u64,
    force_sum: f64,
    force_max: f64,
    normal_sum: f64,
    normal_max: f64,
    labels: LabelCounts,
    q: Vec<f64>,
    latencies: Vec<f64>,
    actions: ActionCounts,
    bad: Vec<String>,
    last_t: u64,
}

impl Acc {
    fn push(&mut self, c: &ChannelInfo, t: u64, m: Msg) {
        *self.counts.entry(c.id).or_insert(0) += 1;
        self.last_t = self.last_t.max(t);
        let s = t as f64 * 1e-9;
        match m {
            Msg::Episode(e) if e.event == "start" => {
                self.episodes.push(EpisodeSummary {
                    index: e.index,
                    start_s: s,
                    end_s: None,
                    duration_s: 0.0,
                    phantom_seed: e.phantom_seed,
                    outcome: None,
                    samples: 0,
                });
                self.open = Some(self.episodes.len() - 1);
            }
            Msg::Episode(e) => match self.open.take() {
                Some(i) if self.episodes[i].index == e.index => {
                    let ep = &mut self.episodes[i];
                    ep.end_s = Some(s);
                    ep.duration_s = s - ep.start_s;
                    ep.outcome = Some(e.outcome);
                }
                other => {
                    self.open = other;
                    self.bad.push(format!(
                        "end of episode {} at t={s:.3} s without its start",
                        e.index
                    ));
                }
            },
            Msg::Image => {
                if let Some(i) = self.open {
                    let ep = &mut self.episodes[i];
                    ep.samples += 1;
                    ep.duration_s = s - ep.start_s;
                }
            }
            Msg::Wrench(f) => {
                let mag = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
                self.force_n += 1;
                self.force_sum += mag;
                self.force_max = self.force_max.max(mag);
                self.normal_sum += f[2].abs();
                self.normal_max = self.normal_max.max(f[2].abs());
            }
            Msg::Label(true) => self.labels.acceptable += 1,
            Msg::Label(false) => self.labels.not_acceptable += 1,
            Msg::Quality(q) => self.q.push(q),
            Msg::Action(executed, tc, rc) => {
                self.actions.count += 1;
                self.actions.not_executed_as_asked += u64::from(!executed);
                self.actions.translation_clamps += u64::from(tc);
                self.actions.rotation_clamps += u64::from(rc);
            }
            Msg::Latency(l) => self.latencies.push(l),
            Msg::Other => {}
            Msg::Bad(why) => self.bad.push(why),
        }
    }
}

/// Reads `path` and reports its contents and damage.
///
/// [`Status::Complete`] means the file was finished and every check passed:
/// chunk, data section and summary CRCs, the end magic, nothing after it.
/// Errors only when the file cannot be opened, is not a regular file or is
/// not MCAP at all; a file with nothing recoverable gives
/// [`Status::Unreadable`] with the reasons.
pub fn inspect(path: impl AsRef<Path>) -> Result<InspectReport, LogError> {
    let path = path.as_ref();
    let mut acc = Acc::default();
    // Complete means every byte checked: the data section's CRC too, not only the chunks'.
    let options = reader::ScanOptions {
        verify_data_crc: true,
    };
    let mut scan = reader::scan_with(path, options, decode, |c, t, _, m| acc.push(c, t, m))?;
    if let Some(first) = acc.bad.first() {
        scan.problems.push(Problem {
            kind: ProblemKind::BadMessage,
            offset: 0,
            message: format!(
                "{} messages do not parse, the first: {first}",
                acc.bad.len()
            ),
        });
    }
    let config = scan.metadata_value(schemas::CONFIG_METADATA_NAME, schemas::CONFIG_METADATA_KEY);
    let status = if scan.is_complete() {
        Status::Complete
    } else if scan.messages > 0 {
        Status::Partial
    } else {
        Status::Unreadable
    };
    let channels = scan
        .channels
        .values()
        .map(|c| ChannelCount {
            topic: c.topic.clone(),
            schema: c.schema_name.clone(),
            encoding: c.message_encoding.clone(),
            count: acc.counts.get(&c.id).copied().unwrap_or(0),
        })
        .collect();
    let force = (acc.force_n > 0).then(|| ForceStats {
        samples: acc.force_n,
        mean_force_n: acc.force_sum / acc.force_n as f64,
        max_force_n: acc.force_max,
        mean_normal_n: acc.normal_sum / acc.force_n as f64,
        max_normal_n: acc.normal_max,
    });
    let quality = (!acc.q.is_empty()).then(|| QualityStats {
        count: acc.q.len() as u64,
        mean: acc.q.iter().sum::<f64>() / acc.q.len() as f64,
        min: acc.q.iter().copied().fold(f64::INFINITY, f64::min),
        max: acc.q.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    });
    let compression = scan
        .compression
        .iter()
        .map(|(k, v)| {
            (
                if k.is_empty() {
                    "none".to_string()
                } else {
                    k.clone()
                },
                *v,
            )
        })
        .collect();
    Ok(InspectReport {
        path: path.display().to_string(),
        status,
        file_size: scan.file_size,
        library: scan.library.clone(),
        profile: scan.profile.clone(),
        has_footer: scan.has_footer,
        compression,
        chunks: scan.chunks_ok,
        damaged_chunks: scan.chunks_bad,
        compression_ratio: (scan.compressed_bytes > 0)
            .then(|| scan.uncompressed_bytes as f64 / scan.compressed_bytes as f64),
        config_embedded: config.is_some(),
        config_bytes: config.map_or(0, str::len),
        messages: scan.messages,
        recording_start_ns: scan.recording_start_ns,
        recording_start_utc: scan.recording_start_ns.map(crate::clock::utc_rfc3339),
        start_s: scan.first_time_ns.map(|t| t as f64 * 1e-9),
        end_s: scan.last_time_ns.map(|t| t as f64 * 1e-9),
        channels,
        episodes: acc.episodes,
        force,
        labels: acc.labels,
        quality,
        actions: acc.actions,
        loop_latency: (!acc.latencies.is_empty()).then(|| LatencyStats::of(&acc.latencies)),
        problems: scan.problems,
    })
}

impl InspectReport {
    /// Exit code of `us-runtime inspect`: 0 complete, 2 partially recovered, 1 unreadable.
    pub fn exit_code(&self) -> u8 {
        match self.status {
            Status::Complete => 0,
            Status::Partial => 2,
            Status::Unreadable => 1,
        }
    }

    /// The report as one screen of text.
    pub fn to_text(&self) -> String {
        let mut o = String::new();
        let status = match self.status {
            Status::Complete => "complete",
            Status::Partial => "PARTIAL (damaged or unfinished; what is listed was recovered)",
            Status::Unreadable => "UNREADABLE",
        };
        let _ = writeln!(o, "{}  [{status}]", self.path);
        let comp: Vec<String> = self
            .compression
            .iter()
            .map(|(k, v)| format!("{k} x{v}"))
            .collect();
        let ratio = self
            .compression_ratio
            .map_or(String::new(), |r| format!(", ratio {r:.2}"));
        let _ = writeln!(
            o,
            "  size {:.2} MB, library {:?}, chunks {} ({}{ratio}), damaged {}, footer {}, config {}",
            self.file_size as f64 / 1e6,
            self.library,
            self.chunks,
            if comp.is_empty() { "-".into() } else { comp.join(", ") },
            self.damaged_chunks,
            if self.has_footer { "yes" } else { "NO" },
            if self.config_embedded {
                format!("embedded ({} B)", self.config_bytes)
            } else {
                "absent".into()
            }
        );
        match &self.recording_start_utc {
            Some(utc) => {
                let _ = writeln!(o, "  recorded {utc} (log time = this + sim time t)");
            }
            None => {
                let _ = writeln!(o, "  recording start not recorded (log time = sim time t)");
            }
        }
        if let (Some(a), Some(b)) = (self.start_s, self.end_s) {
            let _ = writeln!(
                o,
                "  {} messages, t = {a:.3} .. {b:.3} s ({:.3} s)",
                self.messages,
                b - a
            );
        }
        let _ = writeln!(o, "episodes ({}):", self.episodes.len());
        let shown = 12;
        for e in self.episodes.iter().take(shown) {
            let _ = writeln!(
                o,
                "  #{:<4} t {:>9.3} .. {:>9} s  {:>7.3} s  seed {:<6} samples {:<6} {}",
                e.index,
                e.start_s,
                e.end_s.map_or("?".into(), |t| format!("{t:.3}")),
                e.duration_s,
                e.phantom_seed,
                e.samples,
                e.outcome.as_deref().unwrap_or("(unfinished)")
            );
        }
        if self.episodes.len() > shown {
            let _ = writeln!(o, "  ... {} more (see --json)", self.episodes.len() - shown);
        }
        let _ = writeln!(o, "channels:");
        for c in &self.channels {
            let _ = writeln!(o, "  {:<18} {:<26} {:>8}", c.topic, c.schema, c.count);
        }
        if let Some(f) = &self.force {
            let _ = writeln!(
                o,
                "force: |F| mean {:.2} N, max {:.2} N; normal |fz| mean {:.2} N, max {:.2} N ({} samples)",
                f.mean_force_n, f.max_force_n, f.mean_normal_n, f.max_normal_n, f.samples
            );
        }
        let _ = writeln!(
            o,
            "labels: {} acceptable, {} not acceptable",
            self.labels.acceptable, self.labels.not_acceptable
        );
        if let Some(q) = &self.quality {
            let _ = writeln!(
                o,
                "quality: mean {:.3}, min {:.3}, max {:.3} ({} samples)",
                q.mean, q.min, q.max, q.count
            );
        }
        let a = &self.actions;
        let _ = writeln!(
            o,
            "actions: {} ({} changed by limits: {} translation, {} rotation clamps)",
            a.count, a.not_executed_as_asked, a.translation_clamps, a.rotation_clamps
        );
        if let Some(l) = &self.loop_latency {
            let _ = writeln!(
                o,
                "loop latency (observation published -> command at the sim): p50 {:.2} ms, \
                 p99 {:.2} ms, max {:.2} ms over {} periods",
                l.p50_s * 1e3,
                l.p99_s * 1e3,
                l.max_s * 1e3,
                l.count
            );
        }
        if !self.problems.is_empty() {
            let _ = writeln!(o, "problems:");
            for p in &self.problems {
                let _ = writeln!(o, "  - {}", p.message);
            }
        }
        o
    }
}
