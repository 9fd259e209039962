//! [`read_episodes`]: a recording as per-episode columnar arrays, the form
//! the training side wants (one contiguous buffer per field, sample-major).
//!
//! A sample is the set of messages sharing one sim time inside an episode;
//! it is kept only when image, pose, joints, wrench, action and label are
//! all present (a crash can cut the last one short). `/us/quality` is
//! optional (NaN where absent).
//!
//! Times are the sim times the messages carry (their `timestamp`, inside
//! CRC-checked chunks), not their MCAP log times, which add the recording's
//! wall-clock start: a damaged or missing `us.recording` record cannot shift them.

use std::path::Path;

use serde::Deserialize;

use crate::reader::{self, ChannelInfo, Problem, ProblemKind, ScanReport};
use crate::schemas;
use crate::LogError;

/// One episode, columnar; `n` samples, arrays sample-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeData {
    /// Episode index.
    pub index: u32,
    /// Phantom seed.
    pub phantom_seed: u64,
    /// Episode start time, ns.
    pub start_time_ns: u64,
    /// Episode end time, ns (`None` if the recording stopped inside the episode).
    pub end_time_ns: Option<u64>,
    /// Outcome from the end event (`None` if unfinished).
    pub outcome: Option<String>,
    /// Probe position in base at the start, m.
    pub start_position: [f64; 3],
    /// Probe orientation `[w, x, y, z]` at the start.
    pub start_orientation: [f64; 4],
    /// Samples.
    pub n: usize,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Sample times, ns `[n]`.
    pub time_ns: Vec<u64>,
    /// Images, mono8 `[n * height * width]`.
    pub images: Vec<u8>,
    /// Probe position in base, m `[n * 3]`.
    pub position: Vec<f64>,
    /// Probe orientation in base `[w, x, y, z]` `[n * 4]`.
    pub orientation: Vec<f64>,
    /// Wrench `[fx, fy, fz, tx, ty, tz]` in ft_sensor `[n * 6]`.
    pub wrench: Vec<f64>,
    /// Executed action `[dpx, dpy, dpz, dow, dox, doy, doz]` `[n * 7]`.
    pub action: Vec<f64>,
    /// Action executed as asked `[n]`.
    pub action_executed: Vec<bool>,
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Joint angles, rad `[n * joints]`.
    pub joints: Vec<f64>,
    /// Joint velocities, rad/s `[n * joints]`.
    pub joint_velocities: Vec<f64>,
    /// Label: acceptable standard plane `[n]`.
    pub label: Vec<bool>,
    /// Label: plane distance, m `[n]`.
    pub label_distance_m: Vec<f64>,
    /// Label: plane angle, rad `[n]`.
    pub label_angle_rad: Vec<f64>,
    /// Label: centroid offset, mm `[n]`.
    pub label_centroid_offset_mm: Vec<f64>,
    /// q(s) `[n]`, NaN where not logged.
    pub quality: Vec<f64>,
}

/// A message decoded into what the columns need.
enum Msg {
    Episode(schemas::Episode),
    /// An image: its size and where its pixels are in the message payload
    /// (protobuf), or the pixels themselves (JSON, base64-decoded).
    Image {
        w: u32,
        h: u32,
        pixels: Pixels,
    },
    Pose([f64; 3], [f64; 4]),
    Joints(schemas::JointState),
    Wrench([f64; 6]),
    Action([f64; 7], bool),
    Label(schemas::Label),
    Quality(f64),
    Other,
    Bad(String),
}

/// Where an image's pixels are.
enum Pixels {
    /// A range of the message payload (protobuf `bytes`): copied once,
    /// straight into the episode's image column.
    InPayload(std::ops::Range<usize>),
    /// Decoded already (JSON recordings, base64 text).
    Owned(Vec<u8>),
}

/// `foxglove.RawImage` as JSON (recordings written before `/us/image` was
/// protobuf): `data` is the base64 of the pixels.
#[derive(Deserialize)]
struct JsonRawImage<'a> {
    timestamp: Option<schemas::Time>,
    width: u32,
    height: u32,
    #[serde(borrow)]
    encoding: std::borrow::Cow<'a, str>,
    #[serde(borrow)]
    data: std::borrow::Cow<'a, str>,
}

fn check_image(c: &ChannelInfo, encoding: &str, len: usize, w: u32, h: u32) -> Result<(), String> {
    if encoding != "mono8" || len != w as usize * h as usize {
        return Err(format!(
            "{}: {len} bytes of {encoding:?} for {w}x{h}: expected mono8 with width*height bytes",
            c.topic
        ));
    }
    Ok(())
}

fn decode_image(c: &ChannelInfo, data: &[u8]) -> Result<(Option<u64>, Msg), String> {
    if c.message_encoding == schemas::PROTOBUF_ENCODING {
        let m = crate::proto::decode_raw_image(data)
            .map_err(|e| format!("{} ({}): {e}", c.topic, c.schema_name))?;
        check_image(c, m.encoding, m.data.len(), m.width, m.height)?;
        return Ok((
            Some(m.time_ns),
            Msg::Image {
                w: m.width,
                h: m.height,
                pixels: Pixels::InPayload(m.data),
            },
        ));
    }
    let m: JsonRawImage = serde_json::from_slice(data)
        .map_err(|e| format!("{} ({}): {e}", c.topic, c.schema_name))?;
    let bytes = base64_simd::STANDARD
        .decode_to_vec(m.data.as_bytes())
        .map_err(|e| format!("{}: image data is not base64: {e}", c.topic))?;
    check_image(c, &m.encoding, bytes.len(), m.width, m.height)?;
    Ok((
        m.timestamp.map(schemas::Time::to_ns),
        Msg::Image {
            w: m.width,
            h: m.height,
            pixels: Pixels::Owned(bytes),
        },
    ))
}

/// A message's sim time (its `timestamp`; `None` where it has none) and what it holds.
type Timed = (Option<u64>, Msg);

fn decode(c: &ChannelInfo, _t: u64, data: &[u8]) -> Timed {
    fn parse<'a, T: Deserialize<'a>>(c: &ChannelInfo, data: &'a [u8]) -> Result<T, String> {
        serde_json::from_slice(data).map_err(|e| format!("{} ({}): {e}", c.topic, c.schema_name))
    }
    let at = |t: schemas::Time| Some(t.to_ns());
    let r = match c.topic.as_str() {
        t if t == schemas::IMAGE.topic => decode_image(c, data),
        t if t == schemas::PROBE_POSE.topic => parse::<schemas::PoseInFrame>(c, data).map(|m| {
            (
                at(m.timestamp),
                Msg::Pose(m.pose.position.to_array(), m.pose.orientation.to_wxyz()),
            )
        }),
        t if t == schemas::JOINT_STATE.topic => {
            parse::<schemas::JointState>(c, data).map(|m| (at(m.timestamp), Msg::Joints(m)))
        }
        t if t == schemas::WRENCH.topic => parse::<schemas::Wrench>(c, data).map(|m| {
            let (f, q) = (m.force, m.torque);
            (
                at(m.timestamp),
                Msg::Wrench([f[0], f[1], f[2], q[0], q[1], q[2]]),
            )
        }),
        t if t == schemas::ACTION.topic => parse::<schemas::Action>(c, data).map(|m| {
            let (p, o) = (m.dp, m.d_o);
            (
                at(m.timestamp),
                Msg::Action([p[0], p[1], p[2], o[0], o[1], o[2], o[3]], m.executed),
            )
        }),
        t if t == schemas::LABEL.topic => {
            parse::<schemas::Label>(c, data).map(|m| (at(m.timestamp), Msg::Label(m)))
        }
        t if t == schemas::QUALITY.topic => {
            parse::<schemas::Quality>(c, data).map(|m| (at(m.timestamp), Msg::Quality(m.q)))
        }
        t if t == schemas::EPISODE.topic => {
            parse::<schemas::Episode>(c, data).map(|m| (at(m.timestamp), Msg::Episode(m)))
        }
        _ => Ok((None, Msg::Other)),
    };
    r.unwrap_or_else(|why| (None, Msg::Bad(why)))
}

/// The messages of one sample gathered so far.
///
/// The image's pixels are appended to the open episode's image column as
/// soon as they arrive (the payload they live in is gone by the time the
/// sample is complete); `image` remembers where, and an incomplete sample
/// truncates them away again.
#[derive(Default)]
struct Pending {
    time_ns: u64,
    /// Width, height and the offset of the pixels in the episode's `images`.
    image: Option<(u32, u32, usize)>,
    pose: Option<([f64; 3], [f64; 4])>,
    joints: Option<schemas::JointState>,
    wrench: Option<[f64; 6]>,
    action: Option<([f64; 7], bool)>,
    label: Option<schemas::Label>,
    quality: Option<f64>,
    any: bool,
}

/// Builds the episodes from the ordered message stream.
#[derive(Default)]
struct Builder {
    episodes: Vec<EpisodeData>,
    open: Option<EpisodeData>,
    pending: Pending,
    incomplete_samples: u64,
    outside_episode: u64,
    bad_messages: Vec<String>,
}

impl Builder {
    fn flush_sample(&mut self) {
        let p = std::mem::take(&mut self.pending);
        if !p.any {
            return;
        }
        let Some(ep) = self.open.as_mut() else {
            self.outside_episode += 1;
            return;
        };
        // Drops the tentatively appended pixels of a sample that is not kept.
        let drop_image = |ep: &mut EpisodeData| {
            if let Some((_, _, at)) = p.image {
                ep.images.truncate(at);
            }
        };
        let (
            Some((w, h, _)),
            Some((pos, ori)),
            Some(joints),
            Some(wrench),
            Some((act, exe)),
            Some(label),
        ) = (p.image, p.pose, p.joints, p.wrench, p.action, p.label)
        else {
            drop_image(ep);
            self.incomplete_samples += 1;
            return;
        };
        if ep.n == 0 {
            ep.width = w;
            ep.height = h;
            ep.joint_names = joints.name.clone();
        }
        if (w, h) != (ep.width, ep.height) || joints.position.len() != ep.joint_names.len() {
            drop_image(ep);
            self.bad_messages.push(format!(
                "episode {} sample at t={} ns: image {w}x{h} / {} joints differ from the episode's {}x{} / {}",
                ep.index,
                p.time_ns,
                joints.position.len(),
                ep.width,
                ep.height,
                ep.joint_names.len()
            ));
            return;
        }
        ep.n += 1;
        ep.time_ns.push(p.time_ns);
        ep.position.extend_from_slice(&pos);
        ep.orientation.extend_from_slice(&ori);
        ep.joints.extend_from_slice(&joints.position);
        ep.joint_velocities.extend_from_slice(&joints.velocity);
        ep.wrench.extend_from_slice(&wrench);
        ep.action.extend_from_slice(&act);
        ep.action_executed.push(exe);
        ep.label.push(label.acceptable);
        ep.label_distance_m.push(label.distance_m);
        ep.label_angle_rad.push(label.angle_rad);
        ep.label_centroid_offset_mm.push(label.centroid_offset_mm);
        ep.quality.push(p.quality.unwrap_or(f64::NAN));
    }

    /// Takes one message: `log_t` is its log time less the recording start, `t` the sim
    /// time it carries (preferred: it is inside the CRC-checked chunk).
    fn push(&mut self, log_t: u64, payload: &[u8], (t, m): Timed) {
        let m = match m {
            Msg::Other => return,
            Msg::Bad(why) => {
                self.bad_messages.push(why);
                return;
            }
            m => m,
        };
        let t = t.unwrap_or(log_t);
        if self.pending.any && t != self.pending.time_ns {
            self.flush_sample();
        }
        let m = match m {
            Msg::Episode(e) => {
                self.flush_sample();
                self.on_episode(t, e);
                return;
            }
            m => m,
        };
        let p = &mut self.pending;
        match m {
            Msg::Image { w, h, pixels } => {
                if let Some(ep) = self.open.as_mut() {
                    // A second image at the same time replaces the first.
                    if let Some((_, _, at)) = p.image {
                        ep.images.truncate(at);
                    }
                    let at = ep.images.len();
                    let px = match &pixels {
                        Pixels::InPayload(r) => &payload[r.clone()],
                        Pixels::Owned(v) => &v[..],
                    };
                    ep.images.extend_from_slice(px);
                    p.image = Some((w, h, at));
                } else {
                    // Outside any episode: counted by flush_sample, not kept.
                    p.image = Some((w, h, 0));
                }
            }
            Msg::Pose(a, b) => p.pose = Some((a, b)),
            Msg::Joints(j) => p.joints = Some(j),
            Msg::Wrench(w) => p.wrench = Some(w),
            Msg::Action(a, e) => p.action = Some((a, e)),
            Msg::Label(l) => p.label = Some(l),
            Msg::Quality(q) => p.quality = Some(q),
            Msg::Episode(_) | Msg::Other | Msg::Bad(_) => unreachable!("handled above"),
        }
        p.time_ns = t;
        p.any = true;
    }

    fn on_episode(&mut self, t: u64, e: schemas::Episode) {
        match e.event.as_str() {
            "start" => {
                if let Some(unfinished) = self.open.take() {
                    self.episodes.push(unfinished);
                }
                self.open = Some(EpisodeData {
                    index: e.index,
                    phantom_seed: e.phantom_seed,
                    start_time_ns: t,
                    start_position: e.start_pose.position,
                    start_orientation: e.start_pose.orientation,
                    ..EpisodeData::default()
                });
            }
            "end" => match self.open.take() {
                Some(mut ep) if ep.index == e.index => {
                    ep.end_time_ns = Some(t);
                    ep.outcome = Some(e.outcome);
                    self.episodes.push(ep);
                }
                other => {
                    self.open = other;
                    self.bad_messages.push(format!(
                        "end of episode {} at t={t} ns without its start",
                        e.index
                    ));
                }
            },
            other => self.bad_messages.push(format!(
                "/us/episode event {other:?}: expected \"start\" or \"end\""
            )),
        }
    }

    fn finish(mut self) -> Self {
        self.flush_sample();
        if let Some(ep) = self.open.take() {
            self.episodes.push(ep);
        }
        self
    }
}

/// Everything [`read_episodes_with_report`] found.
#[derive(Clone, Debug)]
pub struct EpisodesRead {
    /// The episodes, in file order.
    pub episodes: Vec<EpisodeData>,
    /// The scan (damage, metadata, channels).
    pub report: ScanReport,
}

/// Reads every episode of a recording, recovering what it can from damaged
/// or unfinished files; [`EpisodesRead::report`] says what was lost.
pub fn read_episodes_with_report(path: impl AsRef<Path>) -> Result<EpisodesRead, LogError> {
    let path = path.as_ref();
    let mut b = Builder::default();
    let mut report = reader::scan(path, decode, |_, t, payload, m| b.push(t, payload, m))?;
    let b = b.finish();
    if b.incomplete_samples > 0 {
        report.problems.push(Problem {
            kind: ProblemKind::Truncated,
            offset: report.file_size,
            message: format!(
                "{} samples lack one of image/pose/joints/wrench/action/label: dropped",
                b.incomplete_samples
            ),
        });
    }
    if b.outside_episode > 0 {
        report.problems.push(Problem {
            kind: ProblemKind::BadMessage,
            offset: 0,
            message: format!("{} samples outside any episode: dropped", b.outside_episode),
        });
    }
    if let Some(first) = b.bad_messages.first() {
        report.problems.push(Problem {
            kind: ProblemKind::BadMessage,
            offset: 0,
            message: format!("{} bad messages, the first: {first}", b.bad_messages.len()),
        });
    }
    Ok(EpisodesRead {
        episodes: b.episodes,
        report,
    })
}

/// Reads every episode of a recording as columnar arrays.
///
/// Damaged or unfinished files give what could be recovered; only a file
/// from which nothing can be read is an error. Use
/// [`read_episodes_with_report`] to learn what was lost.
pub fn read_episodes(path: impl AsRef<Path>) -> Result<Vec<EpisodeData>, LogError> {
    let path = path.as_ref();
    let r = read_episodes_with_report(path)?;
    if r.report.messages == 0 && !r.report.problems.is_empty() {
        let why: Vec<&str> = r
            .report
            .problems
            .iter()
            .map(|p| p.message.as_str())
            .collect();
        return Err(LogError::Unreadable(format!(
            "{}: nothing readable: {}",
            path.display(),
            why.join("; ")
        )));
    }
    Ok(r.episodes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schemas::{Time, CHANNELS};
    use std::collections::BTreeMap;

    /// A recording in the older layout, `/us/image` as JSON with base64
    /// pixels, still reads (files recorded before the protobuf image channel).
    #[test]
    fn json_images_of_older_recordings_still_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("old.mcap");
        let mut w = mcap::Writer::new(std::io::BufWriter::new(
            std::fs::File::create(&path).unwrap(),
        ))
        .unwrap();
        let mut ids = BTreeMap::new();
        for c in CHANNELS {
            let schema = if c.topic == schemas::IMAGE.topic {
                "{}"
            } else {
                c.schema
            };
            let sid = w
                .add_schema(c.schema_name, "jsonschema", schema.as_bytes())
                .unwrap();
            let id = w
                .add_channel(sid, c.topic, "json", &BTreeMap::new())
                .unwrap();
            ids.insert(c.topic, id);
        }
        let ts = Time::from_ns(1_000);
        let pixels: Vec<u8> = (0..12u8).collect();
        let pose = schemas::Pose {
            position: schemas::Vector3::from_array([0.1, 0.2, 0.3]),
            orientation: schemas::Quaternion::from_wxyz([1.0, 0.0, 0.0, 0.0]),
        };
        let start = schemas::EpisodePose {
            frame_id: "base".into(),
            position: [0.1, 0.2, 0.3],
            orientation: [1.0, 0.0, 0.0, 0.0],
        };
        let episode = |event: &str, t: u64| schemas::Episode {
            timestamp: Time::from_ns(t),
            index: 0,
            event: event.into(),
            phantom_seed: 7,
            start_pose: start.clone(),
            outcome: if event == "end" { "reached" } else { "" }.into(),
        };
        let msgs: Vec<(&str, u64, serde_json::Value)> = vec![
            (
                schemas::EPISODE.topic,
                0,
                serde_json::to_value(episode("start", 0)).unwrap(),
            ),
            (
                schemas::IMAGE.topic,
                1_000,
                serde_json::json!({
                    "timestamp": ts, "frame_id": "probe", "width": 4, "height": 3,
                    "encoding": "mono8", "step": 4,
                    "data": base64_simd::STANDARD.encode_to_string(&pixels),
                }),
            ),
            (
                schemas::PROBE_POSE.topic,
                1_000,
                serde_json::to_value(schemas::PoseInFrame {
                    timestamp: ts,
                    frame_id: "base".into(),
                    pose,
                })
                .unwrap(),
            ),
            (
                schemas::JOINT_STATE.topic,
                1_000,
                serde_json::to_value(schemas::JointState {
                    timestamp: ts,
                    name: vec!["j".into()],
                    position: vec![0.5],
                    velocity: vec![0.0],
                })
                .unwrap(),
            ),
            (
                schemas::WRENCH.topic,
                1_000,
                serde_json::to_value(schemas::Wrench {
                    timestamp: ts,
                    frame_id: "ft_sensor".into(),
                    force: [0.0, 0.0, 5.0],
                    torque: [0.0; 3],
                })
                .unwrap(),
            ),
            (
                schemas::ACTION.topic,
                1_000,
                serde_json::to_value(schemas::Action {
                    timestamp: ts,
                    frame_id: "base".into(),
                    dp: [0.0; 3],
                    d_o: [0.0; 4],
                    executed: true,
                    translation_clamps: 0,
                    rotation_clamps: 0,
                })
                .unwrap(),
            ),
            (
                schemas::LABEL.topic,
                1_000,
                serde_json::to_value(schemas::Label {
                    timestamp: ts,
                    acceptable: true,
                    distance_m: 0.0,
                    angle_rad: 0.0,
                    centroid_offset_mm: 0.0,
                })
                .unwrap(),
            ),
            (
                schemas::EPISODE.topic,
                2_000,
                serde_json::to_value(episode("end", 2_000)).unwrap(),
            ),
        ];
        for (seq, (topic, t, v)) in msgs.into_iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ids[topic],
                sequence: seq as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &serde_json::to_vec(&v).unwrap())
                .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let r = read_episodes_with_report(&path).unwrap();
        assert!(r.report.problems.is_empty(), "{:?}", r.report.problems);
        let ep = &r.episodes[0];
        assert_eq!((ep.n, ep.width, ep.height), (1, 4, 3));
        assert_eq!(ep.images, pixels);
        assert_eq!(ep.outcome.as_deref(), Some("reached"));
    }
}
