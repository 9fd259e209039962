//! A [`Sample`] on a session's topics, and back: [`SampleMessages`] is the one mapping
//! between the simulator's sample and the messages the sim node publishes for it (the logger
//! node puts them back together with it).
//!
//! The messages stay separate from the sample, as `#[repr(C)]` plain data, one per topic:
//! iceoryx2 shares them zero-copy and a peer in another language reads them by their fixed
//! layout (a `Sample`'s `bool`s and nested structs promise none), and the policy subscribes to
//! the sensors alone, without the ground truth of `/sample`. The image is not among them: the
//! env renders it straight into its own loaned shared-memory sample.

use anyhow::Context;
use us_core::{quat, Action, Label, Pose, Sample, Wrench};

use super::SampleMetaMsg;
use crate::ipc::{JointStateMsg, ProbePoseMsg, WrenchMsg};

/// What a sample's messages add to it in a session.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionStamp {
    /// The episode's offset on the session's clock, ns: a message's time is this plus the
    /// sample's (the env's, since the episode's reset), so time grows over the session.
    pub offset_ns: u64,
    /// Episode index.
    pub episode: u64,
    /// Control period whose command produced the sample.
    pub period: u64,
    /// That command's loop latency, s (NaN for an episode's first sample).
    pub command_latency_s: f64,
}

/// One sample's messages: what the sim publishes after its image, what the logger collects.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampleMessages {
    /// `probe_pose`.
    pub pose: ProbePoseMsg,
    /// `wrench`.
    pub wrench: WrenchMsg,
    /// `joint_state`.
    pub joints: JointStateMsg,
    /// `sample`: the motion, the command's outcome, the label and the session's stamp.
    pub meta: SampleMetaMsg,
}

impl SampleMessages {
    /// The messages of `sample`, number `sequence` of the session, stamped with `stamp`.
    pub fn new(sample: &Sample, sequence: u64, stamp: SessionStamp) -> anyhow::Result<Self> {
        let t = stamp.offset_ns + sample.time_ns;
        let orientation = quat::from_wxyz(sample.orientation).with_context(|| {
            format!(
                "probe orientation {:?} is not a unit quaternion",
                sample.orientation
            )
        })?;
        let pose = Pose {
            parent: ProbePoseMsg::PARENT_FRAME.into(),
            position: sample.position.into(),
            orientation,
        };
        let label = &sample.label;
        Ok(Self {
            pose: ProbePoseMsg::from_pose(t, sequence, &pose)?,
            wrench: WrenchMsg::new(t, sequence, &Wrench::from_array(sample.wrench)),
            joints: JointStateMsg {
                time_ns: t,
                sequence,
                position: sample.joints,
                velocity: sample.joint_velocities,
            },
            meta: SampleMetaMsg {
                time_ns: t,
                sequence,
                episode: stamp.episode,
                motion_since_previous: sample.motion_since_previous.to_array(),
                executed: u64::from(sample.executed),
                translation_clamps: u64::from(sample.translation_clamps),
                rotation_clamps: u64::from(sample.rotation_clamps),
                acceptable: u64::from(label.acceptable),
                distance_m: label.distance_m,
                angle_rad: label.angle_rad,
                centroid_offset_mm: label.centroid_offset_mm,
                normal_force_n: sample.normal_force_n,
                period: stamp.period,
                command_latency_s: stamp.command_latency_s,
            },
        })
    }

    /// The sample the messages carry, its time on the session's clock (the stamp's offset is
    /// not taken off: the logger writes at that time).
    pub fn sample(&self) -> Sample {
        let (pose, wrench, joints, meta) = (&self.pose, &self.wrench, &self.joints, &self.meta);
        Sample {
            time_ns: meta.time_ns,
            joints: joints.position,
            joint_velocities: joints.velocity,
            position: pose.position,
            orientation: pose.orientation,
            wrench: wrench.wrench,
            normal_force_n: meta.normal_force_n,
            motion_since_previous: Action::from_array(meta.motion_since_previous),
            executed: meta.executed != 0,
            translation_clamps: meta.translation_clamps as u32,
            rotation_clamps: meta.rotation_clamps as u32,
            label: Label {
                acceptable: meta.acceptable != 0,
                distance_m: meta.distance_m,
                angle_rad: meta.angle_rad,
                centroid_offset_mm: meta.centroid_offset_mm,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_comes_back_from_its_messages() {
        let sample = Sample {
            time_ns: 300_000_000,
            joints: [0.1, -1.2, 1.5, -1.8, -1.6, 0.2],
            joint_velocities: [0.01, 0.0, -0.02, 0.0, 0.03, 0.0],
            position: [0.4, -0.05, 0.12],
            orientation: [0.0, 1.0, 0.0, 0.0],
            wrench: [0.1, 0.2, -5.0, 0.01, 0.0, 0.0],
            normal_force_n: 5.1,
            motion_since_previous: Action::from_array([1e-3, 0.0, -1e-4, 0.0, 0.0, 1e-3, 0.0]),
            executed: false,
            translation_clamps: 1,
            rotation_clamps: 0,
            label: Label {
                acceptable: true,
                distance_m: 0.002,
                angle_rad: 0.03,
                centroid_offset_mm: -1.5,
            },
        };
        let stamp = SessionStamp {
            offset_ns: 5_000_000_000,
            episode: 2,
            period: 17,
            command_latency_s: 0.004,
        };
        let m = SampleMessages::new(&sample, 9, stamp).unwrap();
        assert_eq!(m.meta.sequence, 9);
        assert_eq!((m.meta.episode, m.meta.period), (2, 17));
        let back = m.sample();
        assert_eq!(back.time_ns, stamp.offset_ns + sample.time_ns);
        assert_eq!(
            back,
            Sample {
                time_ns: back.time_ns,
                ..sample
            }
        );
    }
}
