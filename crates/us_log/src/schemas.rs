//! Topics, schemas and JSON message types of a `us` recording.
//!
//! `/us/image` is protobuf-encoded with Foxglove's official
//! `foxglove.RawImage` protobuf schema (see [`crate::proto`]): the pixels are
//! raw bytes in the message, which is what makes reading a recording fast.
//! Every other channel is JSON-encoded (`message_encoding = "json"`) with a
//! JSON Schema (`schema encoding = "jsonschema"`). Where Foxglove has a
//! well-known schema it is used under its exact name, so Foxglove's Image
//! and 3D panels show the recording as is: `foxglove.RawImage`,
//! `foxglove.PoseInFrame` and `foxglove.FrameTransforms`. The rest are `us.*`
//! schemas documented in `crates/us_log/schemas/*.json`.
//!
//! Quaternion convention: Foxglove messages (`/us/probe_pose`, `/tf`) carry
//! quaternions as objects `{x, y, z, w}`, as Foxglove requires; the `us.*`
//! messages carry them as arrays `[w, x, y, z]` like every other boundary of
//! the project. Both are written with `w >= 0`.

use serde::{Deserialize, Serialize};

/// Message encoding of the JSON channels.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of the JSON channels' schemas.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// Message encoding of the protobuf channels (`/us/image`).
pub const PROTOBUF_ENCODING: &str = "protobuf";

/// How a channel's messages are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// JSON messages, JSON Schema schema.
    Json,
    /// Protobuf messages, `FileDescriptorSet` schema.
    Protobuf,
}

/// Frame the image lives in.
pub const PROBE_FRAME: &str = "probe";
/// Frame of the probe pose and of the action's `dp`.
pub const BASE_FRAME: &str = "base";
/// Frame the wrench is expressed in.
pub const FT_SENSOR_FRAME: &str = "ft_sensor";

/// Metadata record name holding the run configuration.
pub const CONFIG_METADATA_NAME: &str = "us.config";
/// Key of the TOML text inside [`CONFIG_METADATA_NAME`].
pub const CONFIG_METADATA_KEY: &str = "toml";
/// Metadata record of the recording's wall-clock start (log time = start + sim time).
pub const RECORDING_METADATA_NAME: &str = "us.recording";
/// Key of the start, decimal ns since the Unix epoch, inside [`RECORDING_METADATA_NAME`].
pub const RECORDING_START_KEY: &str = "start_time_ns";
/// Key of the same start as an RFC 3339 UTC date, for people.
pub const RECORDING_START_UTC_KEY: &str = "start_utc";

/// One logged channel: topic, schema name, encoding and (JSON) schema text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChannelDef {
    /// Topic name.
    pub topic: &'static str,
    /// Schema name (Foxglove well-known or `us.*`).
    pub schema_name: &'static str,
    /// Message encoding.
    pub encoding: Encoding,
    /// JSON Schema of the messages (empty for protobuf channels).
    pub schema: &'static str,
}

impl ChannelDef {
    /// MCAP channel message encoding (`json` or `protobuf`).
    pub fn message_encoding(&self) -> &'static str {
        match self.encoding {
            Encoding::Json => MESSAGE_ENCODING,
            Encoding::Protobuf => PROTOBUF_ENCODING,
        }
    }

    /// MCAP schema encoding (`jsonschema` or `protobuf`).
    pub fn schema_encoding(&self) -> &'static str {
        match self.encoding {
            Encoding::Json => SCHEMA_ENCODING,
            Encoding::Protobuf => PROTOBUF_ENCODING,
        }
    }

    /// MCAP schema data: the JSON Schema text, or the serialized
    /// `FileDescriptorSet` of a protobuf schema.
    pub fn schema_data(&self) -> Vec<u8> {
        match self.encoding {
            Encoding::Json => self.schema.as_bytes().to_vec(),
            Encoding::Protobuf => crate::proto::raw_image_descriptor_set(),
        }
    }
}

/// `/us/image`: the B-mode image, `foxglove.RawImage` mono8, protobuf
/// (Foxglove's official `foxglove/RawImage.proto`, see [`crate::proto`]).
pub const IMAGE: ChannelDef = ChannelDef {
    topic: "/us/image",
    schema_name: "foxglove.RawImage",
    encoding: Encoding::Protobuf,
    schema: "",
};
/// `/us/probe_pose`: probe pose in `base`, `foxglove.PoseInFrame`.
pub const PROBE_POSE: ChannelDef = ChannelDef {
    topic: "/us/probe_pose",
    schema_name: "foxglove.PoseInFrame",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/foxglove.PoseInFrame.json"),
};
/// `/tf`: every link parent -> child (and world -> base), `foxglove.FrameTransforms`.
pub const TF: ChannelDef = ChannelDef {
    topic: "/tf",
    schema_name: "foxglove.FrameTransforms",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/foxglove.FrameTransforms.json"),
};
/// `/us/joint_state`: joint angles and velocities, `us.JointState`.
pub const JOINT_STATE: ChannelDef = ChannelDef {
    topic: "/us/joint_state",
    schema_name: "us.JointState",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.JointState.json"),
};
/// `/us/wrench`: tissue force/torque on the probe in `ft_sensor`, `us.Wrench`.
pub const WRENCH: ChannelDef = ChannelDef {
    topic: "/us/wrench",
    schema_name: "us.Wrench",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.Wrench.json"),
};
/// `/us/action`: the executed action, `us.Action`.
pub const ACTION: ChannelDef = ChannelDef {
    topic: "/us/action",
    schema_name: "us.Action",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.Action.json"),
};
/// `/us/label`: ground-truth standard-plane label, `us.Label`.
pub const LABEL: ChannelDef = ChannelDef {
    topic: "/us/label",
    schema_name: "us.Label",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.Label.json"),
};
/// `/us/quality`: state quality q(s), `us.Quality` (only when a quality network runs).
pub const QUALITY: ChannelDef = ChannelDef {
    topic: "/us/quality",
    schema_name: "us.Quality",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.Quality.json"),
};
/// `/us/episode`: episode start and end events, `us.Episode`.
pub const EPISODE: ChannelDef = ChannelDef {
    topic: "/us/episode",
    schema_name: "us.Episode",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.Episode.json"),
};

/// `/us/loop_latency`: per control period, the wall time from the observation's
/// publication to its command's arrival at the sim, `us.LoopLatency` (live sessions only).
pub const LOOP_LATENCY: ChannelDef = ChannelDef {
    topic: "/us/loop_latency",
    schema_name: "us.LoopLatency",
    encoding: Encoding::Json,
    schema: include_str!("../schemas/us.LoopLatency.json"),
};

/// Every channel of a recording, in the order the writer registers them.
pub const CHANNELS: [ChannelDef; 10] = [
    EPISODE,
    IMAGE,
    PROBE_POSE,
    TF,
    JOINT_STATE,
    WRENCH,
    ACTION,
    LABEL,
    QUALITY,
    LOOP_LATENCY,
];

/// Foxglove/ROS time: whole seconds and nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

impl Time {
    /// Splits nanoseconds into `{sec, nsec}`.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Total nanoseconds.
    pub fn to_ns(self) -> u64 {
        self.sec * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// `foxglove.Vector3`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// z, metres.
    pub z: f64,
}

impl Vector3 {
    /// From `[x, y, z]`.
    pub fn from_array(a: [f64; 3]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            z: a[2],
        }
    }

    /// As `[x, y, z]`.
    pub fn to_array(self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
}

/// `foxglove.Quaternion`: note the field order `{x, y, z, w}` of Foxglove.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (scalar part).
    pub w: f64,
}

impl Quaternion {
    /// From our boundary convention `[w, x, y, z]`.
    pub fn from_wxyz(q: [f64; 4]) -> Self {
        Self {
            w: q[0],
            x: q[1],
            y: q[2],
            z: q[3],
        }
    }

    /// To our boundary convention `[w, x, y, z]`.
    pub fn to_wxyz(self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }
}

/// `foxglove.Pose`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position of the frame origin, metres.
    pub position: Vector3,
    /// Orientation of the frame.
    pub orientation: Quaternion,
}

/// `foxglove.PoseInFrame`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseInFrame {
    /// Sample time.
    pub timestamp: Time,
    /// Parent frame of the pose (`base`).
    pub frame_id: String,
    /// The pose.
    pub pose: Pose,
}

/// `foxglove.FrameTransform`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// Sample time.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Child origin in parent, metres.
    pub translation: Vector3,
    /// Child orientation in parent.
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameTransforms {
    /// All transforms of one sample.
    pub transforms: Vec<FrameTransform>,
}

/// `us.JointState`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Sample time.
    pub timestamp: Time,
    /// Joint names.
    pub name: Vec<String>,
    /// Joint angles, rad.
    pub position: Vec<f64>,
    /// Joint velocities, rad/s.
    pub velocity: Vec<f64>,
}

/// `us.Wrench`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Sample time.
    pub timestamp: Time,
    /// Frame of the wrench (`ft_sensor`).
    pub frame_id: String,
    /// Force, N.
    pub force: [f64; 3],
    /// Torque, N m.
    pub torque: [f64; 3],
}

/// `us.Action`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// Sample time.
    pub timestamp: Time,
    /// Frame of `dp` (`base`).
    pub frame_id: String,
    /// Position change, m.
    pub dp: [f64; 3],
    /// Change of the `[w, x, y, z]` quaternion.
    pub d_o: [f64; 4],
    /// True when executed as asked.
    pub executed: bool,
    /// Times the translation limit clamped it.
    pub translation_clamps: u32,
    /// Times the rotation limit clamped it.
    pub rotation_clamps: u32,
}

/// `us.Label`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Label {
    /// Sample time.
    pub timestamp: Time,
    /// Acceptable standard plane.
    pub acceptable: bool,
    /// Plane distance from the standard plane, m.
    pub distance_m: f64,
    /// Plane angle from the standard plane, rad.
    pub angle_rad: f64,
    /// Kidney centroid offset from the image centre line, mm.
    pub centroid_offset_mm: f64,
}

/// `us.Quality`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// Sample time.
    pub timestamp: Time,
    /// q(s) in [0, 1].
    pub q: f64,
}

/// `us.LoopLatency`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopLatency {
    /// Sim time of the observation the command acted on.
    pub timestamp: Time,
    /// Control period number over the session.
    pub period: u64,
    /// Wall-clock latency, s.
    pub latency_s: f64,
}

/// Pose inside `us.Episode`, quaternion `[w, x, y, z]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodePose {
    /// Parent frame (`base`).
    pub frame_id: String,
    /// Position, m.
    pub position: [f64; 3],
    /// Orientation `[w, x, y, z]`, `w >= 0`.
    pub orientation: [f64; 4],
}

/// `us.Episode`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Event time.
    pub timestamp: Time,
    /// Episode index.
    pub index: u32,
    /// `start` or `end`.
    pub event: String,
    /// Phantom seed.
    pub phantom_seed: u64,
    /// Probe pose at the start.
    pub start_pose: EpisodePose,
    /// Outcome (empty at start).
    pub outcome: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_json_with_its_name_as_title() {
        for c in CHANNELS.iter().filter(|c| c.encoding == Encoding::Json) {
            let v: serde_json::Value =
                serde_json::from_str(c.schema).unwrap_or_else(|e| panic!("{}: {e}", c.schema_name));
            assert_eq!(v["title"], c.schema_name);
            assert_eq!(v["type"], "object");
        }
    }

    #[test]
    fn time_splits_and_joins() {
        let t = Time::from_ns(12_345_678_901);
        assert_eq!(
            t,
            Time {
                sec: 12,
                nsec: 345_678_901
            }
        );
        assert_eq!(t.to_ns(), 12_345_678_901);
    }

    #[test]
    fn foxglove_quaternion_reorders_to_xyzw() {
        let q = Quaternion::from_wxyz([0.5, 0.1, 0.2, 0.3]);
        let v = serde_json::to_value(q).unwrap();
        assert_eq!(v["w"], 0.5);
        assert_eq!(v["x"], 0.1);
        assert_eq!(q.to_wxyz(), [0.5, 0.1, 0.2, 0.3]);
    }
}
