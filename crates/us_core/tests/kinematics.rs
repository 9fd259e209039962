//! Kinematics of the URDF robot model against independent references:
//! textbook DH forward kinematics, finite differences, FK(IK(T)) round trips.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Matrix4, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use us_core::robot::{IkError, IkOptions, JointKind, Robot, RobotError};

/// UR5e DH table (Universal Robots, "DH parameters for calculations of
/// kinematics and dynamics"), written out here independently of the URDF.
const D: [f64; 6] = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996];
const A: [f64; 6] = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0];
const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];

/// Standard DH product T = prod Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) as 4x4 matrices.
fn dh_fk(q: &[f64]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    for i in 0..6 {
        let (st, ct) = q[i].sin_cos();
        let (sa, ca) = ALPHA[i].sin_cos();
        #[rustfmt::skip]
        let a = Matrix4::new(
            ct, -st * ca,  st * sa, A[i] * ct,
            st,  ct * ca, -ct * sa, A[i] * st,
            0.0,      sa,       ca,      D[i],
            0.0,     0.0,      0.0,       1.0,
        );
        t *= a;
    }
    t
}

/// Rotation angle between two orientations, radians (atan2-based, exact near 0).
fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    (a.inverse() * b).angle()
}

fn random_q(robot: &Robot, rng: &mut ChaCha8Rng) -> Vec<f64> {
    robot
        .joint_limits()
        .iter()
        .map(|l| rng.random_range(l.lower..l.upper))
        .collect()
}

/// Position and orientation error of `link` at `q` against `target`.
fn residual(robot: &Robot, q: &[f64], link: &str, target: &Isometry3<f64>) -> (f64, f64) {
    let t = robot.fk(q, link).unwrap();
    (
        (t.translation.vector - target.translation.vector).norm(),
        angle_between(&t.rotation, &target.rotation),
    )
}

#[test]
fn fk_flange_equals_textbook_dh_at_1000_random_configurations() {
    let robot = Robot::ur5e_probe();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    for _ in 0..1000 {
        let q = random_q(&robot, &mut rng);
        let t = robot.fk(&q, "flange").unwrap();
        let m = dh_fk(&q);
        let p_dh = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        let r_dh = UnitQuaternion::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
        worst_p = worst_p.max((t.translation.vector - p_dh).norm());
        worst_r = worst_r.max(angle_between(&t.rotation, &r_dh));
    }
    assert!(worst_p < 1e-9, "worst position difference {worst_p} m");
    assert!(worst_r < 1e-9, "worst orientation difference {worst_r} rad");
}

#[test]
fn fk_at_zero_is_the_ur5e_zero_pose() {
    // At q = 0 the UR5e lies stretched along -x of base: x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    let robot = Robot::ur5e_probe();
    let t = robot.fk(&[0.0; 6], "flange").unwrap();
    let expected = Vector3::new(-0.425 - 0.3922, -(0.1333 + 0.0996), 0.1625 - 0.0997);
    assert!((t.translation.vector - expected).norm() < 1e-12, "{t:?}");
}

#[test]
fn tool_frames_are_offset_along_flange_z_with_aligned_axes() {
    let robot = Robot::ur5e_probe();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let q = random_q(&robot, &mut rng);
    let flange = robot.fk(&q, "flange").unwrap();
    for (link, dz) in [
        ("ft_sensor", 0.0375),
        ("probe_body", 0.0375),
        ("probe", 0.1875),
    ] {
        let rel = flange.inverse() * robot.fk(&q, link).unwrap();
        assert!(
            (rel.translation.vector - Vector3::new(0.0, 0.0, dz)).norm() < 1e-12,
            "{link}: {rel:?}"
        );
        assert!(
            rel.rotation.angle() < 1e-12,
            "{link} axes not aligned with flange"
        );
    }
}

#[test]
fn fk_all_and_parent_transforms_compose_to_fk() {
    let robot = Robot::ur5e_probe();
    let q = [0.3, -1.2, 1.4, -0.7, 1.1, 0.2];
    let all = robot.fk_all(&q).unwrap();
    assert_eq!(all.len(), robot.link_names().len());
    assert_eq!(all[0].0, "base");
    let edges = robot.parent_transforms(&q).unwrap();
    assert_eq!(edges.len(), all.len() - 1);
    for e in &edges {
        let parent = &all.iter().find(|(n, _)| *n == e.parent).unwrap().1;
        let child = robot.fk(&q, &e.name).unwrap();
        let composed = parent * e.transform;
        assert!((composed.translation.vector - child.translation.vector).norm() < 1e-12);
        assert!(angle_between(&composed.rotation, &child.rotation) < 1e-12);
    }
    for (name, iso) in &all {
        let direct = robot.fk(&q, name).unwrap();
        assert!((direct.translation.vector - iso.translation.vector).norm() < 1e-12);
    }
}

#[test]
fn ik_round_trip_with_near_seeds_1000_poses() {
    let robot = Robot::ur5e_probe();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for link in ["probe", "flange"] {
        for i in 0..500 {
            let q = random_q(&robot, &mut rng);
            let target = robot.fk(&q, link).unwrap();
            let seed: Vec<f64> = q.iter().map(|v| v + rng.random_range(-0.1..0.1)).collect();
            let sol = robot
                .ik(&target, link, &seed)
                .unwrap_or_else(|e| panic!("pose {i} ({link}) from near seed failed: {e}"));
            assert!(robot.within_limits(&sol), "{sol:?} outside limits");
            let (ep, er) = residual(&robot, &sol, link, &target);
            assert!(ep < 1e-6 && er < 1e-6, "pose {i}: {ep} m, {er} rad");
        }
    }
}

#[test]
fn ik_round_trip_with_far_seeds_and_restarts_1000_poses() {
    let robot = Robot::ur5e_probe();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let no_restarts = IkOptions {
        max_restarts: 0,
        ..IkOptions::default()
    };
    let mut failures = 0;
    let mut seed_alone = 0;
    for _ in 0..1000 {
        let q = random_q(&robot, &mut rng);
        let target = robot.fk(&q, "probe").unwrap();
        // Seed drawn independently of the answer: usually in another basin.
        let seed = random_q(&robot, &mut rng);
        if robot.ik_with(&target, "probe", &seed, &no_restarts).is_ok() {
            seed_alone += 1;
        }
        match robot.ik(&target, "probe", &seed) {
            Ok(sol) => {
                assert!(robot.within_limits(&sol));
                let (ep, er) = residual(&robot, &sol, "probe", &target);
                // A returned answer must be right, whatever the seed.
                assert!(ep < 1e-6 && er < 1e-6, "{ep} m, {er} rad");
            }
            Err(IkError::Unreachable { .. }) => failures += 1,
            Err(e) => panic!("unexpected error {e}"),
        }
    }
    let success = 1.0 - failures as f64 / 1000.0;
    println!(
        "far-seed IK success rate: {:.1} % with restarts, {:.1} % from the seed alone",
        100.0 * success,
        seed_alone as f64 / 10.0
    );
    assert!(success >= 0.99, "far-seed success rate {success}");
}

#[test]
fn ik_warm_start_converges_in_three_iterations_without_restarts() {
    // The 500 Hz controller seeds IK with the previous joint vector; a servo
    // period moves a joint by at most pi rad/s * 2 ms = 6.3e-3 rad.
    let robot = Robot::ur5e_probe();
    let opts = IkOptions {
        max_iterations: 3,
        max_restarts: 0,
        ..IkOptions::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..200 {
        let q = random_q(&robot, &mut rng);
        if robot.manipulability(&q, "probe").unwrap() < 1e-3 {
            continue;
        }
        let target = robot.fk(&q, "probe").unwrap();
        let seed: Vec<f64> = q
            .iter()
            .map(|v| v + rng.random_range(-6e-3..6e-3))
            .collect();
        let sol = robot.ik_with(&target, "probe", &seed, &opts).unwrap();
        let (ep, er) = residual(&robot, &sol, "probe", &target);
        assert!(ep < 1e-9 && er < 1e-9, "{ep} m, {er} rad");
    }
}

/// The other elbow configuration reaching the same pose: joints 2-4 are a
/// planar 3R chain, so mirror the shoulder-elbow triangle about the
/// shoulder-to-wrist line (q3 -> -q3) and keep q2 + q3 + q4 constant.
fn elbow_flip(q: &[f64]) -> Vec<f64> {
    let (a2, a3) = (A[1], A[2]);
    let px = a2 * q[1].cos() + a3 * (q[1] + q[2]).cos();
    let py = a2 * q[1].sin() + a3 * (q[1] + q[2]).sin();
    let beta = py.atan2(px);
    let wrap = |v: f64| (v + PI).rem_euclid(2.0 * PI) - PI;
    let q2 = wrap(2.0 * beta - q[1]);
    let q3 = -q[2];
    let q4 = wrap(q[1] + q[2] + q[3] - q2 - q3);
    vec![q[0], q2, q3, q4, q[4], q[5]]
}

#[test]
fn ik_returns_the_solution_closest_to_the_seed() {
    let robot = Robot::ur5e_probe();
    let up = [0.4, -1.3, 1.6, -1.9, -FRAC_PI_2, 0.3];
    let target = robot.fk(&up, "probe").unwrap();
    let down = elbow_flip(&up);
    // The flip really is a second solution of the same pose ...
    let (ep, er) = residual(&robot, &down, "probe", &target);
    assert!(ep < 1e-12 && er < 1e-12, "flip is wrong: {ep} m {er} rad");
    assert!((down[2] - up[2]).abs() > 3.0);
    // ... and IK returns whichever one the seed is near.
    let near = |q: &[f64], d: f64| -> Vec<f64> { q.iter().map(|v| v + d).collect() };
    for (wanted, seed) in [(&up[..], near(&up, 0.15)), (&down[..], near(&down, -0.15))] {
        let sol = robot.ik(&target, "probe", &seed).unwrap();
        let gap = sol
            .iter()
            .zip(wanted)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            gap < 1e-6,
            "seed {seed:?} gave {sol:?}, expected {wanted:?}"
        );
    }
    // A seed offset by a full turn on joint 1 gets the 2 pi-shifted answer.
    let mut seed = up.to_vec();
    seed[0] -= 2.0 * PI;
    let sol = robot.ik(&target, "probe", &seed).unwrap();
    assert!((sol[0] - (up[0] - 2.0 * PI)).abs() < 1e-6, "{sol:?}");
}

#[test]
fn unreachable_pose_is_an_error_not_an_answer() {
    let robot = Robot::ur5e_probe();
    let target =
        Isometry3::from_parts(Translation3::new(2.0, 0.0, 0.5), UnitQuaternion::identity());
    match robot.ik(&target, "probe", &[0.0, -1.57, 1.57, 0.0, 1.57, 0.0]) {
        Err(IkError::Unreachable {
            position_error,
            orientation_error,
        }) => {
            // The reach of the UR5e + probe is about 1.04 m, so the best is ~1 m short.
            assert!(position_error > 0.5, "{position_error}");
            assert!(orientation_error.is_finite());
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn ik_rejects_bad_seed_link_and_target() {
    let robot = Robot::ur5e_probe();
    let t = robot.fk(&[0.1; 6], "probe").unwrap();
    let e = robot.ik(&t, "probe", &[0.0; 4]).unwrap_err().to_string();
    assert!(e.contains("expected 6") && e.contains("got 4"), "{e}");
    let e = robot.ik(&t, "tool0", &[0.0; 6]).unwrap_err().to_string();
    assert!(e.contains("tool0") && e.contains("probe"), "{e}");
    let bad = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        robot.ik(&bad, "probe", &[0.0; 6]),
        Err(IkError::InvalidTarget(_))
    ));
}

#[test]
fn jacobian_matches_finite_differences_of_fk() {
    let robot = Robot::ur5e_probe();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let h = 1e-6;
    for _ in 0..50 {
        let q = random_q(&robot, &mut rng);
        for link in ["probe", "wrist_2_link"] {
            let j = robot.jacobian(&q, link).unwrap();
            let t0 = robot.fk(&q, link).unwrap();
            for k in 0..6 {
                let (mut qp, mut qm) = (q.clone(), q.clone());
                qp[k] += h;
                qm[k] -= h;
                let tp = robot.fk(&qp, link).unwrap();
                let tm = robot.fk(&qm, link).unwrap();
                let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                // Angular velocity from the rotation change over +-h, in the root frame.
                let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
                let col = j.column(k);
                let lin_err = (col.fixed_rows::<3>(0) - v).norm();
                let ang_err = (col.fixed_rows::<3>(3) - w).norm();
                assert!(
                    lin_err < 1e-7 && ang_err < 1e-7,
                    "{link} col {k}: {lin_err} {ang_err}"
                );
            }
            // Joints beyond wrist_2_link do not move it.
            if link == "wrist_2_link" {
                assert_eq!(j.column(5).norm(), 0.0);
                let _ = t0;
            }
        }
    }
}

#[test]
fn manipulability_vanishes_at_singularities_and_is_positive_elsewhere() {
    let robot = Robot::ur5e_probe();
    // Wrist singularity: q5 = 0 aligns the wrist_1 and wrist_3 axes.
    let wrist = [0.3, -1.2, 1.5, -0.8, 0.0, 0.4];
    // Elbow singularity: q3 = 0 stretches the arm out.
    let elbow = [0.3, -1.2, 0.0, -0.8, 1.2, 0.4];
    let good = [0.3, -1.2, 1.5, -0.8, 1.2, 0.4];
    let m_wrist = robot.manipulability(&wrist, "flange").unwrap();
    let m_elbow = robot.manipulability(&elbow, "flange").unwrap();
    let m_good = robot.manipulability(&good, "flange").unwrap();
    assert!(m_wrist < 1e-9, "{m_wrist}");
    assert!(m_elbow < 1e-9, "{m_elbow}");
    assert!(m_good > 1e-3, "{m_good}");
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..100 {
        let mut q = random_q(&robot, &mut rng);
        // Keep away from the three UR singularities (q3 = 0, q5 = 0, wrist over base axis).
        q[2] = q[2].signum() * q[2].abs().clamp(0.3, PI - 0.3);
        q[4] = 1.0 + 0.5 * (q[4] / (2.0 * PI));
        if robot
            .fk(&q, "wrist_1_link")
            .unwrap()
            .translation
            .vector
            .xy()
            .norm()
            < 0.15
        {
            continue;
        }
        assert!(robot.manipulability(&q, "flange").unwrap() > 1e-5, "{q:?}");
    }
}

const TWO_LINK: &str = r#"<robot name="rp">
  <link name="root"/><link name="l1"/><link name="l2"/><link name="tip"/>
  <joint name="j1" type="continuous"><parent link="root"/><child link="l1"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.5 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.3" effort="10" velocity="0.2"/></joint>
  <joint name="t" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.1 0 0.2"/></joint>
</robot>"#;

#[test]
fn any_serial_urdf_works_continuous_and_prismatic() {
    let r = Robot::from_urdf_str(TWO_LINK).unwrap();
    assert_eq!(r.dof(), 2);
    assert_eq!(r.root_frame(), "root");
    assert_eq!(
        r.joint_kinds(),
        [JointKind::Continuous, JointKind::Prismatic]
    );
    assert!(r.joint_limits()[0].upper.is_infinite());
    let (th, s) = (0.7f64, 0.2);
    let t = r.fk(&[th, s], "tip").unwrap();
    let reach = 0.5 + s + 0.1;
    let expected = Vector3::new(reach * th.cos(), reach * th.sin(), 0.2);
    assert!((t.translation.vector - expected).norm() < 1e-12, "{t:?}");
    // Prismatic column is the axis; revolute column is z x r.
    let j = r.jacobian(&[th, s], "tip").unwrap();
    assert!(
        (j.column(1).fixed_rows::<3>(0) - Vector3::new(th.cos(), th.sin(), 0.0)).norm() < 1e-12
    );
    assert!(j.column(1).fixed_rows::<3>(3).norm() == 0.0);
    assert!(
        (j.column(0).fixed_rows::<3>(0) - Vector3::new(-expected.y, expected.x, 0.0)).norm()
            < 1e-12
    );
}

#[test]
fn missing_file_error_names_the_path() {
    let e = Robot::from_urdf_file("/nonexistent/dir/arm.urdf").unwrap_err();
    assert!(matches!(e, RobotError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/dir/arm.urdf"), "{e}");
}

#[test]
fn malformed_urdf_is_a_parse_error() {
    let e = Robot::from_urdf_str("<robot name=\"x\"><link name=\"a\"></robot").unwrap_err();
    assert!(matches!(e, RobotError::Parse { .. }), "{e:?}");
    assert!(e.to_string().starts_with("malformed URDF <string>:"), "{e}");
}

#[test]
fn branching_tree_names_the_branching_link() {
    let s = r#"<robot name="y">
      <link name="torso"/><link name="left"/><link name="right"/>
      <joint name="jl" type="continuous"><parent link="torso"/><child link="left"/></joint>
      <joint name="jr" type="continuous"><parent link="torso"/><child link="right"/></joint>
    </robot>"#;
    match Robot::from_urdf_str(s).unwrap_err() {
        RobotError::NotSerialChain { link, branches } => {
            assert_eq!(link, "torso");
            assert_eq!(branches, ["left", "right"]);
        }
        e => panic!("expected NotSerialChain, got {e}"),
    }
}

#[test]
fn fixed_side_branches_are_allowed_and_addressable() {
    let s = r#"<robot name="y">
      <link name="b"/><link name="arm"/><link name="camera"/>
      <joint name="j" type="continuous"><parent link="b"/><child link="arm"/></joint>
      <joint name="c" type="fixed"><parent link="b"/><child link="camera"/>
        <origin xyz="0 0 1"/></joint>
    </robot>"#;
    let r = Robot::from_urdf_str(s).unwrap();
    assert_eq!(r.dof(), 1);
    let cam = r.fk(&[1.0], "camera").unwrap();
    assert!((cam.translation.vector.z - 1.0).abs() < 1e-12);
}

#[test]
fn unknown_link_and_bad_joints_give_clear_errors() {
    let robot = Robot::ur5e_probe();
    let e = robot.fk(&[0.0; 6], "gripper").unwrap_err().to_string();
    assert!(
        e.contains("unknown link `gripper`") && e.contains("flange"),
        "{e}"
    );
    let e = robot.fk(&[0.0; 7], "flange").unwrap_err().to_string();
    assert!(e.contains("expected 6") && e.contains("got 7"), "{e}");
    let e = robot
        .jacobian(&[0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0], "flange")
        .unwrap_err()
        .to_string();
    assert!(e.contains("shoulder_lift_joint"), "{e}");
    let s = r#"<robot name="f"><link name="a"/><link name="b"/>
      <joint name="float" type="floating"><parent link="a"/><child link="b"/></joint></robot>"#;
    let e = Robot::from_urdf_str(s).unwrap_err().to_string();
    assert!(e.contains("float") && e.contains("floating"), "{e}");
    let s = r#"<robot name="f"><link name="a"/><link name="b"/>
      <joint name="z" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint></robot>"#;
    let e = Robot::from_urdf_str(s).unwrap_err().to_string();
    assert!(e.contains("`z`") && e.contains("axis"), "{e}");
}
