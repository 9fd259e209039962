//! Quaternion conventions at the boundary: `[w, x, y, z]`, unit norm, `w >= 0`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Converts a unit quaternion to `[w, x, y, z]` with the sign chosen so `w >= 0`.
pub fn to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.w, s * q.i, s * q.j, s * q.k]
}

/// Builds a unit quaternion from `[w, x, y, z]`; `None` if any entry is not
/// finite or the norm is too small to normalise.
pub fn from_wxyz(wxyz: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    if wxyz.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    if q.norm() < 1e-9 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(q))
}

/// The pose at `position` (m) with orientation `[w, x, y, z]`; `None` if the position is
/// not finite or the quaternion is not usable ([`from_wxyz`]).
pub fn pose(position: [f64; 3], wxyz: [f64; 4]) -> Option<Isometry3<f64>> {
    if position.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let [x, y, z] = position;
    from_wxyz(wxyz).map(|r| Isometry3::from_parts(Translation3::new(x, y, z), r))
}

/// `normalize(o + d_o)` with the sign kept so `w >= 0`: how an action's `dO`
/// is applied to an orientation (DESIGN.md, "Actions and control").
pub fn apply_delta(o: [f64; 4], d_o: [f64; 4]) -> Option<[f64; 4]> {
    let sum = [o[0] + d_o[0], o[1] + d_o[1], o[2] + d_o[2], o[3] + d_o[3]];
    from_wxyz(sum).map(|q| to_wxyz(&q))
}

/// Element-wise `b - a` of two boundary quaternions: the `dO` that takes `a` to `b`.
///
/// `b` is first put in `a`'s hemisphere (`-b` is the same rotation): a probe
/// pointing down has `w` near 0, where the `w >= 0` sign rule flips the whole
/// quaternion between two samples, and a raw difference would then be a
/// jump of norm ~2 instead of the small hand motion it is.
/// [`apply_delta`] gives `b` back either way.
pub fn delta(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let s = if dot < 0.0 { -1.0 } else { 1.0 };
    [
        s * b[0] - a[0],
        s * b[1] - a[1],
        s * b[2] - a[2],
        s * b[3] - a[3],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wxyz_round_trip_keeps_w_non_negative() {
        let q = UnitQuaternion::from_euler_angles(0.3, -2.9, 1.2);
        let w = to_wxyz(&q);
        assert!(w[0] >= 0.0);
        let back = from_wxyz(w).unwrap();
        assert!(back.angle_to(&q) < 1e-12);
    }

    #[test]
    fn a_pose_is_built_from_position_and_wxyz_or_refused() {
        let o = to_wxyz(&UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3));
        let iso = pose([0.4, -0.1, 0.25], o).unwrap();
        assert_eq!(
            iso.translation.vector,
            nalgebra::Vector3::new(0.4, -0.1, 0.25)
        );
        assert!(iso.rotation.angle_to(&from_wxyz(o).unwrap()) < 1e-15);
        assert!(pose([f64::NAN, 0.0, 0.0], o).is_none());
        assert!(pose([0.0; 3], [0.0; 4]).is_none());
    }

    #[test]
    fn delta_then_apply_recovers_target() {
        let a = to_wxyz(&UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3));
        let b = to_wxyz(&UnitQuaternion::from_euler_angles(0.15, 0.1, 0.35));
        let got = apply_delta(a, delta(a, b)).unwrap();
        for i in 0..4 {
            assert!((got[i] - b[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn delta_across_the_sign_flip_is_small_and_recovers_the_target() {
        // Probe pointing straight down: w ~ 0, and the w >= 0 rule flips the sign
        // between two orientations 1 deg apart.
        let down =
            UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), std::f64::consts::PI);
        let a = to_wxyz(&(down * UnitQuaternion::from_euler_angles(0.01, 0.0, 0.0)));
        let b = to_wxyz(&(down * UnitQuaternion::from_euler_angles(-0.01, 0.0, 0.0)));
        assert!(
            a[1] * b[1] < 0.0,
            "the sign rule flips between the two: {a:?} {b:?}"
        );
        let d = delta(a, b);
        let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(
            norm < 0.02,
            "a 1 deg turn must be a small dO, got |dO| = {norm}"
        );
        let got = from_wxyz(apply_delta(a, d).unwrap()).unwrap();
        assert!(got.angle_to(&from_wxyz(b).unwrap()) < 1e-12);
    }

    #[test]
    fn non_finite_quaternion_is_rejected() {
        assert!(from_wxyz([f64::NAN, 0.0, 0.0, 0.0]).is_none());
        assert!(from_wxyz([0.0; 4]).is_none());
    }
}
