//! Behaviour of the force-limited Cartesian controller on the real UR5e +
//! probe model, with a 1-D tissue spring standing in for the patient (the
//! full contact simulation is exercised in `us_sim`'s env tests).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use us_core::config::{ContactConfig, ControllerConfig, RegulatedForce};
use us_core::controller::{
    axial_force_n, ActionStatus, CartesianController, Joints, ProbeKinematics,
};
use us_core::quat;
use us_core::robot::Robot;
use us_core::{Action, Wrench};

const SERVO_HZ: f64 = 500.0;

/// The tissue pushing the probe back along its beam with `f` newtons, in the probe frame.
fn push(f: f64) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -f)
}

/// Probe pointing straight down (+z of the probe = -z of `base`) at `p`.
fn down_pose(p: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Joints that put the probe at `pose`, from an elbow-up, wrist-down seed.
fn joints_for(robot: &Robot, pose: &Isometry3<f64>) -> Joints {
    let seed = [0.0, -1.3, 1.6, -1.87, -1.57, 0.0];
    robot
        .probe_ik(pose, &seed)
        .expect("start pose is reachable")
}

fn controller(
    robot: &Robot,
    cfg: &ControllerConfig,
    rate: f64,
    p: [f64; 3],
) -> CartesianController {
    let q0 = joints_for(robot, &down_pose(p));
    CartesianController::new(cfg, rate, SERVO_HZ, q0, robot).unwrap()
}

/// Flat tissue whose surface is the plane z = `skin_z` in `base`, pressed by
/// a probe pointing down: the contact law of `us_sim::contact` in one dimension.
struct Spring {
    skin_z: f64,
    law: ContactConfig,
    last_depth: f64,
}

impl Spring {
    fn new(skin_z: f64) -> Self {
        Self {
            skin_z,
            law: ContactConfig::default(),
            last_depth: 0.0,
        }
    }

    /// Compressive force along the probe axis at probe origin height `z`.
    fn force(&mut self, z: f64) -> f64 {
        let d = (self.skin_z - z).max(0.0);
        let rate = (d - self.last_depth) * SERVO_HZ;
        self.last_depth = d;
        if d == 0.0 {
            return 0.0;
        }
        let c = &self.law;
        let elastic = c.stiffness_n_per_m
            * d
            * (1.0 + (d / c.stiffening_depth_m).powf(c.stiffening_exponent));
        (elastic + c.damping_n_s_per_m * rate).max(0.0)
    }
}

#[test]
fn step_response_reaches_the_commanded_translation_within_one_control_period() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.05, 0.15]);
    let p0 = robot.probe_in_base(&c.joints()).translation.vector;
    let dp = Vector3::new(0.006, -0.004, 0.0);
    let out = c.set_action(
        &Action {
            dp: [dp.x, dp.y, dp.z],
            d_o: [0.0; 4],
        },
        &robot,
    );
    assert_eq!(out.status, ActionStatus::Accepted);
    let dir = dp.normalize();
    let mut max_along: f64 = 0.0;
    let mut max_across: f64 = 0.0;
    for _ in 0..c.ticks_per_action() {
        // Force at the setpoint: the admittance loop stays still.
        c.servo(&push(cfg.force_setpoint_n), &robot);
        let moved = robot.probe_in_base(&c.joints()).translation.vector - p0;
        max_along = max_along.max(moved.dot(&dir));
        max_across = max_across.max((moved - dir * moved.dot(&dir)).norm());
    }
    let end = robot.probe_in_base(&c.joints()).translation.vector - p0;
    assert!(
        (end - dp).norm() < 1e-4,
        "end error {:e} m",
        (end - dp).norm()
    );
    assert!(
        max_along <= dp.norm() + 5e-5,
        "overshoot {:e} m",
        max_along - dp.norm()
    );
    assert!(
        max_across < 2e-4,
        "path left the straight line by {max_across:e} m"
    );
}

#[test]
fn rotation_step_reaches_normalize_o_plus_do_within_one_control_period() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    let r0 = robot.probe_in_base(&c.joints()).rotation;
    let target = r0 * UnitQuaternion::from_euler_angles(0.04, -0.03, 0.05);
    let o0 = quat::to_wxyz(&r0);
    let d_o = quat::delta(o0, quat::to_wxyz(&target));
    let out = c.set_action(&Action { dp: [0.0; 3], d_o }, &robot);
    assert_eq!(out.status, ActionStatus::Accepted);
    let p0 = robot.probe_in_base(&c.joints()).translation.vector;
    for _ in 0..c.ticks_per_action() {
        c.servo(&push(cfg.force_setpoint_n), &robot);
    }
    let end = robot.probe_in_base(&c.joints());
    assert!(end.rotation.angle_to(&target) < 1e-3);
    // Rotation is about the centre of the transducer face: it stays put.
    assert!((end.translation.vector - p0).norm() < 1e-4);
}

#[test]
fn admittance_holds_the_setpoint_on_a_flat_spring_within_one_newton() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 10.0, [0.45, 0.0, 0.152]);
    // Skin 2 mm below the probe: the loop must find it and settle.
    let mut tissue = Spring::new(0.150);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst_after_settling: f64 = 0.0;
    let mut f = 0.0;
    for k in 0..(6.0 * SERVO_HZ) as usize {
        if k % c.ticks_per_action() as usize == 0 {
            // A slow lateral scan (~5 mm/s), as a sonographer would.
            let a = Action {
                dp: [rng.random_range(-5e-4..5e-4), 5e-4, 0.0],
                d_o: [0.0; 4],
            };
            c.set_action(&a, &robot);
        }
        let q = c.servo(&push(f), &robot);
        f = tissue.force(robot.probe_in_base(&q).translation.z);
        if k as f64 > 3.0 * SERVO_HZ {
            worst_after_settling = worst_after_settling.max((f - cfg.force_setpoint_n).abs());
        }
    }
    assert!(
        worst_after_settling < 1.0,
        "force error after settling {worst_after_settling} N"
    );
    assert_eq!(c.counters().force_limit_trips, 0);
}

/// The settled normal force on a spring whose surface normal is tilted by `tilt_rad` from the
/// beam (the reading is that normal force along the tilted normal), holding still.
fn settled_normal_force_on_tilted_skin(cfg: &ControllerConfig, tilt_rad: f64) -> f64 {
    let robot = Robot::ur5e_probe();
    let mut c = controller(&robot, cfg, 10.0, [0.45, 0.0, 0.152]);
    let mut tissue = Spring::new(0.150);
    let normal_in_probe = Vector3::new(tilt_rad.sin(), 0.0, -tilt_rad.cos());
    let mut n = 0.0;
    for _ in 0..(8.0 * SERVO_HZ) as usize {
        let q = c.servo(&(normal_in_probe * n), &robot);
        n = tissue.force(robot.probe_in_base(&q).translation.z);
    }
    n
}

#[test]
fn the_regulated_force_is_the_magnitude_or_the_axial_share_as_configured() {
    // Skin tilted 30 deg against the beam: holding the axial share at 8 N presses 8 / cos 30 deg
    // = 9.24 N into it; holding the magnitude presses 8 N.
    let tilt = 30f64.to_radians();
    let magnitude = ControllerConfig::default();
    assert_eq!(magnitude.regulated_force, RegulatedForce::Magnitude);
    let axial = ControllerConfig {
        regulated_force: RegulatedForce::Axial,
        ..ControllerConfig::default()
    };
    let sp = magnitude.force_setpoint_n;
    let held = settled_normal_force_on_tilted_skin(&magnitude, tilt);
    assert!((held - sp).abs() < 0.05, "magnitude held at {held} N");
    let pressed = settled_normal_force_on_tilted_skin(&axial, tilt);
    assert!(
        (pressed - sp / tilt.cos()).abs() < 0.05,
        "axial share held, {pressed} N"
    );
}

#[test]
fn axial_part_of_an_action_moves_the_setpoint_not_the_probe() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    let z0 = robot.probe_in_base(&c.joints()).translation.z;
    // 5 mm "into the patient" (probe +z is base -z here).
    let out = c.set_action(
        &Action {
            dp: [0.0, 0.0, -0.005],
            d_o: [0.0; 4],
        },
        &robot,
    );
    let expected = cfg.force_setpoint_n + cfg.force_nudge_n_per_m * 0.005;
    assert!((out.force_setpoint_n - expected).abs() < 1e-9);
    assert!(out.executed.dp.iter().all(|v| v.abs() < 1e-12));
    for _ in 0..c.ticks_per_action() {
        // Force already at the new setpoint: the probe must not move at all.
        c.servo(&push(expected), &robot);
    }
    let z1 = robot.probe_in_base(&c.joints()).translation.z;
    assert!((z1 - z0).abs() < 1e-9, "moved {} m", z1 - z0);
    // Pushing further saturates at the top of the band and is counted.
    let out = c.set_action(
        &Action {
            dp: [0.0, 0.0, -0.05],
            d_o: [0.0; 4],
        },
        &robot,
    );
    assert_eq!(out.force_setpoint_n, cfg.force_max_n);
    assert_eq!(out.status, ActionStatus::Clamped);
    assert_eq!(c.counters().clamped_setpoint, 1);
}

#[test]
fn non_finite_and_degenerate_actions_are_rejected_counted_and_the_probe_holds() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    let q0 = c.joints();
    let o = quat::to_wxyz(&robot.probe_in_base(&q0).rotation);
    let bad = [
        Action {
            dp: [f64::NAN, 0.0, 0.0],
            d_o: [0.0; 4],
        },
        Action {
            dp: [0.0; 3],
            d_o: [0.0, f64::INFINITY, 0.0, 0.0],
        },
        Action {
            dp: [0.001, 0.0, 0.0],
            d_o: [-o[0], -o[1], -o[2], -o[3]],
        },
    ];
    let statuses: Vec<_> = bad.iter().map(|a| c.set_action(a, &robot).status).collect();
    assert_eq!(
        statuses,
        [
            ActionStatus::RejectedNonFinite,
            ActionStatus::RejectedNonFinite,
            ActionStatus::RejectedDegenerate
        ]
    );
    for _ in 0..c.ticks_per_action() {
        let q = c.servo(&push(cfg.force_setpoint_n), &robot);
        assert!(q.iter().all(|v| v.is_finite()));
    }
    let moved = (robot.probe_in_base(&c.joints()).translation.vector
        - robot.probe_in_base(&q0).translation.vector)
        .norm();
    assert!(moved < 1e-9);
    assert_eq!(c.counters().rejected_non_finite, 2);
    assert_eq!(c.counters().rejected_degenerate, 1);
    assert_eq!(c.counters().actions, 3);
    assert_eq!(c.force_setpoint_n(), cfg.force_setpoint_n);
}

#[test]
fn oversized_translation_and_rotation_are_clamped_and_counted() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    let out = c.set_action(
        &Action {
            dp: [1e200, -3e199, 0.0],
            d_o: [0.0; 4],
        },
        &robot,
    );
    assert_eq!(out.status, ActionStatus::Clamped);
    let n = Vector3::from(out.executed.dp).norm();
    assert!((n - cfg.max_translation_m).abs() < 1e-12, "{n}");
    assert_eq!(c.counters().clamped_translation, 1);

    let o = quat::to_wxyz(&robot.probe_in_base(&c.joints()).rotation);
    let out = c.set_action(
        &Action {
            dp: [0.0; 3],
            d_o: [0.0, 5.0, -3.0, 1.0],
        },
        &robot,
    );
    let got = quat::from_wxyz(quat::apply_delta(o, out.executed.d_o).unwrap()).unwrap();
    let from = quat::from_wxyz(o).unwrap();
    assert!((from.angle_to(&got) - cfg.max_rotation_rad).abs() < 1e-9);
    assert_eq!(c.counters().clamped_rotation, 1);

    // Finite but overflowing: 1e300 squared is infinite; still a clamped rotation, not a panic.
    let out = c.set_action(
        &Action {
            dp: [0.0; 3],
            d_o: [1e300, -1e308, 1e308, 3e299],
        },
        &robot,
    );
    assert_eq!(out.status, ActionStatus::Clamped);
    assert!(out.executed.d_o.iter().all(|v| v.is_finite()));
    assert_eq!(c.counters().clamped_rotation, 2);
}

#[test]
fn goals_outside_the_workspace_box_are_pulled_back_in() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig {
        workspace_max_m: [0.452, 0.35, 0.5],
        ..ControllerConfig::default()
    };
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    let out = c.set_action(
        &Action {
            dp: [0.008, 0.0, 0.0],
            d_o: [0.0; 4],
        },
        &robot,
    );
    assert_eq!(out.status, ActionStatus::Clamped);
    assert!((out.executed.dp[0] - 0.002).abs() < 1e-9);
    assert_eq!(c.counters().clamped_workspace, 1);
    for _ in 0..c.ticks_per_action() {
        c.servo(&push(cfg.force_setpoint_n), &robot);
    }
    assert!(robot.probe_in_base(&c.joints()).translation.x <= 0.452 + 1e-9);
}

#[test]
fn above_the_hard_limit_the_probe_retracts_along_its_axis() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    // Even while an action asks to move sideways and deeper.
    c.set_action(
        &Action {
            dp: [0.005, 0.0, -0.01],
            d_o: [0.0; 4],
        },
        &robot,
    );
    let mut z = robot.probe_in_base(&c.joints()).translation.z;
    let x0 = robot.probe_in_base(&c.joints()).translation.x;
    for _ in 0..50 {
        let q = c.servo(&push(cfg.force_limit_n + 5.0), &robot);
        let p = robot.probe_in_base(&q).translation;
        assert!(p.z >= z - 1e-12, "went deeper while over the limit");
        z = p.z;
    }
    let p = robot.probe_in_base(&c.joints()).translation;
    assert!(p.z > 0.15 + 5e-4, "retracted only {} m", p.z - 0.15);
    assert!(
        (p.x - x0).abs() < 1e-6,
        "moved sideways while over the limit"
    );
    assert_eq!(c.counters().force_limit_trips, 1);
    assert_eq!(c.counters().force_limit_ticks, 50);
    // A NaN reading is treated as the worst case.
    let before = robot.probe_in_base(&c.joints()).translation.z;
    c.servo(&push(f64::NAN), &robot);
    c.servo(&push(f64::NAN), &robot);
    assert!(robot.probe_in_base(&c.joints()).translation.z >= before);
    assert_eq!(c.counters().bad_force_readings, 2);
}

#[test]
fn joint_speed_and_acceleration_limits_hold_on_every_tick() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig {
        joint_speed_limit_rad_s: 0.05,
        joint_acceleration_limit_rad_s2: 0.5,
        ..ControllerConfig::default()
    };
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    c.set_action(
        &Action {
            dp: [0.01, 0.0, 0.0],
            d_o: [0.0, 0.05, 0.0, 0.0],
        },
        &robot,
    );
    let dt = 1.0 / SERVO_HZ;
    let mut q_prev = c.joints();
    let mut v_prev = [0.0; 6];
    for _ in 0..1000 {
        let q = c.servo(&push(cfg.force_setpoint_n), &robot);
        for i in 0..6 {
            let v = (q[i] - q_prev[i]) / dt;
            assert!(
                v.abs() <= cfg.joint_speed_limit_rad_s + 1e-9,
                "joint {i} speed {v}"
            );
            let a = (v - v_prev[i]) / dt;
            assert!(
                a.abs() <= cfg.joint_acceleration_limit_rad_s2 + 1e-6,
                "joint {i} acceleration {a}"
            );
            v_prev[i] = v;
        }
        q_prev = q;
    }
    assert!(c.counters().joint_limited_ticks > 0);
}

#[test]
fn state_restore_continues_bit_identically() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 10.0, [0.45, 0.0, 0.15]);
    let run = |c: &mut CartesianController| -> Vec<u64> {
        let mut tissue = Spring::new(0.149);
        let mut bits = Vec::new();
        let mut f = 0.0;
        for k in 0..300 {
            if k % 50 == 0 {
                let s = k as f64 * 1e-5;
                c.set_action(
                    &Action {
                        dp: [s, -s, 1e-4],
                        d_o: [0.0, 0.001, 0.0, 0.0],
                    },
                    &robot,
                );
            }
            let q = c.servo(&push(f), &robot);
            f = tissue.force(robot.probe_in_base(&q).translation.z);
            bits.extend(q.iter().map(|v| v.to_bits()));
        }
        bits
    };
    run(&mut c);
    let saved = c.state();
    let first = run(&mut c);
    let counters = *c.counters();
    c.restore(&saved);
    let second = run(&mut c);
    assert_eq!(first, second);
    assert_eq!(*c.counters(), counters);
}

#[test]
fn control_rate_is_configurable_and_must_divide_the_servo_rate() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    assert_eq!(c.ticks_per_action(), 250);
    c.set_control_rate_hz(100.0).unwrap();
    assert_eq!(c.ticks_per_action(), 5);
    let err = c.set_control_rate_hz(3.0).unwrap_err();
    assert!(err.to_string().contains("control rate"), "{err}");
    assert!(c.set_control_rate_hz(f64::NAN).is_err());
    assert!(c.set_control_rate_hz(1000.0).is_err());
    // At 100 Hz the per-action translation is capped by the speed limit.
    let out = c.set_action(
        &Action {
            dp: [0.01, 0.0, 0.0],
            d_o: [0.0; 4],
        },
        &robot,
    );
    let cap = cfg.max_linear_speed_m_s / 100.0;
    assert!((out.executed.dp[0] - cap).abs() < 1e-12);
}

#[test]
fn ten_thousand_adversarial_actions_never_exceed_the_force_limit_on_a_spring() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 100.0, [0.45, 0.0, 0.1505]);
    let mut tissue = Spring::new(0.15);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut f = 0.0;
    let mut worst: f64 = 0.0;
    for _ in 0..10_000 {
        let a = match rng.random_range(0..4) {
            // Push straight in as hard as possible.
            0 => Action {
                dp: [0.0, 0.0, -1.0],
                d_o: [0.0; 4],
            },
            1 => Action {
                dp: [f64::NAN, 0.0, 0.0],
                d_o: [0.0, f64::NEG_INFINITY, 0.0, 0.0],
            },
            2 => Action::from_array(std::array::from_fn(|_| rng.random_range(-1.0..1.0))),
            _ => Action::from_array(std::array::from_fn(|_| rng.random_range(-0.01..0.01))),
        };
        c.set_action(&a, &robot);
        for _ in 0..c.ticks_per_action() {
            let q = c.servo(&push(f), &robot);
            f = tissue.force(robot.probe_in_base(&q).translation.z);
            worst = worst.max(f);
        }
    }
    assert!(worst <= cfg.force_limit_n, "force reached {worst} N");
    assert!(worst > cfg.force_min_n, "never pressed: {worst} N");
}

#[test]
fn axial_force_reads_the_compressive_force_along_the_beam() {
    // A sensor frame rotated 90 deg about the probe's x, so the beam is not its z axis.
    let ft_in_probe =
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    // Tissue pushes the probe along -z_probe with 6 N; express that in ft_sensor.
    let f_probe = Vector3::new(0.0, 0.0, -6.0);
    let w = Wrench {
        force: ft_in_probe.inverse() * f_probe,
        torque: Vector3::zeros(),
    };
    assert!((axial_force_n(&w, &ft_in_probe) - 6.0).abs() < 1e-12);
}

#[test]
fn orientation_goals_beyond_the_tilt_limit_are_turned_back() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig {
        max_tilt_rad: 0.05,
        ..ControllerConfig::default()
    };
    let mut c = controller(&robot, &cfg, 2.0, [0.45, 0.0, 0.15]);
    let r0 = robot.probe_in_base(&c.joints()).rotation;
    let target = r0 * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.08);
    let o0 = quat::to_wxyz(&r0);
    let out = c.set_action(
        &Action {
            dp: [0.0; 3],
            d_o: quat::delta(o0, quat::to_wxyz(&target)),
        },
        &robot,
    );
    assert_eq!(out.status, ActionStatus::Clamped);
    assert_eq!(c.counters().clamped_tilt, 1);
    for _ in 0..c.ticks_per_action() {
        c.servo(&push(cfg.force_setpoint_n), &robot);
    }
    let beam = robot.probe_in_base(&c.joints()).rotation * Vector3::z();
    let tilt = beam.angle(&-Vector3::z());
    assert!((tilt - 0.05).abs() < 1e-3, "tilt {tilt}");
}

#[test]
fn at_100_hz_a_stream_of_actions_is_tracked_at_the_commanded_speed() {
    let robot = Robot::ur5e_probe();
    let cfg = ControllerConfig::default();
    let mut c = controller(&robot, &cfg, 100.0, [0.42, -0.02, 0.15]);
    let p0 = robot.probe_in_base(&c.joints()).translation.vector;
    // 0.2 mm per 10 ms = 20 mm/s along base +y, for one second.
    for _ in 0..100 {
        c.set_action(
            &Action {
                dp: [0.0, 2e-4, 0.0],
                d_o: [0.0; 4],
            },
            &robot,
        );
        for _ in 0..c.ticks_per_action() {
            c.servo(&push(cfg.force_setpoint_n), &robot);
        }
    }
    let moved = robot.probe_in_base(&c.joints()).translation.vector - p0;
    // Each action starts where the arm is, so lag at the start costs at most a few steps.
    assert!((moved.y - 0.02).abs() < 1e-3, "moved {} m", moved.y);
    assert!(moved.x.abs() < 1e-4 && moved.z.abs() < 1e-4, "{moved:?}");
    assert_eq!(c.counters().clamped_translation, 0);
}
