//! `us_core`: the shared vocabulary of the `us` runtime.
//!
//! Plain data types with their conventions (SI units, `[w, x, y, z]`
//! quaternions, named frames), the robot model loaded from URDF with its
//! kinematics, the force-limited Cartesian controller, and the TOML
//! configuration. No I/O beyond reading a URDF or config file.

pub mod config;
pub mod controller;
pub mod quat;
pub mod robot;
pub mod tissue;
pub mod types;

pub use types::{Action, Label, Observation, Pose, Sample, Twist, Wrench, IMAGE_SIZE};
