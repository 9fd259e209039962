//! The logger node: subscribes to every topic of the session and writes one
//! MCAP file through [`us_log::LogWriter`], with the same channels, schemas
//! and per-sample mapping as the offline recorder
//! ([`us_record::write_sample`]) and the config embedded.
//!
//! A sample is written once its five parts (image, pose, wrench, joint
//! state, sample meta) have arrived and the *next* sample of the same
//! episode has too: as in the recorder, a state's logged action is the
//! motion actually executed to the next sample, and an episode's last state
//! (which has no next one) is not logged, and counted as such
//! ([`LoggerReport::final_states`]): per episode, the sim's published samples
//! are the logged ones plus that final state plus the lost ones. Topics are drained data first,
//! episode events second: the sim announces an episode before its samples
//! and ends it after them, so whatever data the logger holds, the events
//! around it are already in.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use us_core::config::Config;
use us_core::robot::Robot;
use us_core::Sample;
use us_log::{log_options, EpisodeStart, LogWriter};
use us_record::write_sample;

use super::sample::SampleMessages;
use super::{
    EpisodeEvent, EpisodeMsg, NodeKind, Outcome, RoleLock, SampleMetaMsg, StopFlag, PEER_TIMEOUT,
    POLL,
};
use crate::ipc::{
    ImageSubscriber, IpcConfig, IpcNode, JointStateMsg, ProbePoseMsg, QualityMsg, TopicSubscriber,
    WrenchMsg,
};

/// What the logger wrote.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LoggerReport {
    /// The MCAP file.
    pub path: PathBuf,
    /// Episodes written.
    pub episodes: u64,
    /// Samples written.
    pub samples: u64,
    /// Samples the sim published in the episodes that ended (from their end events).
    pub published: u64,
    /// Episodes' last states, not logged by design (no next sample, so no executed action).
    pub final_states: u64,
    /// Samples published but neither logged nor a final state: `published - samples -
    /// final_states` over the ended episodes (dropped in IPC or incomplete). 0 in a healthy session.
    pub lost: u64,
    /// MCAP messages written.
    pub messages: u64,
    /// Samples not logged because a part of them (or of the next one) was dropped: 0 in a
    /// healthy session.
    pub incomplete: u64,
    /// Gaps in the sim's sample sequence (samples lost before reaching the logger).
    pub sequence_gaps: u64,
}

/// The parts of one sample received so far, keyed by its time in `LoggerNode::pending`.
#[derive(Default)]
struct Partial {
    image: Option<Vec<u8>>,
    pose: Option<ProbePoseMsg>,
    wrench: Option<WrenchMsg>,
    joints: Option<JointStateMsg>,
    meta: Option<SampleMetaMsg>,
}

/// A sample with every part in: the sample, its image and the session's stamp on it.
struct Complete {
    sample: Sample,
    image: Vec<u8>,
    meta: SampleMetaMsg,
}

impl Partial {
    /// True if `self` has some part that `earlier` lacks.
    fn has_part_missing_in(&self, earlier: &Partial) -> bool {
        (self.image.is_some() && earlier.image.is_none())
            || (self.pose.is_some() && earlier.pose.is_none())
            || (self.wrench.is_some() && earlier.wrench.is_none())
            || (self.joints.is_some() && earlier.joints.is_none())
            || (self.meta.is_some() && earlier.meta.is_none())
    }

    fn is_complete(&self) -> bool {
        self.image.is_some()
            && self.pose.is_some()
            && self.wrench.is_some()
            && self.joints.is_some()
            && self.meta.is_some()
    }

    fn complete(&mut self) -> Option<Complete> {
        if !self.is_complete() {
            return None;
        }
        let messages = SampleMessages {
            pose: self.pose?,
            wrench: self.wrench?,
            joints: self.joints?,
            meta: self.meta?,
        };
        Some(Complete {
            sample: messages.sample(),
            image: self.image.take()?,
            meta: messages.meta,
        })
    }
}

/// True if the earliest pending sample can never complete: a later sample already has a
/// part it lacks (each topic arrives in time order, so that part was dropped).
fn first_is_lost(pending: &BTreeMap<u64, Partial>) -> bool {
    let mut it = pending.values();
    let Some(first) = it.next() else {
        return false;
    };
    !first.is_complete() && it.any(|p| p.has_part_missing_in(first))
}

/// Creates the log file, failing if it exists: two loggers never share one
/// file (their samples would interleave, and go back in time), and a
/// finished log is never overwritten.
fn claim_log_file(path: &Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create log directory {}", dir.display()))?;
    }
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => anyhow::bail!(
            "log file {} already exists (another logger writes it, or an earlier run left it): \
             expected a new file; remove it or log elsewhere",
            path.display()
        ),
        Err(e) => Err(e).with_context(|| format!("cannot create log file {}", path.display())),
    }
}

/// `path`, or if that exists the first free `<stem>-2.<ext>`, `<stem>-3.<ext>`, ...
/// (up to 9999); the name is not claimed, [`LoggerNode::new`] does that.
pub fn free_log_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().unwrap_or_default().to_string_lossy();
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    std::iter::once(path.to_path_buf())
        .chain((2..10_000).map(|n| path.with_file_name(format!("{stem}-{n}{ext}"))))
        .find(|p| !p.exists())
        .unwrap_or_else(|| path.to_path_buf())
}

/// The logger node (see the module docs).
pub struct LoggerNode {
    writer: Option<LogWriter>,
    robot: Robot,
    images: ImageSubscriber,
    poses: TopicSubscriber<ProbePoseMsg>,
    wrenches: TopicSubscriber<WrenchMsg>,
    joints: TopicSubscriber<JointStateMsg>,
    meta: TopicSubscriber<SampleMetaMsg>,
    quality: TopicSubscriber<QualityMsg>,
    /// `/us/quality` is declared in the log (the config names a quality network).
    quality_declared: bool,
    episodes: TopicSubscriber<EpisodeMsg>,
    pending: BTreeMap<u64, Partial>,
    qualities: BTreeMap<u64, f64>,
    events: BTreeMap<u64, (Option<EpisodeMsg>, Option<EpisodeMsg>)>,
    open: Option<u64>,
    held: Option<Complete>,
    last_sequence: Option<u64>,
    last_data: Instant,
    /// Samples written in the open episode.
    episode_samples: u64,
    /// The last control period whose loop latency was written.
    latency_period: Option<u64>,
    report: LoggerReport,
    node: IpcNode,
    // After the node: the role is released once every port of it is gone.
    _role: RoleLock,
}

impl LoggerNode {
    /// Creates the MCAP file `path` (config embedded; an existing file is an
    /// error) and opens the logger's ports under `ipc`; a logger already
    /// running on the prefix is an error naming it.
    pub fn new(cfg: &Config, ipc: &IpcConfig, path: &Path) -> anyhow::Result<Self> {
        // Before the file: a second logger on this prefix must not create (or clobber) one.
        let role = RoleLock::acquire(ipc, NodeKind::Logger)?;
        let robot = Robot::ur5e_probe();
        let options = us_log::LogOptions {
            loop_latency: true,
            ..log_options(cfg, robot.joint_names().to_vec())?
        };
        claim_log_file(path)?;
        let writer = LogWriter::create(path, &options)
            .with_context(|| format!("creating the session log {}", path.display()))?;
        let node = IpcNode::open(ipc, "us_logger")?;
        Ok(Self {
            writer: Some(writer),
            robot,
            images: node.image_subscriber()?,
            poses: node.subscriber()?,
            wrenches: node.subscriber()?,
            joints: node.subscriber()?,
            meta: node.subscriber()?,
            quality: node.subscriber()?,
            quality_declared: options.quality,
            // Last: the sim starts once this exists (see sim::PEERS).
            episodes: node.subscriber()?,
            pending: BTreeMap::new(),
            qualities: BTreeMap::new(),
            events: BTreeMap::new(),
            open: None,
            held: None,
            last_sequence: None,
            last_data: Instant::now(),
            episode_samples: 0,
            latency_period: None,
            report: LoggerReport {
                path: path.to_path_buf(),
                ..LoggerReport::default()
            },
            node,
            _role: role,
        })
    }

    fn drain_data(&mut self) -> anyhow::Result<bool> {
        let mut any = false;
        while let Some(s) = self.images.receive()? {
            let t = s.header().time_ns;
            self.pending.entry(t).or_default().image = Some(s.pixels().to_vec());
            any = true;
        }
        while let Some(m) = self.poses.receive()? {
            self.pending.entry(m.time_ns).or_default().pose = Some(m);
            any = true;
        }
        while let Some(m) = self.wrenches.receive()? {
            self.pending.entry(m.time_ns).or_default().wrench = Some(m);
            any = true;
        }
        while let Some(m) = self.joints.receive()? {
            self.pending.entry(m.time_ns).or_default().joints = Some(m);
            any = true;
        }
        while let Some(m) = self.meta.receive()? {
            if let Some(last) = self.last_sequence {
                if m.sequence > last + 1 {
                    self.report.sequence_gaps += m.sequence - last - 1;
                }
            }
            self.last_sequence = Some(m.sequence);
            self.pending.entry(m.time_ns).or_default().meta = Some(m);
            any = true;
        }
        while let Some(q) = self.quality.receive()? {
            self.qualities.insert(q.time_ns, q.quality);
        }
        if any {
            self.last_data = Instant::now();
        }
        Ok(any)
    }

    /// Drains the episode topic; true once the session has ended.
    fn drain_events(&mut self) -> anyhow::Result<bool> {
        let mut ended = false;
        while let Some(e) = self.episodes.receive()? {
            match e.event()? {
                EpisodeEvent::Begin => self.events.entry(e.index).or_default().0 = Some(e),
                EpisodeEvent::End => self.events.entry(e.index).or_default().1 = Some(e),
                EpisodeEvent::SessionEnd => ended = true,
            }
        }
        Ok(ended)
    }

    fn writer(&mut self) -> anyhow::Result<&mut LogWriter> {
        self.writer.as_mut().context("the log is already finished")
    }

    fn close_episode(&mut self, index: u64) -> anyhow::Result<()> {
        let end = self.events.get(&index).and_then(|e| e.1).with_context(|| {
            format!("episode {index} has samples of a later episode after it but no end event")
        })?;
        // The held (last) state has no next one: not logged, as in the recorder.
        let final_state = u64::from(self.held.take().is_some());
        self.report.final_states += final_state;
        self.report.published += end.samples;
        self.report.lost += end
            .samples
            .saturating_sub(self.episode_samples + final_state);
        self.episode_samples = 0;
        let outcome = Outcome::from_wire(end.outcome).as_str();
        self.writer()?.end_episode(end.time_ns, outcome)?;
        self.events.remove(&index);
        self.open = None;
        self.report.episodes += 1;
        Ok(())
    }

    fn process(&mut self) -> anyhow::Result<()> {
        loop {
            let Some((&t, first)) = self.pending.iter().next() else {
                return Ok(());
            };
            if !first.is_complete() {
                // Each topic arrives in time order: a part that a later sample already has
                // will never come for this one (a full buffer dropped it). Drop the sample,
                // and the held state before it, whose action (motion to it) is now unknown.
                if !first_is_lost(&self.pending) {
                    return Ok(());
                }
                self.pending.remove(&t);
                self.report.incomplete += 1 + u64::from(self.held.take().is_some());
                continue;
            }
            let Some(c) = self.pending.remove(&t).and_then(|mut p| p.complete()) else {
                return Ok(());
            };
            let episode = c.meta.episode;
            if self.open != Some(episode) {
                if let Some(prev) = self.open {
                    self.close_episode(prev)?;
                }
                let begin = self
                    .events
                    .get(&episode)
                    .and_then(|e| e.0)
                    .with_context(|| {
                        format!("samples of episode {episode} arrived before its begin event")
                    })?;
                let index = u32::try_from(begin.index).context("episode index exceeds u32")?;
                self.writer()?.begin_episode(EpisodeStart {
                    index,
                    time_ns: begin.time_ns,
                    phantom_seed: begin.phantom_seed,
                    start_position: begin.start_position,
                    start_orientation: begin.start_orientation,
                })?;
                self.open = Some(episode);
            } else if let Some(prev) = self.held.take() {
                let m = &c.meta;
                let t_prev = prev.sample.time_ns;
                // q from a policy whose network this config does not name has no channel.
                let quality = self
                    .qualities
                    .get(&t_prev)
                    .copied()
                    .filter(|_| self.quality_declared);
                let w = self
                    .writer
                    .as_mut()
                    .context("the log is already finished")?;
                // As in the recorder, prev's action is the motion executed to this sample.
                write_sample(
                    w,
                    &self.robot,
                    t_prev,
                    &prev.sample,
                    &prev.image,
                    &c.sample,
                    quality,
                )?;
                // The first sample of a period carries its command's latency; the command
                // acted on `prev`, so it is logged at prev's time.
                if self.latency_period != Some(m.period) && m.command_latency_s.is_finite() {
                    w.write_loop_latency(t_prev, m.period, m.command_latency_s)?;
                    self.latency_period = Some(m.period);
                }
                self.qualities = self.qualities.split_off(&(t_prev + 1));
                self.report.samples += 1;
                self.episode_samples += 1;
            }
            self.held = Some(c);
        }
    }

    /// One pass: drains every topic and writes what became complete; true once the session ended.
    pub fn step(&mut self) -> anyhow::Result<bool> {
        self.drain_data()?;
        let ended = self.drain_events()?;
        if ended {
            // Everything was published before the session end: one more drain gets the rest.
            self.drain_data()?;
        }
        self.process()?;
        Ok(ended)
    }

    /// Closes the last episode and finishes the file.
    pub fn finish(mut self) -> anyhow::Result<LoggerReport> {
        if let Some(open) = self.open {
            let has_end = self.events.get(&open).is_some_and(|e| e.1.is_some());
            if has_end {
                self.close_episode(open)?;
            } else {
                // The sim stopped mid-episode: keep its samples, marked as such.
                let t = self.held.take().map_or(0, |h| h.sample.time_ns);
                self.writer()?.end_episode(t, "aborted")?;
                self.report.episodes += 1;
            }
        }
        self.report.incomplete += self.pending.len() as u64;
        let w = self.writer.take().context("the log is already finished")?;
        let stats = w.finish()?;
        self.report.messages = stats.messages;
        Ok(self.report)
    }

    /// Logs until the session ends (or `stop`), then finishes the file.
    pub fn run(mut self, stop: &StopFlag) -> anyhow::Result<LoggerReport> {
        loop {
            if self.step()? {
                return self.finish();
            }
            if stop.is_stopped() {
                // Keep what was logged: a finished file beats a footer-less one.
                let _ = self.finish();
                anyhow::bail!("logger stopped before the session ended");
            }
            if self.last_data.elapsed() > PEER_TIMEOUT {
                let _ = self.finish();
                anyhow::bail!(
                    "no data from the sim for {PEER_TIMEOUT:?}: is `us-runtime node sim` running \
                     on the same prefix?"
                );
            }
            self.node.wait(POLL);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn partial(image: bool, wrench: bool) -> Partial {
        Partial {
            image: image.then(Vec::new),
            pose: Some(ProbePoseMsg::default()),
            wrench: wrench.then(WrenchMsg::default),
            joints: Some(JointStateMsg::default()),
            meta: Some(SampleMetaMsg::default()),
        }
    }

    #[test]
    fn a_sample_missing_a_part_a_later_one_has_is_lost() {
        let mut pending = BTreeMap::new();
        pending.insert(1, partial(true, false)); // its wrench was dropped ...
        assert!(!first_is_lost(&pending), "alone, it may still complete");
        pending.insert(2, partial(false, false)); // ... or is merely late
        assert!(!first_is_lost(&pending), "nothing later has a wrench yet");
        pending.insert(3, partial(false, true)); // a later wrench: sample 1's never comes
        assert!(first_is_lost(&pending));
        pending.insert(1, partial(true, true));
        assert!(!first_is_lost(&pending), "a complete sample is never lost");
    }
}
