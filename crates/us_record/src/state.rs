//! One sample's messages: a state ([`StateRecord`]) and the action executed from it,
//! written by [`write_state`] as the recorder and the runtime's logger node both write them.

use us_core::IMAGE_SIZE;
use us_log::{ActionRecord, LabelRecord, LinkTransform, LogWriter, SampleRecord};

use crate::RecordError;

/// The state at one sample, owned (before its action is known): what the
/// recorder and the runtime's logger node both write through [`write_state`].
#[derive(Clone, Debug)]
pub struct StateRecord {
    /// Env time since reset, ns (the log time adds the episode's offset).
    pub time_ns: u64,
    /// B-mode image, `IMAGE_SIZE x IMAGE_SIZE`.
    pub image: Vec<u8>,
    /// Probe position in `base`, m.
    pub position: [f64; 3],
    /// Probe orientation in `base`, `[w, x, y, z]`.
    pub orientation: [f64; 4],
    /// Joint positions, rad.
    pub joints: [f64; 6],
    /// Joint velocities over the last sample interval, rad/s.
    pub joint_velocities: [f64; 6],
    /// Measured wrench in `ft_sensor`.
    pub wrench: [f64; 6],
    /// Ground-truth label.
    pub label: LabelRecord,
}

/// Writes `st` at log time `time_ns` with the action executed from it:
/// image, pose, joints, the tf tree (`world` -> robot root -> links, from
/// `robot` at the state's joints), wrench, action, label and quality.
pub fn write_state(
    w: &mut LogWriter,
    robot: &us_core::robot::Robot,
    time_ns: u64,
    st: &StateRecord,
    action: ActionRecord,
    quality: Option<f64>,
) -> Result<(), RecordError> {
    if st.image.len() != IMAGE_SIZE * IMAGE_SIZE {
        return Err(RecordError::InvalidInput(format!(
            "state image has {} bytes, expected {}",
            st.image.len(),
            IMAGE_SIZE * IMAGE_SIZE
        )));
    }
    let links = robot
        .parent_transforms(&st.joints)
        .map_err(|e| RecordError::InvalidInput(e.to_string()))?;
    let mut tf = Vec::with_capacity(links.len() + 1);
    tf.push(LinkTransform {
        parent: "world",
        child: robot.root_frame(),
        transform: us_sim::scene::base_in_world(),
    });
    tf.extend(links.iter().map(|l| LinkTransform {
        parent: &l.parent,
        child: &l.name,
        transform: l.transform,
    }));
    w.write_sample(&SampleRecord {
        time_ns,
        image: &st.image,
        width: IMAGE_SIZE as u32,
        height: IMAGE_SIZE as u32,
        position: st.position,
        orientation: st.orientation,
        joint_positions: &st.joints,
        joint_velocities: &st.joint_velocities,
        transforms: &tf,
        wrench: st.wrench,
        action,
        label: st.label,
        quality,
    })?;
    Ok(())
}
