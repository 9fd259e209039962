//! Placement of the robot in the `world` frame (docs/ARCHITECTURE.md).
//!
//! `base` (UR5e DH frame 0) sits at (0, -0.45, 0) m in `world`, rotated
//! +90 deg about world z, so base +x points from the robot towards the
//! patient (world +y).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Translation of `base` in `world`, metres.
pub const BASE_TRANSLATION_IN_WORLD: [f64; 3] = [0.0, -0.45, 0.0];

/// Rotation of `base` about world z, radians.
pub const BASE_YAW_IN_WORLD_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// The pose of `base` in `world` (world <- base): +90 deg about z is the unit
/// quaternion (cos 45 deg, 0, 0, sin 45 deg).
pub const BASE_IN_WORLD: Isometry3<f64> = Isometry3 {
    rotation: UnitQuaternion::new_unchecked(Quaternion::new(
        std::f64::consts::FRAC_1_SQRT_2,
        0.0,
        0.0,
        std::f64::consts::FRAC_1_SQRT_2,
    )),
    translation: Translation3::new(
        BASE_TRANSLATION_IN_WORLD[0],
        BASE_TRANSLATION_IN_WORLD[1],
        BASE_TRANSLATION_IN_WORLD[2],
    ),
};

/// The pose of `base` in `world` (world <- base); same as [`BASE_IN_WORLD`].
pub fn base_in_world() -> Isometry3<f64> {
    BASE_IN_WORLD
}

/// Converts a pose in `base` to `world`.
pub fn base_to_world(pose_in_base: &Isometry3<f64>) -> Isometry3<f64> {
    base_in_world() * pose_in_base
}

/// Converts a pose in `world` to `base`.
pub fn world_to_base(pose_in_world: &Isometry3<f64>) -> Isometry3<f64> {
    base_in_world().inverse() * pose_in_world
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn base_x_points_towards_the_patient() {
        let b = base_in_world();
        let x = b.rotation * Vector3::x();
        assert!((x - Vector3::y()).norm() < 1e-12);
        let o = b * Point3::origin();
        assert!((o.coords - Vector3::new(0.0, -0.45, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn const_matches_the_documented_yaw() {
        let r =
            UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), BASE_YAW_IN_WORLD_RAD);
        assert!(BASE_IN_WORLD.rotation.angle_to(&r) < 1e-12);
    }

    #[test]
    fn base_world_round_trip() {
        let p = Isometry3::new(Vector3::new(0.4, 0.1, 0.3), Vector3::new(0.1, 0.2, 0.3));
        let back = world_to_base(&base_to_world(&p));
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-12);
    }
}
