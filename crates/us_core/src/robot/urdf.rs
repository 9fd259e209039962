//! Turns a parsed URDF (urdf-rs) into the link tree of a [`Robot`].
//!
//! Checks, in order: well-formed XML, one tree (unique names, one parent per
//! link, exactly one root, every link reachable), supported joint types, usable
//! axes/origins/limits, and finally that the actuated joints lie on one path
//! from the root (fixed side branches such as tool frames are allowed).

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{JointKind, JointLimit, LinkNode, Robot, RobotError};

/// Parses `text` (named `origin` in errors) and builds the robot.
pub(crate) fn build(text: &str, origin: &str) -> Result<Robot, RobotError> {
    let parsed = urdf_rs::read_from_string(text).map_err(|e| RobotError::Parse {
        origin: origin.to_string(),
        message: e.to_string(),
    })?;
    from_parsed(&parsed, origin)
}

/// Parent <- joint frame from a URDF `<origin xyz rpy>` (rpy = fixed-axis roll, pitch, yaw).
fn origin_isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yw] = pose.rpy.0;
    // nalgebra's from_euler_angles(r, p, y) = Rz(y) Ry(p) Rx(r), the URDF convention.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yw),
    )
}

fn from_parsed(urdf: &urdf_rs::Robot, origin: &str) -> Result<Robot, RobotError> {
    let tree_err = |message: String| RobotError::InvalidTree {
        origin: origin.to_string(),
        message,
    };
    if urdf.links.is_empty() {
        return Err(tree_err("it has no links".into()));
    }
    let mut index: HashMap<&str, usize> = HashMap::new();
    for (i, l) in urdf.links.iter().enumerate() {
        if index.insert(l.name.as_str(), i).is_some() {
            return Err(tree_err(format!("link `{}` is defined twice", l.name)));
        }
    }
    // parent_joint[child link] = index of the joint whose child it is.
    let mut parent_joint: Vec<Option<usize>> = vec![None; urdf.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); urdf.links.len()];
    for (j, joint) in urdf.joints.iter().enumerate() {
        let lookup = |name: &str| {
            index.get(name).copied().ok_or_else(|| {
                tree_err(format!(
                    "joint `{}` refers to link `{name}`, which is not defined",
                    joint.name
                ))
            })
        };
        let p = lookup(&joint.parent.link)?;
        let c = lookup(&joint.child.link)?;
        if let Some(prev) = parent_joint[c] {
            return Err(tree_err(format!(
                "link `{}` is the child of two joints (`{}` and `{}`)",
                joint.child.link, urdf.joints[prev].name, joint.name
            )));
        }
        parent_joint[c] = Some(j);
        children[p].push(c);
    }
    let roots: Vec<usize> = (0..urdf.links.len())
        .filter(|&i| parent_joint[i].is_none())
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(tree_err(
                "every link has a parent (a cycle): no root link".into(),
            ))
        }
        many => {
            let names: Vec<&str> = many.iter().map(|&i| urdf.links[i].name.as_str()).collect();
            return Err(tree_err(format!(
                "it has {} root links {names:?}: expected exactly one",
                names.len()
            )));
        }
    };

    // Does the subtree below each link contain an actuated joint? (post-order)
    let actuated_joint = |c: usize| {
        parent_joint[c]
            .map(|j| urdf.joints[j].joint_type != urdf_rs::JointType::Fixed)
            .unwrap_or(false)
    };
    let mut dfs_order = Vec::with_capacity(urdf.links.len());
    let mut stack = vec![root];
    while let Some(i) = stack.pop() {
        dfs_order.push(i);
        // Reverse so children come out in document order.
        stack.extend(children[i].iter().rev());
    }
    if dfs_order.len() != urdf.links.len() {
        return Err(tree_err(
            "some links are not connected to the root (a cycle among them)".into(),
        ));
    }
    let mut has_actuated = vec![false; urdf.links.len()];
    for &i in dfs_order.iter().rev() {
        has_actuated[i] = children[i]
            .iter()
            .any(|&c| actuated_joint(c) || has_actuated[c]);
    }
    for &i in &dfs_order {
        let branches: Vec<String> = children[i]
            .iter()
            .filter(|&&c| actuated_joint(c) || has_actuated[c])
            .map(|&c| urdf.links[c].name.clone())
            .collect();
        if branches.len() > 1 {
            return Err(RobotError::NotSerialChain {
                link: urdf.links[i].name.clone(),
                branches,
            });
        }
    }

    // Build nodes in DFS order; parents always precede children, and the
    // actuated joints (one path) get joint-vector indices root to tip.
    let mut new_index = vec![usize::MAX; urdf.links.len()];
    let mut links: Vec<LinkNode> = Vec::with_capacity(urdf.links.len());
    let mut joint_names = Vec::new();
    let mut joint_kinds = Vec::new();
    let mut limits = Vec::new();
    for &i in &dfs_order {
        let me = links.len();
        new_index[i] = me;
        let name = urdf.links[i].name.clone();
        let Some(j) = parent_joint[i] else {
            links.push(LinkNode {
                name,
                parent: None,
                origin: Isometry3::identity(),
                kind: JointKind::Fixed,
                axis: Vector3::z_axis(),
                q_index: None,
                path: vec![me],
            });
            continue;
        };
        let joint = &urdf.joints[j];
        let invalid = |message: String| RobotError::InvalidJoint {
            joint: joint.name.clone(),
            message,
        };
        let kind = match joint.joint_type {
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            ref other => {
                return Err(RobotError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                })
            }
        };
        if kind != JointKind::Fixed && joint.mimic.is_some() {
            return Err(RobotError::UnsupportedJoint {
                joint: joint.name.clone(),
                kind: "mimic".into(),
            });
        }
        let o = &joint.origin;
        if o.xyz.0.iter().chain(o.rpy.0.iter()).any(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "origin xyz {:?} rpy {:?} is not finite",
                o.xyz.0, o.rpy.0
            )));
        }
        let axis_v = Vector3::from(joint.axis.xyz.0);
        let axis = if kind == JointKind::Fixed {
            Vector3::z_axis()
        } else {
            Unit::try_new(axis_v, 1e-9)
                .filter(|a| a.iter().all(|v| v.is_finite()))
                .ok_or_else(|| {
                    invalid(format!(
                        "axis {:?} cannot be normalised: expected a finite non-zero vector",
                        joint.axis.xyz.0
                    ))
                })?
        };
        let q_index = if kind == JointKind::Fixed {
            None
        } else {
            let l = &joint.limit;
            let (lower, upper) = if kind == JointKind::Continuous {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (l.lower, l.upper)
            };
            if lower.is_nan() || upper.is_nan() || lower > upper {
                return Err(invalid(format!(
                    "limits lower = {lower}, upper = {upper}: expected lower <= upper"
                )));
            }
            if l.velocity.is_nan() || l.velocity < 0.0 || l.effort.is_nan() || l.effort < 0.0 {
                return Err(invalid(format!(
                    "velocity = {}, effort = {}: expected non-negative numbers",
                    l.velocity, l.effort
                )));
            }
            joint_names.push(joint.name.clone());
            joint_kinds.push(kind);
            limits.push(JointLimit {
                lower,
                upper,
                velocity: l.velocity,
                effort: l.effort,
            });
            Some(joint_names.len() - 1)
        };
        // DFS pre-order: the parent was numbered before this link.
        let parent = new_index[index[joint.parent.link.as_str()]];
        let mut path = links[parent].path.clone();
        path.push(me);
        links.push(LinkNode {
            name,
            parent: Some(parent),
            origin: origin_isometry(o),
            kind,
            axis,
            q_index,
            path,
        });
    }
    let link_names = links.iter().map(|l| l.name.clone()).collect();
    Ok(Robot {
        name: urdf.name.clone(),
        links,
        link_names,
        joint_names,
        joint_kinds,
        limits,
    })
}
