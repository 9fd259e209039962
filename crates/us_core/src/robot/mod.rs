//! The robot model: any serial-chain URDF loaded into a kinematic chain, with
//! forward kinematics, the geometric Jacobian, manipulability and inverse
//! kinematics.
//!
//! Nothing here knows about the UR5e: the shipped asset
//! (`assets/ur5e_probe.urdf`, see [`Robot::ur5e_probe`]) is just one URDF.
//! The actuated joints must form one path from the root link; fixed links may
//! hang anywhere (tool frames such as `flange`, `ft_sensor`, `probe`) and are
//! addressable by name. All poses are expressed in the root link's frame
//! ([`Robot::root_frame`], `base` for the shipped robot).

mod ik;
mod kinematics;
mod urdf;

use nalgebra::{Isometry3, Unit, Vector3};

pub use ik::{IkError, IkOptions};

/// The URDF of the UR5e with F/T sensor and ultrasound probe, as shipped in `assets/`.
pub const UR5E_PROBE_URDF: &str = include_str!("../../../../assets/ur5e_probe.urdf");

/// Deepest element nesting accepted in a URDF (the shipped one nests 5 deep);
/// deeper files are rejected before parsing, as the parser recurses per level.
pub const MAX_URDF_DEPTH: usize = 256;
/// Largest URDF text accepted, bytes (the shipped one is 11 kB; meshes live in their own files).
pub const MAX_URDF_BYTES: usize = 16 << 20;

/// A model that could not be built, or a query it cannot answer.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Io {
        /// The path that was tried.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text is not a well-formed URDF (message from urdf-rs).
    #[error("malformed URDF {origin}: {message}")]
    Parse {
        /// File name or `<string>`.
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// Elements nested deeper than [`MAX_URDF_DEPTH`] (found before parsing).
    #[error(
        "URDF {origin} nests elements deeper than {limit} levels (line {line}): expected at most \
         {limit} levels of nesting"
    )]
    TooDeep {
        /// File name or `<string>`.
        origin: String,
        /// Line of the first element past the limit.
        line: usize,
        /// The limit, [`MAX_URDF_DEPTH`].
        limit: usize,
    },
    /// A text larger than [`MAX_URDF_BYTES`].
    #[error("URDF {origin} is {bytes} bytes: expected at most {limit} bytes")]
    TooLarge {
        /// File name or `<string>`.
        origin: String,
        /// Its size.
        bytes: usize,
        /// The limit, [`MAX_URDF_BYTES`].
        limit: usize,
    },
    /// The top-level element is not one `<robot>`.
    #[error("URDF {origin} has {found} as its top-level element (line {line}): expected one <robot> element")]
    WrongRoot {
        /// File name or `<string>`.
        origin: String,
        /// What was found instead, e.g. `<sdf>`.
        found: String,
        /// Its line.
        line: usize,
    },
    /// Links and joints do not form one tree (no root, several roots, a link with two parents, ...).
    #[error("URDF {origin} is not a kinematic tree: {message}")]
    InvalidTree {
        /// File name or `<string>`.
        origin: String,
        /// What is wrong, naming the links involved.
        message: String,
    },
    /// The actuated joints do not form one serial chain.
    #[error(
        "URDF is not a serial chain: link `{link}` has {} branches that contain actuated joints \
         (towards {branches:?}); expected at most one",
        branches.len()
    )]
    NotSerialChain {
        /// The link where the chain branches.
        link: String,
        /// The child links that start each actuated branch.
        branches: Vec<String>,
    },
    /// A joint type this model does not handle.
    #[error("joint `{joint}` has type {kind}, which is not supported: expected revolute, continuous, prismatic or fixed")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A joint with an unusable axis, origin or limits.
    #[error("joint `{joint}` is invalid: {message}")]
    InvalidJoint {
        /// Joint name.
        joint: String,
        /// What is wrong.
        message: String,
    },
    /// A link name the model does not have.
    #[error("unknown link `{link}`: expected one of {known:?}")]
    UnknownLink {
        /// The name asked for.
        link: String,
        /// The links this robot has.
        known: Vec<String>,
    },
    /// A joint vector of the wrong length.
    #[error("wrong number of joint values: expected {expected} ({names:?}), got {got}")]
    JointCount {
        /// Degrees of freedom of the robot.
        expected: usize,
        /// Length of the vector given.
        got: usize,
        /// The actuated joints, in order.
        names: Vec<String>,
    },
    /// A joint value that is NaN or infinite.
    #[error("joint value {index} (`{name}`) is {value}: expected a finite number")]
    NonFiniteJoint {
        /// Index in the joint vector.
        index: usize,
        /// Joint name.
        name: String,
        /// The value found.
        value: f64,
    },
}

/// Limits of one actuated joint, SI units (rad or m; rad/s or m/s; N m or N).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Lowest position (`-inf` for a continuous joint).
    pub lower: f64,
    /// Highest position (`+inf` for a continuous joint).
    pub upper: f64,
    /// Largest speed magnitude.
    pub velocity: f64,
    /// Largest effort magnitude.
    pub effort: f64,
}

impl JointLimit {
    /// True when `value` lies within `[lower, upper]`.
    pub fn contains(&self, value: f64) -> bool {
        value >= self.lower && value <= self.upper
    }
}

/// How a link moves relative to its parent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rigidly attached.
    Fixed,
    /// Rotation about the axis, within limits.
    Revolute,
    /// Rotation about the axis, unlimited.
    Continuous,
    /// Translation along the axis, within limits.
    Prismatic,
}

impl JointKind {
    /// True for the joints that rotate (revolute and continuous).
    pub fn is_rotational(self) -> bool {
        matches!(self, JointKind::Revolute | JointKind::Continuous)
    }
}

/// One link and the joint that attaches it to its parent.
#[derive(Clone, Debug)]
pub(crate) struct LinkNode {
    /// Link name.
    pub(crate) name: String,
    /// Index of the parent link; `None` for the root.
    pub(crate) parent: Option<usize>,
    /// Parent link frame <- joint frame, at zero joint value.
    pub(crate) origin: Isometry3<f64>,
    /// Joint type (`Fixed` for the root).
    pub(crate) kind: JointKind,
    /// Unit joint axis in the joint frame.
    pub(crate) axis: Unit<Vector3<f64>>,
    /// Index into the joint vector for actuated joints.
    pub(crate) q_index: Option<usize>,
    /// Link indices from the root to this link, inclusive, root first.
    pub(crate) path: Vec<usize>,
}

/// A link's pose relative to its parent link, for publishing a transform tree.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkTransform {
    /// The link (child frame).
    pub name: String,
    /// Its parent link (parent frame).
    pub parent: String,
    /// Parent <- link.
    pub transform: Isometry3<f64>,
}

/// A serial-chain robot loaded from URDF.
#[derive(Clone, Debug)]
pub struct Robot {
    pub(crate) name: String,
    /// Links in depth-first order from the root: every parent precedes its children.
    pub(crate) links: Vec<LinkNode>,
    pub(crate) link_names: Vec<String>,
    pub(crate) joint_names: Vec<String>,
    pub(crate) joint_kinds: Vec<JointKind>,
    pub(crate) limits: Vec<JointLimit>,
}

impl Robot {
    /// Loads a URDF file.
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Robot, RobotError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.display().to_string(),
            source,
        })?;
        urdf::build(&text, &path.display().to_string())
    }

    /// Loads a URDF document held in a string.
    pub fn from_urdf_str(s: &str) -> Result<Robot, RobotError> {
        urdf::build(s, "<string>")
    }

    /// The UR5e + F/T sensor + ultrasound probe shipped in `assets/ur5e_probe.urdf`.
    pub fn ur5e_probe() -> Robot {
        // The text is compiled in and a unit test parses it, so this cannot fail at run time.
        urdf::build(UR5E_PROBE_URDF, "assets/ur5e_probe.urdf")
            .expect("shipped assets/ur5e_probe.urdf is valid")
    }

    /// The robot's name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// Actuated joint names, in joint-vector order (root to tip).
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// Type of each actuated joint, in joint-vector order.
    pub fn joint_kinds(&self) -> &[JointKind] {
        &self.joint_kinds
    }

    /// Limits of each actuated joint, in joint-vector order.
    pub fn joint_limits(&self) -> &[JointLimit] {
        &self.limits
    }

    /// Every link name, root first, each parent before its children.
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }

    /// The frame every pose is expressed in: the URDF's root link.
    pub fn root_frame(&self) -> &str {
        &self.links[0].name
    }

    /// True when the robot has a link of that name.
    pub fn has_link(&self, link: &str) -> bool {
        self.link_names.iter().any(|n| n == link)
    }

    /// Index of a link, or an error listing the known links.
    pub(crate) fn link_index(&self, link: &str) -> Result<usize, RobotError> {
        self.link_names
            .iter()
            .position(|n| n == link)
            .ok_or_else(|| RobotError::UnknownLink {
                link: link.to_string(),
                known: self.link_names.clone(),
            })
    }

    /// Checks the length and finiteness of a joint vector.
    pub fn check_joints(&self, q: &[f64]) -> Result<(), RobotError> {
        if q.len() != self.dof() {
            return Err(RobotError::JointCount {
                expected: self.dof(),
                got: q.len(),
                names: self.joint_names.clone(),
            });
        }
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(RobotError::NonFiniteJoint {
                index,
                name: self.joint_names[index].clone(),
                value,
            });
        }
        Ok(())
    }

    /// True when every joint value lies within its limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof() && q.iter().zip(&self.limits).all(|(v, l)| l.contains(*v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_urdf_loads_with_expected_structure() {
        let r = Robot::ur5e_probe();
        assert_eq!(r.dof(), 6);
        assert_eq!(r.root_frame(), "base");
        assert_eq!(
            r.joint_names(),
            [
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint"
            ]
        );
        for link in ["flange", "ft_sensor", "probe_body", "probe"] {
            assert!(r.has_link(link), "{link} missing");
        }
        let l = r.joint_limits();
        assert!((l[2].upper - std::f64::consts::PI).abs() < 1e-12);
        assert!((l[0].upper - 2.0 * std::f64::consts::PI).abs() < 1e-12);
        assert!(l
            .iter()
            .all(|l| (l.velocity - std::f64::consts::PI).abs() < 1e-12));
    }

    #[test]
    fn joint_vector_checks_name_the_problem() {
        let r = Robot::ur5e_probe();
        let e = r.check_joints(&[0.0; 5]).unwrap_err().to_string();
        assert!(e.contains("expected 6") && e.contains("got 5"), "{e}");
        let e = r
            .check_joints(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("elbow_joint") && e.contains("NaN"), "{e}");
    }
}
