//! [`LogWriter`]: one MCAP file per recording, episodes one after another.
//!
//! Layout of a file: header (library `us-runtime <version>`), a first chunk
//! with every schema and channel, the run config as metadata `us.config`, the
//! recording's wall-clock start as metadata `us.recording`,
//! then chunks of messages (zstd by default), and on [`LogWriter::finish`]
//! the summary and footer. Chunks are built in memory and written whole
//! (`disable_seeking`), so a writer killed at any moment leaves a file whose
//! every complete chunk is readable (see [`crate::reader`]).
//!
//! Each episode begins with small chunks that double in size up to
//! [`LogOptions::chunk_size_bytes`] ([`FIRST_CHUNK_BYTES`] first), and ends
//! its last chunk: a file cut anywhere keeps every sample but those of the
//! chunk being written, even inside an episode's first megabytes.
//!
//! Times: every message carries its sim time inside (its `timestamp`, data); its MCAP
//! log and publish times are the recording's wall-clock start
//! ([`LogOptions::start_time_ns`], recorded in `us.recording`) plus that sim time, so a
//! viewer's timeline shows when it was recorded. The reader subtracts the start again.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use us_core::Sample;

use crate::schemas::{self, ChannelDef, Time};
use crate::LogError;

/// Uncompressed size after which an episode's first chunk is closed; each
/// next chunk of the episode may be twice as large, up to the configured size.
pub const FIRST_CHUNK_BYTES: u64 = 256 * 1024;
/// Record header (opcode, length) and message header (channel, sequence, times).
const MESSAGE_RECORD_OVERHEAD: u64 = 9 + 2 + 4 + 8 + 8;

/// Chunk compression of a recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    /// Zstandard (the default: best ratio at high speed).
    Zstd,
    /// LZ4 (faster, larger).
    Lz4,
    /// Uncompressed chunks.
    None,
}

impl Compression {
    /// Parses `zstd`, `lz4` or `none` (the values of `logging.compression`).
    pub fn parse(s: &str) -> Result<Self, LogError> {
        match s {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" => Ok(Self::None),
            other => Err(LogError::InvalidInput(format!(
                "compression {other:?} is not supported: expected one of \"zstd\", \"lz4\", \"none\""
            ))),
        }
    }

    fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Self::Zstd => Some(mcap::Compression::Zstd),
            Self::Lz4 => Some(mcap::Compression::Lz4),
            Self::None => None,
        }
    }
}

/// How a recording is written.
#[derive(Clone, Debug, PartialEq)]
pub struct LogOptions {
    /// Chunk compression.
    pub compression: Compression,
    /// Target uncompressed chunk size, bytes (a chunk is closed once it exceeds this).
    pub chunk_size_bytes: u64,
    /// zstd level (negative: fast levels; 0: zstd's default, 3); unused by lz4 and none.
    pub zstd_level: i32,
    /// MCAP header `library` field, e.g. `us-runtime 0.1.0`.
    pub library: String,
    /// Names of the arm joints, in the order of [`Sample::joints`].
    pub joint_names: Vec<String>,
    /// Run configuration as TOML text, embedded as metadata `us.config` / `toml`.
    pub config_toml: Option<String>,
    /// Declare `/us/quality`: only a run with a state-quality network writes q(s), and
    /// Foxglove lists every declared channel, so a log without q leaves it out.
    pub quality: bool,
    /// Declare `/us/loop_latency`: only a live session (`us-runtime`) has a control loop whose
    /// latency is measured; offline recordings leave it out.
    pub loop_latency: bool,
    /// Wall-clock start, ns since the Unix epoch: log time = this + sim time. `None`: the
    /// clock at [`LogWriter::create`]; pinned (`logging.start_time_ns`), a run's file is
    /// the same bytes every time.
    pub start_time_ns: Option<u64>,
}

/// A channel a log declares only when asked: its definition, the [`LogOptions`] field that
/// asks for it, and how to read that field.
type OptionalChannel = (&'static ChannelDef, &'static str, fn(&LogOptions) -> bool);

/// Every optional channel; all others are always declared.
const OPTIONAL_CHANNELS: [OptionalChannel; 2] = [
    (&schemas::QUALITY, "quality", |o| o.quality),
    (&schemas::LOOP_LATENCY, "loop_latency", |o| o.loop_latency),
];

/// The optional channel on `topic`, if it is one.
fn optional_channel(topic: &str) -> Option<&'static OptionalChannel> {
    OPTIONAL_CHANNELS.iter().find(|(c, _, _)| c.topic == topic)
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_size_bytes: 4 * 1024 * 1024,
            zstd_level: -1,
            library: format!("us-runtime {}", env!("CARGO_PKG_VERSION")),
            joint_names: Vec::new(),
            config_toml: None,
            quality: false,
            loop_latency: false,
            start_time_ns: None,
        }
    }
}

/// A rigid transform of one frame (`child`) in another (`parent`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkTransform<'a> {
    /// Parent frame name.
    pub parent: &'a str,
    /// Child frame name.
    pub child: &'a str,
    /// Pose of `child` in `parent` (parent <- child).
    pub transform: Isometry3<f64>,
}

/// How the controller treated the action logged with a sample, and the action: the motion
/// executed over the sample's interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoggedAction {
    /// `[dpx, dpy, dpz, dow, dox, doy, doz]` (dp in `base`, m; dO of the `[w, x, y, z]` quaternion).
    pub action: [f64; 7],
    /// True when executed as asked.
    pub executed: bool,
    /// Times the translation limit clamped it.
    pub translation_clamps: u32,
    /// Times the rotation limit clamped it.
    pub rotation_clamps: u32,
}

/// One sample as the writer takes it: the simulator's [`Sample`] by reference, with what it
/// does not hold (the image, which stays where it was rendered; the tf tree; the action
/// executed from it, known only at the next sample; q). Nothing here is copied.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleView<'a> {
    /// Sim time on the log's clock, ns (an episode's offset plus the env's time since reset):
    /// every message of the sample carries it, and the MCAP log time adds the start. The
    /// writer reads it instead of `sample.time_ns`, which may be on the env's clock.
    pub time_ns: u64,
    /// The sample: pose, joints (in the order of [`LogOptions::joint_names`]), wrench, label.
    pub sample: &'a Sample,
    /// B-mode image, row-major `height x width`, mono8.
    pub image: &'a [u8],
    /// Image columns.
    pub width: u32,
    /// Image rows.
    pub height: u32,
    /// Link transforms for `/tf` (world -> base and every link parent -> child).
    pub transforms: &'a [LinkTransform<'a>],
    /// The action executed over this sample interval.
    pub action: LoggedAction,
    /// q(s) when a state-quality network runs.
    pub quality: Option<f64>,
}

/// Start of an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeStart {
    /// Episode index within the recording.
    pub index: u32,
    /// Sim time of the start, ns.
    pub time_ns: u64,
    /// Phantom (patient) seed.
    pub phantom_seed: u64,
    /// Probe position in `base` at the start, m.
    pub start_position: [f64; 3],
    /// Probe orientation in `base` at the start, `[w, x, y, z]`.
    pub start_orientation: [f64; 4],
}

/// Counts of what a writer wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteStats {
    /// Samples written.
    pub samples: u64,
    /// Messages written, all channels.
    pub messages: u64,
    /// Episodes started.
    pub episodes: u64,
}

/// Writes one recording.
pub struct LogWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    /// Channel id of each of `schemas::CHANNELS` (None: not declared in this log).
    channel_ids: [Option<u16>; schemas::CHANNELS.len()],
    sequences: [u32; schemas::CHANNELS.len()],
    joint_names: Vec<String>,
    episode: Option<EpisodeStart>,
    last_time_ns: Option<u64>,
    stats: WriteStats,
    /// Encoding buffer of one message (JSON or protobuf).
    json: Vec<u8>,
    /// Message bytes in the open chunk (counted while it is below the configured size).
    chunk_bytes: u64,
    /// Size at which this writer closes the open chunk itself.
    chunk_limit: u64,
    /// The configured chunk size (the mcap writer closes chunks at it).
    chunk_size: u64,
    /// Wall-clock start, ns since the Unix epoch (log time = this + sim time).
    start_ns: u64,
}

fn channel_index(def: &ChannelDef) -> usize {
    schemas::CHANNELS
        .iter()
        .position(|c| c.topic == def.topic)
        .expect("every ChannelDef used by the writer is in CHANNELS")
}

fn check_finite(what: &str, values: &[f64]) -> Result<(), LogError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(LogError::InvalidInput(format!(
            "{what}[{i}] = {} is not finite: expected finite numbers",
            values[i]
        ))),
    }
}

/// The mcap crate takes the level as `u32` and hands it to zstd as
/// `level as i32`: a negative (fast) level travels as its two's-complement bits.
fn mcap_zstd_level(level: i32) -> u32 {
    level as u32
}

impl LogWriter {
    /// Creates `path` (truncating it) and writes header, schemas, channels and config.
    pub fn create(path: impl AsRef<Path>, options: &LogOptions) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        if options.chunk_size_bytes < 1024 {
            return Err(LogError::InvalidInput(format!(
                "chunk_size_bytes = {} is too small: expected at least 1024",
                options.chunk_size_bytes
            )));
        }
        let file = File::create(&path).map_err(|e| LogError::io(&path, e))?;
        let opts = mcap::WriteOptions::new()
            .compression(options.compression.to_mcap())
            .chunk_size(Some(options.chunk_size_bytes))
            .compression_level(match options.compression {
                Compression::Zstd => mcap_zstd_level(options.zstd_level),
                _ => 0,
            })
            .library(options.library.clone())
            .profile("")
            // Chunks are assembled in memory and written in one piece, so a
            // crash never leaves a half-written chunk header behind.
            .disable_seeking(true);
        let mut writer = mcap::Writer::with_options(BufWriter::new(file), opts)
            .map_err(|e| LogError::mcap(&path, e))?;
        let mut channel_ids = [None; schemas::CHANNELS.len()];
        for (i, c) in schemas::CHANNELS.iter().enumerate() {
            if !optional_channel(c.topic).is_none_or(|(_, _, asked)| asked(options)) {
                continue;
            }
            let schema_id = writer
                .add_schema(c.schema_name, c.schema_encoding(), &c.schema_data())
                .map_err(|e| LogError::mcap(&path, e))?;
            channel_ids[i] = Some(
                writer
                    .add_channel(schema_id, c.topic, c.message_encoding(), &BTreeMap::new())
                    .map_err(|e| LogError::mcap(&path, e))?,
            );
        }
        // Metadata closes the chunk holding schemas and channels: a reader of
        // a crashed file always finds them, and the start, before any message.
        let mut metadata = BTreeMap::new();
        if let Some(toml) = &options.config_toml {
            metadata.insert(schemas::CONFIG_METADATA_KEY.to_string(), toml.clone());
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: schemas::CONFIG_METADATA_NAME.to_string(),
                metadata,
            })
            .map_err(|e| LogError::mcap(&path, e))?;
        let start_ns = options.start_time_ns.unwrap_or_else(crate::clock::now_ns);
        writer
            .write_metadata(&mcap::records::Metadata {
                name: schemas::RECORDING_METADATA_NAME.to_string(),
                metadata: BTreeMap::from([
                    (
                        schemas::RECORDING_START_KEY.to_string(),
                        start_ns.to_string(),
                    ),
                    (
                        schemas::RECORDING_START_UTC_KEY.to_string(),
                        crate::clock::utc_rfc3339(start_ns),
                    ),
                ]),
            })
            .map_err(|e| LogError::mcap(&path, e))?;
        writer.flush().map_err(|e| LogError::mcap(&path, e))?;
        Ok(Self {
            path,
            writer,
            channel_ids,
            sequences: [0; schemas::CHANNELS.len()],
            joint_names: options.joint_names.clone(),
            episode: None,
            last_time_ns: None,
            stats: WriteStats::default(),
            json: Vec::with_capacity(128 * 1024),
            chunk_bytes: 0,
            chunk_limit: FIRST_CHUNK_BYTES.min(options.chunk_size_bytes),
            chunk_size: options.chunk_size_bytes,
            start_ns,
        })
    }

    /// The recording's wall-clock start, ns since the Unix epoch (log time = this + sim time).
    pub fn start_time_ns(&self) -> u64 {
        self.start_ns
    }

    /// Path of the file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What has been written so far.
    pub fn stats(&self) -> WriteStats {
        self.stats
    }

    fn check_time(&mut self, time_ns: u64) -> Result<(), LogError> {
        if let Some(last) = self.last_time_ns {
            if time_ns < last {
                return Err(LogError::InvalidInput(format!(
                    "time_ns = {time_ns} goes back in time: expected >= {last} (the previous message)"
                )));
            }
        }
        self.last_time_ns = Some(time_ns);
        Ok(())
    }

    fn write_json<T: serde::Serialize>(
        &mut self,
        def: &ChannelDef,
        time_ns: u64,
        msg: &T,
    ) -> Result<(), LogError> {
        self.json.clear();
        serde_json::to_writer(&mut self.json, msg)
            .map_err(|e| LogError::InvalidInput(format!("{}: cannot encode: {e}", def.topic)))?;
        self.write_encoded(def, time_ns)
    }

    /// Writes the message already encoded in `self.json` (JSON or protobuf).
    fn write_encoded(&mut self, def: &ChannelDef, time_ns: u64) -> Result<(), LogError> {
        let i = channel_index(def);
        let Some(channel_id) = self.channel_ids[i] else {
            let option = optional_channel(def.topic).map_or("?", |(_, name, _)| name);
            return Err(LogError::InvalidInput(format!(
                "{} is not declared in this log (LogOptions.{option} = false): expected no \
                 such messages, or a writer created with {option} = true",
                def.topic
            )));
        };
        let log_time = self.start_ns.checked_add(time_ns).ok_or_else(|| {
            LogError::InvalidInput(format!(
                "{}: sim time {time_ns} ns + start {} ns overflows u64 ns: expected a sim \
                 time below {} ns",
                def.topic,
                self.start_ns,
                u64::MAX - self.start_ns
            ))
        })?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequences[i],
            log_time,
            publish_time: log_time,
        };
        self.sequences[i] = self.sequences[i].wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, &self.json)
            .map_err(|e| LogError::mcap(&self.path, e))?;
        self.stats.messages += 1;
        if self.chunk_limit < self.chunk_size {
            self.chunk_bytes += self.json.len() as u64 + MESSAGE_RECORD_OVERHEAD;
            if self.chunk_bytes >= self.chunk_limit {
                self.close_chunk()?;
                self.chunk_limit = (self.chunk_limit * 2).min(self.chunk_size);
            }
        }
        Ok(())
    }

    /// Closes the open chunk (it reaches the file whole).
    fn close_chunk(&mut self) -> Result<(), LogError> {
        self.chunk_bytes = 0;
        self.writer
            .flush()
            .map_err(|e| LogError::mcap(&self.path, e))
    }

    fn episode_message(&self, event: &str, time_ns: u64, outcome: &str) -> schemas::Episode {
        let e = self.episode.as_ref().expect("checked by callers");
        schemas::Episode {
            timestamp: Time::from_ns(time_ns),
            index: e.index,
            event: event.to_string(),
            phantom_seed: e.phantom_seed,
            start_pose: schemas::EpisodePose {
                frame_id: schemas::BASE_FRAME.to_string(),
                position: e.start_position,
                orientation: e.start_orientation,
            },
            outcome: outcome.to_string(),
        }
    }

    /// Starts an episode; the previous one must have been ended.
    pub fn begin_episode(&mut self, start: EpisodeStart) -> Result<(), LogError> {
        if let Some(open) = &self.episode {
            return Err(LogError::InvalidInput(format!(
                "begin_episode({}) while episode {} is still open: call end_episode first",
                start.index, open.index
            )));
        }
        check_finite("start_position", &start.start_position)?;
        check_finite("start_orientation", &start.start_orientation)?;
        self.check_time(start.time_ns)?;
        // A new episode starts over with small chunks (the last one was closed by end_episode).
        self.chunk_limit = FIRST_CHUNK_BYTES.min(self.chunk_size);
        let t = start.time_ns;
        self.episode = Some(start);
        let msg = self.episode_message("start", t, "");
        self.write_json(&schemas::EPISODE, t, &msg)?;
        self.stats.episodes += 1;
        Ok(())
    }

    /// Ends the open episode with its outcome (e.g. `reached`, `timeout`) and
    /// flushes, so a finished episode survives a later crash.
    pub fn end_episode(&mut self, time_ns: u64, outcome: &str) -> Result<(), LogError> {
        if self.episode.is_none() {
            return Err(LogError::InvalidInput(
                "end_episode without an open episode: call begin_episode first".into(),
            ));
        }
        self.check_time(time_ns)?;
        let msg = self.episode_message("end", time_ns, outcome);
        self.write_json(&schemas::EPISODE, time_ns, &msg)?;
        self.episode = None;
        self.flush()
    }

    /// Writes every message of one sample of the open episode.
    pub fn write_sample(&mut self, v: &SampleView<'_>) -> Result<(), LogError> {
        if self.episode.is_none() {
            return Err(LogError::InvalidInput(
                "write_sample without an open episode: call begin_episode first".into(),
            ));
        }
        let s = v.sample;
        let expected = v.width as usize * v.height as usize;
        if v.image.len() != expected || expected == 0 {
            return Err(LogError::InvalidInput(format!(
                "image has {} bytes: expected width * height = {} * {} = {expected} (> 0)",
                v.image.len(),
                v.width,
                v.height
            )));
        }
        let n = self.joint_names.len();
        if s.joints.len() != n || s.joint_velocities.len() != n {
            return Err(LogError::InvalidInput(format!(
                "{} joint positions and {} velocities: expected {n} each (LogOptions::joint_names)",
                s.joints.len(),
                s.joint_velocities.len()
            )));
        }
        check_finite("position", &s.position)?;
        check_finite("orientation", &s.orientation)?;
        check_finite("joint_positions", &s.joints)?;
        check_finite("joint_velocities", &s.joint_velocities)?;
        check_finite("wrench", &s.wrench)?;
        check_finite("action", &v.action.action)?;
        check_finite(
            "label",
            &[
                s.label.distance_m,
                s.label.angle_rad,
                s.label.centroid_offset_mm,
            ],
        )?;
        if let Some(q) = v.quality {
            if !(0.0..=1.0).contains(&q) {
                return Err(LogError::InvalidInput(format!(
                    "quality q = {q} is out of range: expected a number in [0, 1]"
                )));
            }
        }
        self.check_time(v.time_ns)?;
        let t = v.time_ns;
        let ts = Time::from_ns(t);

        self.json.clear();
        crate::proto::encode_raw_image(
            &mut self.json,
            t,
            schemas::PROBE_FRAME,
            v.width,
            v.height,
            "mono8",
            v.width,
            v.image,
        );
        self.write_encoded(&schemas::IMAGE, t)?;

        let pose = schemas::PoseInFrame {
            timestamp: ts,
            frame_id: schemas::BASE_FRAME.into(),
            pose: schemas::Pose {
                position: schemas::Vector3::from_array(s.position),
                orientation: schemas::Quaternion::from_wxyz(s.orientation),
            },
        };
        self.write_json(&schemas::PROBE_POSE, t, &pose)?;

        let tf = schemas::FrameTransforms {
            transforms: v
                .transforms
                .iter()
                .map(|l| {
                    let v = l.transform.translation.vector;
                    schemas::FrameTransform {
                        timestamp: ts,
                        parent_frame_id: l.parent.to_string(),
                        child_frame_id: l.child.to_string(),
                        translation: schemas::Vector3::from_array([v.x, v.y, v.z]),
                        rotation: schemas::Quaternion::from_wxyz(us_core::quat::to_wxyz(
                            &l.transform.rotation,
                        )),
                    }
                })
                .collect(),
        };
        self.write_json(&schemas::TF, t, &tf)?;

        let joints = schemas::JointState {
            timestamp: ts,
            name: self.joint_names.clone(),
            position: s.joints.to_vec(),
            velocity: s.joint_velocities.to_vec(),
        };
        self.write_json(&schemas::JOINT_STATE, t, &joints)?;

        let w = s.wrench;
        let wrench = schemas::Wrench {
            timestamp: ts,
            frame_id: schemas::FT_SENSOR_FRAME.into(),
            force: [w[0], w[1], w[2]],
            torque: [w[3], w[4], w[5]],
        };
        self.write_json(&schemas::WRENCH, t, &wrench)?;

        let a = v.action.action;
        let action = schemas::Action {
            timestamp: ts,
            frame_id: schemas::BASE_FRAME.into(),
            dp: [a[0], a[1], a[2]],
            d_o: [a[3], a[4], a[5], a[6]],
            executed: v.action.executed,
            translation_clamps: v.action.translation_clamps,
            rotation_clamps: v.action.rotation_clamps,
        };
        self.write_json(&schemas::ACTION, t, &action)?;

        let label = schemas::Label {
            timestamp: ts,
            acceptable: s.label.acceptable,
            distance_m: s.label.distance_m,
            angle_rad: s.label.angle_rad,
            centroid_offset_mm: s.label.centroid_offset_mm,
        };
        self.write_json(&schemas::LABEL, t, &label)?;

        if let Some(q) = v.quality {
            let quality = schemas::Quality { timestamp: ts, q };
            self.write_json(&schemas::QUALITY, t, &quality)?;
        }
        self.stats.samples += 1;
        Ok(())
    }

    /// Writes the latency of control period `period` at `time_ns`, the sim time of the
    /// observation its command acted on (the writer must declare `loop_latency`).
    pub fn write_loop_latency(
        &mut self,
        time_ns: u64,
        period: u64,
        latency_s: f64,
    ) -> Result<(), LogError> {
        if self.episode.is_none() {
            return Err(LogError::InvalidInput(
                "write_loop_latency without an open episode: call begin_episode first".into(),
            ));
        }
        if !(latency_s.is_finite() && latency_s >= 0.0) {
            return Err(LogError::InvalidInput(format!(
                "loop latency {latency_s} s of period {period}: expected a finite number >= 0"
            )));
        }
        self.check_time(time_ns)?;
        let msg = schemas::LoopLatency {
            timestamp: Time::from_ns(time_ns),
            period,
            latency_s,
        };
        self.write_json(&schemas::LOOP_LATENCY, time_ns, &msg)
    }

    /// Closes the current chunk and pushes everything written so far to the OS.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.close_chunk()
    }

    /// Writes summary and footer and closes the file. An open episode is
    /// left without an end event (readers report it as unfinished).
    pub fn finish(mut self) -> Result<WriteStats, LogError> {
        self.writer
            .finish()
            .map_err(|e| LogError::mcap(&self.path, e))?;
        Ok(self.stats)
    }
}
