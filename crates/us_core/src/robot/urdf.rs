//! Turns a parsed URDF (urdf-rs) into the link tree of a [`Robot`].
//!
//! Checks, in order: size, element depth and root element (a linear
//! pre-scan of the text, before any parser sees it), well-formed XML, one tree
//! (unique link and joint names, one parent per link, exactly one root, every
//! link reachable), supported joint types, usable axes/origins/limits, and
//! finally that the actuated joints lie on one path from the root (fixed side
//! branches such as tool frames are allowed).

use std::collections::{HashMap, HashSet};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use super::{JointKind, JointLimit, LinkNode, Robot, RobotError, MAX_URDF_BYTES, MAX_URDF_DEPTH};

/// Parses `text` (named `origin` in errors) and builds the robot.
pub(crate) fn build(text: &str, origin: &str) -> Result<Robot, RobotError> {
    prescan(text, origin)?;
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
            return Err(tree_err(format!(
                "link `{}` is defined twice: expected unique link names",
                l.name
            )));
        }
    }
    // Joint names address joint-vector entries (and `/joint_state`): two of one name are ambiguous.
    let mut joint_names_seen: HashSet<&str> = HashSet::new();
    if let Some(dup) = urdf
        .joints
        .iter()
        .find(|j| !joint_names_seen.insert(j.name.as_str()))
    {
        return Err(tree_err(format!(
            "joint `{}` is defined twice: expected unique joint names",
            dup.name
        )));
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

/// Rejects what the XML parser must not see: text over [`MAX_URDF_BYTES`],
/// elements nested deeper than [`MAX_URDF_DEPTH`] (urdf-rs's XML tree is
/// printed, dropped and deserialised by recursion, one frame per level:
/// 100,000 levels overflow the stack and abort the process), and a top-level
/// element other than one `<robot>` (urdf-rs reads whatever the first
/// element is, and ignores anything after it).
///
/// One linear pass, no recursion. It follows the markup the way urdf-rs's
/// parser (RustyXML) does, so it never skips text that parser reads as
/// elements: where the parser would stop with an error, the scan stops too
/// and leaves the error to it.
fn prescan(text: &str, origin: &str) -> Result<(), RobotError> {
    if text.len() > MAX_URDF_BYTES {
        return Err(RobotError::TooLarge {
            origin: origin.to_string(),
            bytes: text.len(),
            limit: MAX_URDF_BYTES,
        });
    }
    let b = text.as_bytes();
    let (mut depth, mut seen_root, mut i) = (0usize, false, 0usize);
    while let Some(off) = b[i..].iter().position(|&c| c == b'<') {
        i += off;
        let next = match b.get(i + 1) {
            None => None,
            Some(b'?') => pi_end(b, i + 2),
            Some(b'!') => bang_end(b, i + 2),
            Some(b'/') => {
                depth = depth.saturating_sub(1);
                close_tag_end(b, i + 2)
            }
            Some(_) => {
                if depth == 0 {
                    check_root(b, i, seen_root, origin)?;
                    seen_root = true;
                }
                let tag = start_tag_end(b, i + 1);
                if let Some((_, false)) = tag {
                    depth += 1;
                    if depth > MAX_URDF_DEPTH {
                        return Err(RobotError::TooDeep {
                            origin: origin.to_string(),
                            line: line_of(b, i),
                            limit: MAX_URDF_DEPTH,
                        });
                    }
                }
                tag.map(|(end, _)| end)
            }
        };
        // Unterminated or malformed markup: the parser stops there with an error.
        let Some(n) = next else { return Ok(()) };
        i = n;
    }
    Ok(())
}

/// Fails unless the top-level element starting at byte `at` is the first and only `<robot>`.
fn check_root(b: &[u8], at: usize, seen_root: bool, origin: &str) -> Result<(), RobotError> {
    let name = tag_name(b, at + 1);
    if name == b"robot" && !seen_root {
        return Ok(());
    }
    let shown = String::from_utf8_lossy(&name[..name.len().min(64)]);
    let found = if seen_root {
        format!("a second top-level element <{shown}> after the <robot> element")
    } else {
        format!("<{shown}>")
    };
    Err(RobotError::WrongRoot {
        origin: origin.to_string(),
        found,
        line: line_of(b, at),
    })
}

/// True for the bytes the XML parser treats as white space.
fn is_space(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\r' | b'\n')
}

/// The element name starting at `from`: its first byte always belongs to it, then up to `/`, `>` or space.
fn tag_name(b: &[u8], from: usize) -> &[u8] {
    let len = b[from + 1..]
        .iter()
        .position(|&c| c == b'/' || c == b'>' || is_space(c))
        .map_or(b.len() - from, |p| p + 1);
    &b[from..from + len]
}

/// Index of the first `needle` in `hay` at or after `from`.
fn find(hay: &[u8], needle: &[u8], from: usize) -> Option<usize> {
    hay.get(from..)?
        .windows(needle.len())
        .position(|w| w == needle)
        .map(|p| p + from)
}

/// Where a start tag's scan is, as in the parser.
#[derive(Clone, Copy)]
enum TagState {
    Name,
    Between,
    AttrName,
    Delimiter,
    Value(u8),
    SelfClose,
}

/// End (one past `>`) of the start tag whose name begins at `from`, and
/// whether it closes itself; `None` where the parser would fail.
fn start_tag_end(b: &[u8], from: usize) -> Option<(usize, bool)> {
    let mut st = TagState::Name;
    for (k, &c) in b.iter().enumerate().skip(from + 1) {
        st = match (st, c) {
            (TagState::Name | TagState::Between, b'>') => return Some((k + 1, false)),
            (TagState::Name | TagState::Between, b'/') => TagState::SelfClose,
            (TagState::Name | TagState::Between, c) if is_space(c) => TagState::Between,
            (TagState::Name, _) => TagState::Name,
            (TagState::AttrName, b'=') => TagState::Delimiter,
            // An attribute name runs to its `=` whatever it holds (`>` included; a
            // leading `=` is part of it).
            (TagState::Between | TagState::AttrName, _) => TagState::AttrName,
            (TagState::Delimiter, b'"' | b'\'') => TagState::Value(c),
            (TagState::Delimiter, c) if is_space(c) => TagState::Delimiter,
            (TagState::Delimiter, _) => return None,
            (TagState::Value(q), c) if c == q => TagState::Between,
            (TagState::Value(q), _) => TagState::Value(q),
            (TagState::SelfClose, b'>') => return Some((k + 1, true)),
            (TagState::SelfClose, _) => return None,
        };
    }
    None
}

/// End of the close tag whose name begins at `from`: name, optional space, `>`.
fn close_tag_end(b: &[u8], from: usize) -> Option<usize> {
    let name_end = from
        + b.get(from..)?
            .iter()
            .position(|&c| c == b'>' || is_space(c))?;
    let gt = name_end + b[name_end..].iter().position(|&c| !is_space(c))?;
    (b[gt] == b'>').then_some(gt + 1)
}

/// End of a processing instruction `<?...`: the first `>` after any `?` in it.
fn pi_end(b: &[u8], from: usize) -> Option<usize> {
    let q = from + b.get(from..)?.iter().position(|&c| c == b'?')?;
    b[q + 1..]
        .iter()
        .position(|&c| c == b'>')
        .map(|p| q + p + 2)
}

/// End of what follows `<!` at `from`: a comment (closed by the first `--`,
/// which must be followed by `>`), CDATA (`]]>`) or a DOCTYPE (first `>`).
fn bang_end(b: &[u8], from: usize) -> Option<usize> {
    let rest = b.get(from..)?;
    if rest.starts_with(b"--") {
        let dashes = find(b, b"--", from + 2)?;
        (b.get(dashes + 2) == Some(&b'>')).then_some(dashes + 3)
    } else if rest.starts_with(b"[CDATA[") {
        find(b, b"]]>", from + 7).map(|e| e + 3)
    } else if rest.starts_with(b"DOCTYPE") && rest.get(7).is_some_and(|&c| is_space(c)) {
        b[from + 8..]
            .iter()
            .position(|&c| c == b'>')
            .map(|p| from + 9 + p)
    } else {
        None
    }
}

/// 1-based line number of byte `at`.
fn line_of(b: &[u8], at: usize) -> usize {
    1 + b[..at].iter().filter(|&&c| c == b'\n').count()
}
