//! Forward kinematics, geometric Jacobian and manipulability of a [`Robot`].
//!
//! Every link pose is `T_parent * origin * motion(q)`, where `motion` is a
//! rotation about (revolute/continuous) or translation along (prismatic) the
//! joint axis expressed in the joint frame. The Jacobian is the geometric one
//! (linear velocity of the link origin on top, angular velocity below, both in
//! the root frame), built from the joint axes and origins of the same pass.

use nalgebra::{Isometry3, Matrix6, Matrix6xX, Translation3, UnitQuaternion, Vector3};

use super::{JointKind, LinkNode, LinkTransform, Robot, RobotError};
use crate::types::Pose;

/// Pose of `node` relative to its parent at joint value `q` (ignored for fixed joints).
#[inline]
fn local_transform(node: &LinkNode, q: f64) -> Isometry3<f64> {
    match node.kind {
        JointKind::Fixed => node.origin,
        JointKind::Revolute | JointKind::Continuous => {
            node.origin * UnitQuaternion::from_axis_angle(&node.axis, q)
        }
        JointKind::Prismatic => node.origin * Translation3::from(node.axis.into_inner() * q),
    }
}

impl Robot {
    /// Joint value for `node` from the joint vector (0 for fixed joints).
    #[inline]
    fn joint_value(node: &LinkNode, q: &[f64]) -> f64 {
        node.q_index.map_or(0.0, |i| q[i])
    }

    /// Pose of link `idx` in the root frame; `q` must already be checked.
    pub(crate) fn fk_index(&self, q: &[f64], idx: usize) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        for &i in &self.links[idx].path[1..] {
            let node = &self.links[i];
            t *= local_transform(node, Self::joint_value(node, q));
        }
        t
    }

    /// Pose of `link` in the root frame at joint vector `q`.
    pub fn fk(&self, q: &[f64], link: &str) -> Result<Isometry3<f64>, RobotError> {
        self.check_joints(q)?;
        let idx = self.link_index(link)?;
        Ok(self.fk_index(q, idx))
    }

    /// Pose of `link` as a [`Pose`] whose parent is the root frame.
    pub fn fk_pose(&self, q: &[f64], link: &str) -> Result<Pose, RobotError> {
        Ok(Pose::from_isometry(self.root_frame(), &self.fk(q, link)?))
    }

    /// Pose of every link in the root frame, root first (parents before children).
    pub fn fk_all(&self, q: &[f64]) -> Result<Vec<(String, Isometry3<f64>)>, RobotError> {
        self.check_joints(q)?;
        let mut poses: Vec<Isometry3<f64>> = Vec::with_capacity(self.links.len());
        for node in &self.links {
            let t = match node.parent {
                None => Isometry3::identity(),
                Some(p) => poses[p] * local_transform(node, Self::joint_value(node, q)),
            };
            poses.push(t);
        }
        Ok(self.link_names.iter().cloned().zip(poses).collect())
    }

    /// Each non-root link relative to its parent: the edges of a transform tree.
    pub fn parent_transforms(&self, q: &[f64]) -> Result<Vec<LinkTransform>, RobotError> {
        self.check_joints(q)?;
        Ok(self
            .links
            .iter()
            .filter_map(|node| {
                node.parent.map(|p| LinkTransform {
                    name: node.name.clone(),
                    parent: self.links[p].name.clone(),
                    transform: local_transform(node, Self::joint_value(node, q)),
                })
            })
            .collect())
    }

    /// Pose of link `idx` and its geometric Jacobian written into `jac`
    /// (6 x dof, zeroed first); `q` must already be checked. Allocation-free.
    pub(crate) fn fk_jacobian_into(
        &self,
        q: &[f64],
        idx: usize,
        jac: &mut Matrix6xX<f64>,
    ) -> Isometry3<f64> {
        jac.fill(0.0);
        // First pass: store each actuated joint's world axis (angular part) and
        // origin (temporarily in the linear part); the tip is known only at the end.
        let mut t = Isometry3::identity();
        for &i in &self.links[idx].path[1..] {
            let node = &self.links[i];
            let joint_frame = t * node.origin;
            if let Some(k) = node.q_index {
                let z = joint_frame.rotation * node.axis.into_inner();
                let p = joint_frame.translation.vector;
                let mut col = jac.column_mut(k);
                col.fixed_rows_mut::<3>(0).copy_from(&p);
                col.fixed_rows_mut::<3>(3).copy_from(&z);
            }
            t *= local_transform(node, Self::joint_value(node, q));
        }
        let tip = t.translation.vector;
        for &i in &self.links[idx].path[1..] {
            let node = &self.links[i];
            let Some(k) = node.q_index else { continue };
            let mut col = jac.column_mut(k);
            let p: Vector3<f64> = col.fixed_rows::<3>(0).into_owned();
            let z: Vector3<f64> = col.fixed_rows::<3>(3).into_owned();
            if node.kind == JointKind::Prismatic {
                col.fixed_rows_mut::<3>(0).copy_from(&z);
                col.fixed_rows_mut::<3>(3).fill(0.0);
            } else {
                col.fixed_rows_mut::<3>(0).copy_from(&z.cross(&(tip - p)));
            }
        }
        t
    }

    /// Geometric Jacobian of `link` (rows: vx, vy, vz, wx, wy, wz in the root
    /// frame; one column per actuated joint; zero for joints beyond the link).
    pub fn jacobian(&self, q: &[f64], link: &str) -> Result<Matrix6xX<f64>, RobotError> {
        self.check_joints(q)?;
        let idx = self.link_index(link)?;
        let mut jac = Matrix6xX::zeros(self.dof());
        self.fk_jacobian_into(q, idx, &mut jac);
        Ok(jac)
    }

    /// Yoshikawa manipulability `sqrt(det(J J^T))` of `link`: zero at a
    /// singularity (and always for fewer than 6 joints, which cannot span 6-D).
    pub fn manipulability(&self, q: &[f64], link: &str) -> Result<f64, RobotError> {
        let j = self.jacobian(q, link)?;
        let jjt: Matrix6<f64> = &j * j.transpose();
        Ok(jjt.determinant().max(0.0).sqrt())
    }
}
