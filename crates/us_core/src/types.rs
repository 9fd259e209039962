//! Plain data exchanged between the simulator, the controller, the policy and
//! the logs. SI units; quaternions cross every boundary as `[w, x, y, z]`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::controller::Joints;
use crate::quat;

/// Side of the square B-mode image, in pixels (DESIGN.md: 224x224x1).
pub const IMAGE_SIZE: usize = 224;

/// A rigid pose: position and orientation of a frame, expressed in a named parent frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Pose {
    /// Name of the frame this pose is expressed in (`world`, `base`, ...).
    pub parent: String,
    /// Position of the frame's origin in `parent`, metres.
    pub position: Vector3<f64>,
    /// Orientation of the frame relative to `parent`.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// Builds a pose from an isometry expressed in `parent`.
    pub fn from_isometry(parent: impl Into<String>, iso: &Isometry3<f64>) -> Self {
        Self {
            parent: parent.into(),
            position: iso.translation.vector,
            orientation: iso.rotation,
        }
    }

    /// The pose as an isometry (parent <- frame).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position), self.orientation)
    }

    /// Orientation as `[w, x, y, z]` with `w >= 0`.
    pub fn orientation_wxyz(&self) -> [f64; 4] {
        quat::to_wxyz(&self.orientation)
    }

    /// Position as a plain array, metres.
    pub fn position_xyz(&self) -> [f64; 3] {
        [self.position.x, self.position.y, self.position.z]
    }
}

/// Force (N) and torque (N m) applied by the tissue to the probe, in the `ft_sensor` frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Wrench {
    /// Force, newtons.
    pub force: Vector3<f64>,
    /// Torque about the frame origin, newton-metres.
    pub torque: Vector3<f64>,
}

impl Wrench {
    /// `[fx, fy, fz, tx, ty, tz]`, the order used in logs, Python and ONNX.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.force.x,
            self.force.y,
            self.force.z,
            self.torque.x,
            self.torque.y,
            self.torque.z,
        ]
    }

    /// Inverse of [`Wrench::to_array`].
    pub fn from_array(a: [f64; 6]) -> Self {
        Self {
            force: Vector3::new(a[0], a[1], a[2]),
            torque: Vector3::new(a[3], a[4], a[5]),
        }
    }
}

/// Linear (m/s) and angular (rad/s) velocity of a frame, in a named frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub angular: Vector3<f64>,
}

/// The reference method's action over one sample interval: `dP` (m, in `base`)
/// and `dO` (element-wise change of the `[w, x, y, z]` orientation quaternion).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// Change of probe position in `base`, metres.
    pub dp: [f64; 3],
    /// Change of the probe orientation quaternion `[dw, dx, dy, dz]`.
    pub d_o: [f64; 4],
}

impl Action {
    /// `[dpx, dpy, dpz, dow, dox, doy, doz]`, the order used in logs, Python and ONNX.
    pub fn to_array(&self) -> [f64; 7] {
        [
            self.dp[0],
            self.dp[1],
            self.dp[2],
            self.d_o[0],
            self.d_o[1],
            self.d_o[2],
            self.d_o[3],
        ]
    }

    /// Inverse of [`Action::to_array`].
    pub fn from_array(a: [f64; 7]) -> Self {
        Self {
            dp: [a[0], a[1], a[2]],
            d_o: [a[3], a[4], a[5], a[6]],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// What the sensors report at one sample: the policy sees image, orientation
/// and wrench; position and time are logged but hidden from it.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// Sim time, nanoseconds.
    pub time_ns: u64,
    /// B-mode image, row-major `IMAGE_SIZE x IMAGE_SIZE`, row 0 at the transducer face.
    pub image: Vec<u8>,
    /// Probe orientation in `base`, `[w, x, y, z]`, `w >= 0`.
    pub orientation: [f64; 4],
    /// Contact wrench on the probe in `ft_sensor`: `[fx, fy, fz, tx, ty, tz]`.
    pub wrench: [f64; 6],
    /// Probe position in `base`, metres (a policy sees only its motion, through its memory).
    pub position: [f64; 3],
}

/// One sample of an episode (at `sim.sample_rate_hz`), the one sample type from the env to
/// the log: `us_sim`'s env measures it at a sample tick, a `us-runtime` session carries it as
/// one message per topic and its logger puts it back together, and `us_log`'s writer writes
/// it. The image is not in it: it stays where it was rendered (the env's buffer, a loaned
/// shared-memory sample) and goes beside it, so no sample copies it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sample {
    /// Sim time, ns: the env's, since the episode's reset; on a session's topics (so in its
    /// logger) the episode's offset is added, so that time grows over the whole session.
    pub time_ns: u64,
    /// Joint positions, rad.
    pub joints: Joints,
    /// Joint velocities over the last sample interval, rad/s (zero at reset).
    pub joint_velocities: Joints,
    /// Probe position in `base`, m.
    pub position: [f64; 3],
    /// Probe orientation in `base`, `[w, x, y, z]`, `w >= 0`.
    pub orientation: [f64; 4],
    /// Measured wrench in `ft_sensor`, `[fx, fy, fz, tx, ty, tz]`.
    pub wrench: [f64; 6],
    /// True normal contact force, N.
    pub normal_force_n: f64,
    /// The motion executed since the previous sample, as an action: `(P[i] - P[i-1],
    /// O[i] - O[i-1])` in `base` (the reference method's action of sample `i-1` is this field
    /// of sample `i`; zero at reset).
    pub motion_since_previous: Action,
    /// The command of the control step that led here ran as asked (not clamped, not
    /// rejected); true at reset. Every sample of a step shares it and the two counts below.
    pub executed: bool,
    /// Times the translation limit clamped that command (0 or 1).
    pub translation_clamps: u32,
    /// Times the rotation limit clamped that command (0 or 1).
    pub rotation_clamps: u32,
    /// Ground-truth label.
    pub label: Label,
}

/// Ground-truth label of one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Label {
    /// The image shows an acceptable standard plane.
    pub acceptable: bool,
    /// Distance of the image plane from the standard plane, m.
    pub distance_m: f64,
    /// Angle between image plane and standard plane, rad.
    pub angle_rad: f64,
    /// Offset of the kidney centroid from the image centre line, mm.
    pub centroid_offset_mm: f64,
}
