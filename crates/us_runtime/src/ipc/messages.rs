//! The fixed-layout messages of the sensor topics and the image header.
//!
//! Every type is `#[repr(C)]`, `Copy` and [`ZeroCopySend`], so it lives in
//! shared memory as is and a subscriber in another process or language (C,
//! C++, Python through iceoryx2's bindings) reads it without deserialising.
//! The explicit `type_name` is what iceoryx2 compares when a port opens a
//! service, so a Python or C++ peer must declare the same name and layout.
//! Arrays follow the boundary conventions of ARCHITECTURE.md: wrench
//! `[fx, fy, fz, tx, ty, tz]`, action `[dpx, dpy, dpz, dow, dox, doy, doz]`,
//! orientation `[w, x, y, z]` with `w >= 0`.

use iceoryx2::prelude::ZeroCopySend;
use us_core::types::{Action, Pose, Wrench, IMAGE_SIZE};

use super::IpcError;

/// Bytes in one B-mode image: `IMAGE_SIZE x IMAGE_SIZE`, 8 bits, row-major.
pub const IMAGE_LEN: usize = IMAGE_SIZE * IMAGE_SIZE;

/// A message type with its own fixed topic under the session prefix.
///
/// Implement it for a new `#[repr(C)]` type to get a typed publisher and
/// subscriber from [`super::IpcNode`]; the topic must be a valid service-name
/// segment (no leading or trailing `/`).
pub trait TopicMessage: ZeroCopySend + Copy + Default + core::fmt::Debug + 'static {
    /// Last segment of the service name, e.g. `wrench` in `us/<session>/wrench`.
    const TOPIC: &'static str;
}

/// User header in front of every image sample: when and which frame it is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::ImageHeader")]
pub struct ImageHeader {
    /// Sim time of the frame, nanoseconds.
    pub time_ns: u64,
    /// Frame number of this publisher, from 0, +1 per published image.
    pub sequence: u64,
    /// Image width (columns, along the probe's +x), pixels.
    pub width: u32,
    /// Image height (rows, along the beam), pixels.
    pub height: u32,
}

/// Probe pose in the `base` frame (the policy boundary's frame).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::ProbePose")]
pub struct ProbePoseMsg {
    /// Sim time, nanoseconds.
    pub time_ns: u64,
    /// Sample number of this publisher.
    pub sequence: u64,
    /// Probe origin in `base`, metres.
    pub position: [f64; 3],
    /// Probe orientation in `base`, `[w, x, y, z]`, unit norm, `w >= 0`.
    pub orientation: [f64; 4],
}

impl ProbePoseMsg {
    /// Frame every pose on this topic is expressed in.
    pub const PARENT_FRAME: &'static str = "base";

    /// Builds the message from a probe pose; the pose must be expressed in `base`.
    pub fn from_pose(time_ns: u64, sequence: u64, pose: &Pose) -> Result<Self, IpcError> {
        if pose.parent != Self::PARENT_FRAME {
            return Err(IpcError::InvalidMessage(format!(
                "probe pose must be expressed in `{}`, got a pose in `{}`",
                Self::PARENT_FRAME,
                pose.parent
            )));
        }
        let msg = Self {
            time_ns,
            sequence,
            position: pose.position_xyz(),
            orientation: pose.orientation_wxyz(),
        };
        msg.validate()?;
        Ok(msg)
    }

    /// The pose in `base`; fails on a non-finite or non-unit quaternion.
    pub fn to_pose(&self) -> Result<Pose, IpcError> {
        self.validate()?;
        let orientation = us_core::quat::from_wxyz(self.orientation).ok_or_else(|| {
            IpcError::InvalidMessage(format!(
                "orientation {:?} is not a valid [w, x, y, z] quaternion",
                self.orientation
            ))
        })?;
        Ok(Pose {
            parent: Self::PARENT_FRAME.to_string(),
            position: nalgebra::Vector3::from(self.position),
            orientation,
        })
    }

    /// Checks finiteness, unit norm (within 1e-6) and `w >= 0`.
    pub fn validate(&self) -> Result<(), IpcError> {
        check_finite("probe pose position", &self.position)?;
        check_finite("probe pose orientation", &self.orientation)?;
        let norm = self.orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-6 || self.orientation[0] < 0.0 {
            return Err(IpcError::InvalidMessage(format!(
                "probe pose orientation {:?} must be a unit [w, x, y, z] quaternion with w >= 0 \
                 (norm {norm})",
                self.orientation
            )));
        }
        Ok(())
    }
}

impl TopicMessage for ProbePoseMsg {
    const TOPIC: &'static str = "probe_pose";
}

/// Contact wrench the tissue applies to the probe, in the `ft_sensor` frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::Wrench")]
pub struct WrenchMsg {
    /// Sim time, nanoseconds.
    pub time_ns: u64,
    /// Sample number of this publisher.
    pub sequence: u64,
    /// `[fx, fy, fz, tx, ty, tz]`, newtons and newton-metres.
    pub wrench: [f64; 6],
}

impl WrenchMsg {
    /// Builds the message from a wrench in `ft_sensor`.
    pub fn new(time_ns: u64, sequence: u64, wrench: &Wrench) -> Self {
        Self {
            time_ns,
            sequence,
            wrench: wrench.to_array(),
        }
    }

    /// The wrench as the shared type.
    pub fn to_wrench(&self) -> Wrench {
        Wrench::from_array(self.wrench)
    }
}

impl TopicMessage for WrenchMsg {
    const TOPIC: &'static str = "wrench";
}

/// Number of robot joints on the joint-state topic (UR5e).
pub const JOINTS: usize = 6;

/// Measured joint positions and velocities of the arm.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::JointState")]
pub struct JointStateMsg {
    /// Sim time, nanoseconds.
    pub time_ns: u64,
    /// Sample number of this publisher.
    pub sequence: u64,
    /// Joint angles from base to wrist 3, radians.
    pub position: [f64; JOINTS],
    /// Joint velocities, rad/s.
    pub velocity: [f64; JOINTS],
}

impl TopicMessage for JointStateMsg {
    const TOPIC: &'static str = "joint_state";
}

/// The action executed over one control period (reference method's `(dP, dO)`).
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::Action")]
pub struct ActionMsg {
    /// Sim time at which the action starts, nanoseconds.
    pub time_ns: u64,
    /// Sample number of this publisher.
    pub sequence: u64,
    /// `[dpx, dpy, dpz, dow, dox, doy, doz]`: metres in `base`, quaternion change.
    pub action: [f64; 7],
}

impl ActionMsg {
    /// Builds the message; a non-finite action is rejected here, before any subscriber sees it.
    pub fn new(time_ns: u64, sequence: u64, action: &Action) -> Result<Self, IpcError> {
        let a = action.to_array();
        check_finite("action", &a)?;
        Ok(Self {
            time_ns,
            sequence,
            action: a,
        })
    }

    /// The action as the shared type.
    pub fn to_action(&self) -> Action {
        Action::from_array(self.action)
    }
}

impl TopicMessage for ActionMsg {
    const TOPIC: &'static str = "action";
}

/// State quality `q(s)` and, when known, the human label of the same state.
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::Quality")]
pub struct QualityMsg {
    /// Sim time of the state, nanoseconds.
    pub time_ns: u64,
    /// Sample number of this publisher.
    pub sequence: u64,
    /// Probability in `[0, 1]` that the image is an acceptable standard plane.
    pub quality: f64,
    /// Label: 1.0 acceptable standard plane, 0.0 not, NaN unlabelled.
    pub label: f64,
}

impl QualityMsg {
    /// Builds the message; `quality` must lie in `[0, 1]`, `label` in {0, 1} or be NaN.
    pub fn new(
        time_ns: u64,
        sequence: u64,
        quality: f64,
        label: Option<bool>,
    ) -> Result<Self, IpcError> {
        if !(0.0..=1.0).contains(&quality) {
            return Err(IpcError::InvalidMessage(format!(
                "quality {quality} is outside [0, 1]"
            )));
        }
        Ok(Self {
            time_ns,
            sequence,
            quality,
            label: match label {
                Some(true) => 1.0,
                Some(false) => 0.0,
                None => f64::NAN,
            },
        })
    }

    /// The label, or `None` when the state is unlabelled.
    pub fn label(&self) -> Option<bool> {
        if self.label.is_nan() {
            None
        } else {
            Some(self.label >= 0.5)
        }
    }
}

impl TopicMessage for QualityMsg {
    const TOPIC: &'static str = "quality";
}

fn check_finite(what: &str, values: &[f64]) -> Result<(), IpcError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(IpcError::InvalidMessage(format!(
            "{what} {values:?} contains a non-finite value"
        )))
    }
}

/// 64-bit FNV-1a hash of a byte slice: cheap, order-sensitive, identical in
/// every process, so a subscriber can prove it saw exactly the bytes sent.
pub fn checksum(bytes: &[u8]) -> u64 {
    // FNV-1a 64-bit offset basis and prime (Fowler, Noll, Vo; IETF draft-eastlake-fnv).
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

/// Fills `buf` with the known test pattern of frame `sequence`, so a
/// subscriber can check content without the publisher telling it.
pub fn synthetic_image(sequence: u64, buf: &mut [u8]) {
    // 251 is prime, so consecutive frames and rows never share the same pattern.
    let s = (sequence % 251) as usize;
    for (i, px) in buf.iter_mut().enumerate() {
        *px = ((i * 7 + s * 13 + i / IMAGE_SIZE) % 251) as u8;
    }
}

/// Checksum of [`synthetic_image`] for frame `sequence`.
pub fn synthetic_checksum(sequence: u64) -> u64 {
    let mut buf = vec![0u8; IMAGE_LEN];
    synthetic_image(sequence, &mut buf);
    checksum(&buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn fnv1a_matches_published_test_vectors() {
        // Vectors from the FNV reference test suite (draft-eastlake-fnv, appendix C).
        assert_eq!(checksum(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(checksum(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(checksum(b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn synthetic_frames_differ_and_are_reproducible() {
        assert_eq!(synthetic_checksum(3), synthetic_checksum(3));
        assert_ne!(synthetic_checksum(3), synthetic_checksum(4));
        assert_ne!(synthetic_checksum(0), synthetic_checksum(251 * 2 + 1));
    }

    #[test]
    fn pose_round_trips_and_rejects_wrong_frame() {
        let pose = Pose {
            parent: "base".into(),
            position: Vector3::new(0.4, -0.1, 0.25),
            orientation: UnitQuaternion::from_euler_angles(3.0, 0.2, -0.4),
        };
        let msg = ProbePoseMsg::from_pose(7, 1, &pose).unwrap();
        assert!(msg.orientation[0] >= 0.0);
        let back = msg.to_pose().unwrap();
        assert!((back.position - pose.position).norm() < 1e-12);
        assert!(back.orientation.angle_to(&pose.orientation) < 1e-9);

        let wrong = Pose {
            parent: "world".into(),
            ..pose
        };
        let err = ProbePoseMsg::from_pose(7, 1, &wrong)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`base`") && err.contains("`world`"), "{err}");
    }

    #[test]
    fn invalid_values_are_rejected_with_the_field_named() {
        let mut msg = ProbePoseMsg {
            orientation: [0.0, 1.0, 0.0, 0.0],
            ..Default::default()
        };
        assert!(msg.validate().is_ok());
        msg.orientation = [-1.0, 0.0, 0.0, 0.0];
        assert!(msg.validate().unwrap_err().to_string().contains("w >= 0"));
        let nan = Action {
            dp: [f64::NAN, 0.0, 0.0],
            d_o: [0.0; 4],
        };
        let err = ActionMsg::new(0, 0, &nan).unwrap_err().to_string();
        assert!(
            err.contains("action") && err.contains("non-finite"),
            "{err}"
        );
        assert!(QualityMsg::new(0, 0, 1.5, None).is_err());
        let q = QualityMsg::new(0, 0, 0.8, None).unwrap();
        assert_eq!(q.label(), None);
        assert_eq!(
            QualityMsg::new(0, 0, 0.8, Some(true)).unwrap().label(),
            Some(true)
        );
    }

    #[test]
    fn wrench_and_action_keep_boundary_order() {
        let w = Wrench::from_array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let m = WrenchMsg::new(5, 2, &w);
        assert_eq!(m.wrench, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(m.to_wrench(), w);
        let a = Action::from_array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        assert_eq!(ActionMsg::new(0, 0, &a).unwrap().to_action(), a);
    }

    #[test]
    fn layouts_are_fixed() {
        // Peers in other languages rely on these sizes (no hidden padding).
        assert_eq!(core::mem::size_of::<ImageHeader>(), 24);
        assert_eq!(core::mem::size_of::<ProbePoseMsg>(), 16 + 7 * 8);
        assert_eq!(core::mem::size_of::<WrenchMsg>(), 16 + 6 * 8);
        assert_eq!(core::mem::size_of::<JointStateMsg>(), 16 + 12 * 8);
        assert_eq!(core::mem::size_of::<ActionMsg>(), 16 + 7 * 8);
        assert_eq!(core::mem::size_of::<QualityMsg>(), 32);
    }
}
