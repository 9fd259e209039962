//! Plain data exchanged between the simulator, the controller, the policy and
//! the logs. SI units; quaternions cross every boundary as `[w, x, y, z]`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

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
