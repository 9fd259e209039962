//! `us-runtime robot fk|ik` run as a real process: JSON on stdout, errors on
//! stderr with a non-zero exit status.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3};
use serde_json::Value;

mod common;
use common::{json_stdout, us_runtime};

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// UR5e flange by the textbook DH product (UR's published DH table), independent of the URDF.
fn dh_flange(q: &[f64; 6]) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let d = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996];
    let a = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0];
    let alpha = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
    let mut t = Matrix4::identity();
    for i in 0..6 {
        let (st, ct) = q[i].sin_cos();
        let (sa, ca) = f64::sin_cos(alpha[i]);
        #[rustfmt::skip]
        let m = Matrix4::new(
            ct, -st * ca,  st * sa, a[i] * ct,
            st,  ct * ca, -ct * sa, a[i] * st,
            0.0,      sa,       ca,      d[i],
            0.0,     0.0,      0.0,       1.0,
        );
        t *= m;
    }
    let r = UnitQuaternion::from_matrix(&t.fixed_view::<3, 3>(0, 0).into_owned());
    (Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]), r)
}

/// The joint vector of the README example, exactly as typed on the command line.
const JOINTS: &str = "0,-1.5708,1.5708,0,1.5708,0";

fn parse_joints(s: &str) -> [f64; 6] {
    let v: Vec<f64> = s.split(',').map(|x| x.parse().unwrap()).collect();
    v.try_into().unwrap()
}

#[test]
fn fk_flange_prints_the_dh_pose_as_json() {
    let out = us_runtime(&["robot", "fk", "--joints", JOINTS, "--link", "flange"]);
    let v = json_stdout(&out);
    assert_eq!(v["frame"], "base");
    assert_eq!(v["link"], "flange");
    let p = floats(&v["position"]);
    let o = floats(&v["orientation"]);
    assert_eq!((p.len(), o.len()), (3, 4));
    assert!(o[0] >= 0.0, "w must be >= 0: {o:?}");
    let (p_dh, r_dh) = dh_flange(&parse_joints(JOINTS));
    assert!(
        (Vector3::new(p[0], p[1], p[2]) - p_dh).norm() < 1e-9,
        "{p:?} vs {p_dh:?}"
    );
    let r = UnitQuaternion::from_quaternion(Quaternion::new(o[0], o[1], o[2], o[3]));
    assert!(r.angle_to(&r_dh) < 1e-9, "{o:?}");
}

#[test]
fn ik_then_fk_round_trips_through_the_cli() {
    let (pos, ori) = ("0.4,0.1,0.3", "0,1,0,0");
    let ik = json_stdout(&us_runtime(&[
        "robot",
        "ik",
        "--position",
        pos,
        "--orientation",
        ori,
        "--seed-joints",
        "0,-1.5708,1.5708,-1.5708,-1.5708,0",
    ]));
    let q = floats(&ik["joints"]);
    assert_eq!(q.len(), 6);
    let joints = q.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
    let fk = json_stdout(&us_runtime(&["robot", "fk", "--joints", &joints]));
    assert_eq!(fk["link"], "probe");
    let p = floats(&fk["position"]);
    let o = floats(&fk["orientation"]);
    for (a, b) in p.iter().zip([0.4, 0.1, 0.3]) {
        assert!((a - b).abs() < 1e-6, "{p:?}");
    }
    let r = UnitQuaternion::from_quaternion(Quaternion::new(o[0], o[1], o[2], o[3]));
    let target = UnitQuaternion::from_quaternion(Quaternion::new(0.0, 1.0, 0.0, 0.0));
    assert!(r.angle_to(&target) < 1e-6, "{o:?}");
}

#[test]
fn errors_exit_non_zero_with_a_clear_message() {
    let out = us_runtime(&["robot", "fk", "--joints", "0,1,2"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("expected 6") && err.contains("got 3"), "{err}");
    assert!(out.stdout.is_empty());

    let out = us_runtime(&[
        "robot",
        "ik",
        "--position",
        "2.5,0,0.3",
        "--orientation",
        "1,0,0,0",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unreachable"), "{err}");

    let out = us_runtime(&[
        "robot",
        "fk",
        "--joints",
        "0,0,0,0,0,0",
        "--urdf",
        "/no/such.urdf",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/no/such.urdf"));
}
