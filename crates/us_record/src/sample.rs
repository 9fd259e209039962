//! Writing one sample as the recorder and the runtime's logger node both write it:
//! [`write_sample`], the simulator's [`Sample`] by reference with its image, the tf tree and
//! the action executed from it.

use us_core::robot::Robot;
use us_core::{Sample, IMAGE_SIZE};
use us_log::{LinkTransform, LogWriter, LoggedAction, SampleView};

use crate::RecordError;

/// Writes `sample` at `time_ns` on the log's clock, with its `image` and q: image, pose,
/// joints, the tf tree (`world` -> robot root -> links, from `robot` at the sample's joints),
/// wrench, label and, as its action, the motion executed to `next`, the following sample
/// (the reference method's action: so the last sample of an episode, with no next one, is
/// never logged).
pub fn write_sample(
    w: &mut LogWriter,
    robot: &Robot,
    time_ns: u64,
    sample: &Sample,
    image: &[u8],
    next: &Sample,
    quality: Option<f64>,
) -> Result<(), RecordError> {
    if image.len() != IMAGE_SIZE * IMAGE_SIZE {
        return Err(RecordError::InvalidInput(format!(
            "sample image has {} bytes, expected {}",
            image.len(),
            IMAGE_SIZE * IMAGE_SIZE
        )));
    }
    let links = robot
        .parent_transforms(&sample.joints)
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
    w.write_sample(&SampleView {
        time_ns,
        sample,
        image,
        width: IMAGE_SIZE as u32,
        height: IMAGE_SIZE as u32,
        transforms: &tf,
        action: LoggedAction {
            action: next.motion_since_previous.to_array(),
            executed: next.executed,
            translation_clamps: next.translation_clamps,
            rotation_clamps: next.rotation_clamps,
        },
        quality,
    })?;
    Ok(())
}
