//! The force-limited Cartesian controller: one action in per control period,
//! joint targets out at the servo rate.
//!
//! A plain struct with an explicit [`CartesianController::servo`] call per
//! servo tick (in the manner of copper-rs' `cu_pid`): no threads, no clocks,
//! its whole state is a value ([`ControllerState`]) that can be saved and
//! restored bit for bit.
//!
//! Per action ([`CartesianController::set_action`], DESIGN.md "Actions and
//! control"):
//! - it applies to the current reference pose when the arm follows it (within
//!   [`RESYNC_M`], [`RESYNC_RAD`]), else to the arm's pose; when resyncing to
//!   the arm, the reference's velocity is measured from the arm, or the arm's
//!   own momentum would be fed forward as if it were the reference's;
//! - non-finite or degenerate actions are rejected (the probe holds) and counted;
//! - `dP` is split along the beam axis (probe +z in `base`): the axial part
//!   nudges the force setpoint inside `[force_min_n, force_max_n]`, it never
//!   commands depth, so no action can push the probe into the patient;
//! - the lateral part is clamped to `max_translation_m` (and to what
//!   `max_linear_speed_m_s` allows in one control period), the goal is
//!   clamped into the workspace box;
//! - the orientation target `normalize(O + dO)` (w >= 0) is clamped to
//!   `max_rotation_rad` (and the angular speed limit) from the current
//!   orientation, and its beam to `max_tilt_rad` from straight down.
//!
//! Per servo tick ([`CartesianController::servo`]):
//! 1. minimum-jerk interpolation from the pose at the action to the goal over
//!    the control period, frozen while the force is in the protective band:
//!    the force magnitude, extrapolated [`LOOKAHEAD_S`] ahead at its smoothed
//!    rate of rise, above the midpoint of `force_max_n` and `force_limit_n`;
//! 2. admittance along the probe axis: the depth offset moves at
//!    `admittance_gain * (setpoint - measured force)`, the force's axial part or its
//!    magnitude (`regulated_force`), capped at
//!    `max_linear_speed_m_s`, and backs out at that speed in the band; it may
//!    lead the probe into the tissue by at most [`MAX_AXIAL_LEAD_M`]
//!    (anti-windup while the joints lag);
//! 3. workspace box (which never adds depth: backing out is always allowed),
//!    IK seeded with the current joints, joint speed and acceleration limits
//!    applied to all joints together so the Cartesian path keeps its shape;
//! 4. the hard force limit: above `force_limit_n` the output is replaced
//!    by a retraction along the probe axis;
//! 5. last, the force guard: the step is shortened so that no point of the face
//!    goes deeper than `(hold threshold - force) / max_contact_stiffness_n_per_m`
//!    this tick. With the tissue's per-tick stiffness within that rating (the
//!    config validator checks it), the true force after the tick is at most the
//!    hold threshold plus the reading's error, whatever the actions, gains or
//!    joint momentum: the limit is a guarantee, not a reaction.
//!
//! The band and the hard limit look at the magnitude of the measured force,
//! not only its axial part, so a tilted or rubbing probe cannot hide force
//! from them. With the default limits the probe moves at most
//! `max_linear_speed_m_s / servo_rate_hz` = 0.1 mm per tick, a fraction of a
//! newton on 0.6-2.4 N/mm tissue. The force given to [`CartesianController::servo`]
//! must be bias-free: the simulator tares the sensor in air at every reset, as an
//! F/T sensor is zeroed before contact, so a bias of either sign cannot hide force.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{ControllerConfig, RegulatedForce};
use crate::quat;
use crate::types::{Action, Wrench};

/// Number of joints of the arm (UR5e).
pub const N_JOINTS: usize = 6;

/// Joint positions (or velocities) of the arm, radians (rad/s).
pub type Joints = [f64; N_JOINTS];

/// Forward and inverse kinematics of the probe frame, as the controller needs them.
///
/// Implemented by `us_core::robot::Robot` for the probe link; any other arm
/// model can drive the controller by implementing it.
pub trait ProbeKinematics {
    /// Pose of the `probe` frame in `base` for joint positions `q`.
    fn probe_in_base(&self, q: &Joints) -> Isometry3<f64>;
    /// Joint positions that put the `probe` frame at `target` (in `base`),
    /// starting the search at `seed`; `None` when no solution was found.
    fn probe_ik(&self, target: &Isometry3<f64>, seed: &Joints) -> Option<Joints>;
}

/// A controller that cannot be built or re-timed with the values given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    /// A rate that is not positive and finite, or does not divide the servo rate.
    #[error("invalid {what} = {value} Hz: expected {expected}")]
    Rate {
        /// Which rate.
        what: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed, in words.
        expected: String,
    },
    /// Initial joints that are not finite.
    #[error("initial joint {index} = {value} is not finite: expected a finite angle in radians")]
    Joints {
        /// Index of the offending joint.
        index: usize,
        /// The value given.
        value: f64,
    },
}

/// What the controller did with one action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActionStatus {
    /// Executed as given.
    Accepted,
    /// Executed after clamping (translation, rotation, setpoint or workspace).
    Clamped,
    /// A component was NaN or infinite: rejected, the probe holds.
    RejectedNonFinite,
    /// `O + dO` has (near) zero norm, so it names no orientation: rejected, the probe holds.
    RejectedDegenerate,
}

/// The action as the controller executes it, and how it got there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionOutcome {
    /// The executed action: lateral `dP` (m, `base`) after clamps, and the
    /// `dO` from the current to the (clamped) target orientation. The axial
    /// part of the request is not in it: it went to the force setpoint.
    pub executed: Action,
    /// Whether it was accepted, clamped or rejected.
    pub status: ActionStatus,
    /// Force setpoint after this action, newtons.
    pub force_setpoint_n: f64,
}

/// Counters of everything the controller refused, clamped or overrode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControllerCounters {
    /// Actions received.
    pub actions: u64,
    /// Actions with a NaN or infinite component (rejected).
    pub rejected_non_finite: u64,
    /// Actions whose `O + dO` names no orientation (rejected).
    pub rejected_degenerate: u64,
    /// Actions whose lateral translation was clamped.
    pub clamped_translation: u64,
    /// Actions whose rotation was clamped.
    pub clamped_rotation: u64,
    /// Actions whose orientation goal was tilted back inside `max_tilt_rad`.
    pub clamped_tilt: u64,
    /// Actions whose axial part would have left the force band (setpoint saturated).
    pub clamped_setpoint: u64,
    /// Actions whose goal was moved back into the workspace box.
    pub clamped_workspace: u64,
    /// Servo ticks whose command was moved back into the workspace box.
    pub workspace_limited_ticks: u64,
    /// Servo ticks on which IK found no solution (the joints held).
    pub ik_failures: u64,
    /// Servo ticks on which a joint speed or acceleration limit was active.
    pub joint_limited_ticks: u64,
    /// Servo ticks on which motion was frozen because the force was in the protective band.
    pub force_hold_ticks: u64,
    /// Times the hard force limit was crossed (rising edges).
    pub force_limit_trips: u64,
    /// Servo ticks spent above the hard force limit (retracting).
    pub force_limit_ticks: u64,
    /// Servo ticks whose step into the tissue the force guard shortened (see [`FACE_REACH_M`]).
    pub force_guard_ticks: u64,
    /// Servo ticks with a non-finite force reading (treated as over the limit).
    pub bad_force_readings: u64,
}

/// The whole mutable state of the controller; restoring it continues bit-identically.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerState {
    /// Commanded (and, with an ideal servo, actual) joint positions, rad.
    pub q: Joints,
    /// Joint velocities of the last tick, rad/s.
    pub qd: Joints,
    /// IK solution of the previous tick (its change is the reference's joint velocity), rad.
    pub q_ref: Joints,
    /// Probe pose in `base` when the current action started.
    pub start: Isometry3<f64>,
    /// Lateral goal of the current action (probe in `base`).
    pub goal: Isometry3<f64>,
    /// Servo ticks of interpolation progress since the action.
    pub tick: u32,
    /// Depth offset along the probe axis that the admittance loop has added, m.
    pub axial_offset_m: f64,
    /// Force setpoint along the probe axis, N.
    pub force_setpoint_n: f64,
    /// True while the last force reading was above the hard limit.
    pub over_limit: bool,
    /// Magnitude of the previous force reading, N (`None` before the first one).
    pub force_prev_n: Option<f64>,
    /// Smoothed rise of the force magnitude per servo tick, N.
    pub force_rate_n: f64,
    /// Counters.
    pub counters: ControllerCounters,
}

/// The force of the wrench (measured in `ft_sensor`) in the `probe` frame.
pub fn force_in_probe(
    wrench_in_ft: &Wrench,
    ft_sensor_in_probe: &UnitQuaternion<f64>,
) -> Vector3<f64> {
    ft_sensor_in_probe * wrench_in_ft.force
}

/// Compressive contact force along the probe axis, newtons (positive = tissue
/// pushing the probe back), from the wrench in `ft_sensor`.
///
/// The wrench is what the tissue applies to the probe; the tissue pushes
/// towards -z of the probe frame (z is the beam, into the tissue), hence the sign.
pub fn axial_force_n(wrench_in_ft: &Wrench, ft_sensor_in_probe: &UnitQuaternion<f64>) -> f64 {
    -force_in_probe(wrench_in_ft, ft_sensor_in_probe).z
}

/// `normalize(o + d_o)` (DESIGN.md), robust to finite but huge `d_o`
/// (1e300 would overflow the norm): the sum is scaled by its largest entry
/// first. `None` when the sum is (near) zero and names no orientation.
fn orientation_target(o: [f64; 4], d_o: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let sum: [f64; 4] = std::array::from_fn(|i| o[i] + d_o[i]);
    let sum = if sum.iter().all(|v| v.is_finite()) {
        sum
    } else {
        // o is unit and negligible next to a d_o whose sum overflows.
        d_o
    };
    let big = sum.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if big < 1e-9 || !big.is_finite() {
        return None;
    }
    let q = quat::from_wxyz(sum.map(|v| v / big))?;
    quat::from_wxyz(quat::to_wxyz(&q))
}

/// How far ahead the protective band extrapolates the force, s: about the
/// time the arm needs to turn a 0.1 rad/s joint motion round at 10 rad/s^2.
pub const LOOKAHEAD_S: f64 = 0.02;

/// Largest distance between the arm and its reference (m) at which a new
/// action continues from the reference rather than from the arm.
pub const RESYNC_M: f64 = 0.002;
/// Largest angle between the arm and its reference (rad) at which a new action continues from the reference.
pub const RESYNC_RAD: f64 = 0.03;

/// Largest lead of the depth command over the probe along the beam, m: at
/// 0.6-2.4 N/mm tissue 0.5 mm is 0.3-1.2 N, caught well inside the protective band.
pub const MAX_AXIAL_LEAD_M: f64 = 0.0005;

/// Default distance of the farthest point of the transducer face from the probe origin, m
/// (the force guard's lever for rotations; [`CartesianController::set_face_reach_m`] sets
/// the real probe's): the shipped convex probe (`probe.radius_m` = 50 mm, 60 deg field of
/// view, 18 mm elevation width) reaches 26.5 mm; 30 mm bounds it.
pub const FACE_REACH_M: f64 = 0.03;

/// An upper bound of how much deeper into the tissue any point of a face of radius `reach`
/// goes between probe poses `now` and `next`: the origin's motion along the beam of `now`
/// (signed: backing out is negative), plus its motion across the beam in full (on skin
/// sloped up to 45 deg from the face a sideways step deepens by at most its length), plus
/// the rotation's lever.
pub fn face_deepening_m(now: &Isometry3<f64>, next: &Isometry3<f64>, reach_m: f64) -> f64 {
    let axis = now.rotation * Vector3::z();
    let d = next.translation.vector - now.translation.vector;
    let axial = d.dot(&axis);
    let across = (d - axis * axial).norm();
    axial + across + now.rotation.angle_to(&next.rotation) * reach_m
}

/// Minimum-jerk time scaling s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (Flash & Hogan 1985):
/// zero velocity and acceleration at both ends, so a step of poses is smooth for the joints.
fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Clamps a point into an axis-aligned box; true if it moved.
fn clamp_to_box(p: &mut Vector3<f64>, lo: &[f64; 3], hi: &[f64; 3]) -> bool {
    let mut moved = false;
    for i in 0..3 {
        let c = p[i].clamp(lo[i], hi[i]);
        if c != p[i] {
            p[i] = c;
            moved = true;
        }
    }
    moved
}

/// The force-limited Cartesian controller (see the module docs).
#[derive(Clone, Debug)]
pub struct CartesianController {
    cfg: ControllerConfig,
    servo_rate_hz: f64,
    control_rate_hz: f64,
    ticks_per_action: u32,
    face_reach_m: f64,
    state: ControllerState,
}

impl CartesianController {
    /// A controller holding the probe where joints `q0` put it.
    ///
    /// `control_rate_hz` must divide `servo_rate_hz` (e.g. 2, 10 or 100 Hz into 500 Hz).
    pub fn new(
        cfg: &ControllerConfig,
        control_rate_hz: f64,
        servo_rate_hz: f64,
        q0: Joints,
        kin: &impl ProbeKinematics,
    ) -> Result<Self, ControllerError> {
        if !(servo_rate_hz.is_finite() && servo_rate_hz > 0.0) {
            return Err(ControllerError::Rate {
                what: "servo rate",
                value: servo_rate_hz,
                expected: "a positive, finite rate".into(),
            });
        }
        let pose = kin.probe_in_base(&q0);
        let mut c = Self {
            cfg: cfg.clone(),
            servo_rate_hz,
            control_rate_hz,
            ticks_per_action: 1,
            face_reach_m: FACE_REACH_M,
            state: ControllerState {
                q: q0,
                qd: [0.0; N_JOINTS],
                q_ref: q0,
                start: pose,
                goal: pose,
                tick: 0,
                axial_offset_m: 0.0,
                force_setpoint_n: cfg.force_setpoint_n,
                over_limit: false,
                force_prev_n: None,
                force_rate_n: 0.0,
                counters: ControllerCounters::default(),
            },
        };
        c.set_control_rate_hz(control_rate_hz)?;
        c.reset(q0, kin)?;
        Ok(c)
    }

    /// Re-times the controller; takes effect at the next action.
    pub fn set_control_rate_hz(&mut self, control_rate_hz: f64) -> Result<(), ControllerError> {
        let ratio = self.servo_rate_hz / control_rate_hz;
        let n = ratio.round();
        if !(control_rate_hz.is_finite() && control_rate_hz > 0.0)
            || n < 1.0
            || (ratio - n).abs() > 1e-9
        {
            return Err(ControllerError::Rate {
                what: "control rate",
                value: control_rate_hz,
                expected: format!(
                    "a positive rate that divides the servo rate {} Hz exactly",
                    self.servo_rate_hz
                ),
            });
        }
        self.control_rate_hz = control_rate_hz;
        self.ticks_per_action = n as u32;
        Ok(())
    }

    /// Puts the controller at rest at joints `q`: no motion, setpoint back to
    /// its configured value, counters cleared.
    pub fn reset(&mut self, q: Joints, kin: &impl ProbeKinematics) -> Result<(), ControllerError> {
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ControllerError::Joints { index, value });
        }
        let pose = kin.probe_in_base(&q);
        self.state = ControllerState {
            q,
            qd: [0.0; N_JOINTS],
            q_ref: q,
            start: pose,
            goal: pose,
            tick: self.ticks_per_action,
            axial_offset_m: 0.0,
            force_setpoint_n: self.cfg.force_setpoint_n,
            over_limit: false,
            force_prev_n: None,
            force_rate_n: 0.0,
            counters: ControllerCounters::default(),
        };
        Ok(())
    }

    /// Sets the distance of the probe face's farthest point from the probe origin, m (the
    /// force guard's lever for rotations); ignored unless positive and finite.
    pub fn set_face_reach_m(&mut self, reach_m: f64) {
        if reach_m.is_finite() && reach_m > 0.0 {
            self.face_reach_m = reach_m;
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// Control rate, Hz.
    pub fn control_rate_hz(&self) -> f64 {
        self.control_rate_hz
    }

    /// Servo rate, Hz.
    pub fn servo_rate_hz(&self) -> f64 {
        self.servo_rate_hz
    }

    /// Servo ticks per control period.
    pub fn ticks_per_action(&self) -> u32 {
        self.ticks_per_action
    }

    /// Current joint positions (the last joint targets), rad.
    pub fn joints(&self) -> Joints {
        self.state.q
    }

    /// Current force setpoint, N.
    pub fn force_setpoint_n(&self) -> f64 {
        self.state.force_setpoint_n
    }

    /// Counters of rejected, clamped and overridden commands.
    pub fn counters(&self) -> &ControllerCounters {
        &self.state.counters
    }

    /// A copy of the whole mutable state.
    pub fn state(&self) -> ControllerState {
        self.state.clone()
    }

    /// Restores a state taken with [`CartesianController::state`].
    pub fn restore(&mut self, state: &ControllerState) {
        self.state = state.clone();
    }

    /// Force above which lateral and rotational motion is frozen: halfway
    /// between the top of the setpoint band and the hard limit, so that the
    /// hard limit is a last resort, not the normal way to stop.
    fn hold_threshold_n(&self) -> f64 {
        0.5 * (self.cfg.force_max_n + self.cfg.force_limit_n)
    }

    /// Accepts one action (at the control rate) and plans its execution over
    /// the next control period, starting from where the probe is now.
    pub fn set_action(&mut self, action: &Action, kin: &impl ProbeKinematics) -> ActionOutcome {
        self.state.counters.actions += 1;
        let actual = kin.probe_in_base(&self.state.q);
        // Continue from the reference where the arm is following it, so a
        // stream of actions integrates exactly (P + dP, step after step) even
        // while the arm lags; from the arm itself when it is not (after a
        // hold, a limit or a reset), so nothing accumulates.
        let s = min_jerk(self.state.tick as f64 / self.ticks_per_action as f64);
        let ref_p = self
            .state
            .start
            .translation
            .vector
            .lerp(&self.state.goal.translation.vector, s);
        let ref_r = self
            .state
            .start
            .rotation
            .slerp(&self.state.goal.rotation, s);
        let cmd_p = ref_p + (ref_r * Vector3::z()) * self.state.axial_offset_m;
        let in_sync = (cmd_p - actual.translation.vector).norm() < RESYNC_M
            && ref_r.angle_to(&actual.rotation) < RESYNC_RAD;
        let now = if in_sync {
            Isometry3::from_parts(Translation3::from(ref_p), ref_r)
        } else {
            self.state.axial_offset_m = 0.0;
            self.state.q_ref = self.state.q;
            actual
        };
        let hold = |c: &mut Self, status| {
            c.state.start = now;
            c.state.goal = now;
            c.state.tick = c.ticks_per_action;
            ActionOutcome {
                executed: Action::default(),
                status,
                force_setpoint_n: c.state.force_setpoint_n,
            }
        };
        if !action.is_finite() {
            self.state.counters.rejected_non_finite += 1;
            return hold(self, ActionStatus::RejectedNonFinite);
        }
        let o_now = quat::to_wxyz(&now.rotation);
        let Some(target) = orientation_target(o_now, action.d_o) else {
            self.state.counters.rejected_degenerate += 1;
            return hold(self, ActionStatus::RejectedDegenerate);
        };
        let mut clamped = false;
        let period = 1.0 / self.control_rate_hz;

        // Split dP along the beam axis; scale first so huge finite values cannot overflow.
        let dp = Vector3::from(action.dp);
        let axis = now.rotation * Vector3::z();
        let axial = dp.dot(&axis);
        let mut lateral = dp - axis * axial;
        let want = self.state.force_setpoint_n + self.cfg.force_nudge_n_per_m * axial;
        let setpoint = want.clamp(self.cfg.force_min_n, self.cfg.force_max_n);
        if setpoint != want {
            self.state.counters.clamped_setpoint += 1;
            clamped = true;
        }
        self.state.force_setpoint_n = setpoint;

        let max_t = self
            .cfg
            .max_translation_m
            .min(self.cfg.max_linear_speed_m_s * period);
        let big = lateral.amax();
        let norm = if big > 0.0 {
            big * (lateral / big).norm()
        } else {
            0.0
        };
        if norm > max_t {
            lateral *= max_t / norm;
            self.state.counters.clamped_translation += 1;
            clamped = true;
        }
        let mut goal_p = now.translation.vector + lateral;
        if clamp_to_box(
            &mut goal_p,
            &self.cfg.workspace_min_m,
            &self.cfg.workspace_max_m,
        ) {
            self.state.counters.clamped_workspace += 1;
            clamped = true;
        }

        let max_r = self
            .cfg
            .max_rotation_rad
            .min(self.cfg.max_angular_speed_rad_s * period);
        let angle = now.rotation.angle_to(&target);
        let goal_r = if angle > max_r {
            self.state.counters.clamped_rotation += 1;
            clamped = true;
            // angle <= pi, and a rotation of exactly pi has no unique slerp: nudge by its axis.
            now.rotation
                .try_slerp(&target, max_r / angle, 1e-9)
                .unwrap_or_else(|| {
                    let rel = now.rotation.inverse() * target;
                    let ax = rel.axis().unwrap_or(Vector3::x_axis());
                    now.rotation * UnitQuaternion::from_axis_angle(&ax, max_r)
                })
        } else {
            target
        };
        let goal_r = self.limit_tilt(goal_r, &mut clamped);

        let goal = Isometry3::from_parts(Translation3::from(goal_p), goal_r);
        self.state.start = now;
        self.state.goal = goal;
        self.state.tick = 0;
        let executed_dp = goal_p - now.translation.vector;
        let executed = Action {
            dp: [executed_dp.x, executed_dp.y, executed_dp.z],
            d_o: quat::delta(o_now, quat::to_wxyz(&goal_r)),
        };
        ActionOutcome {
            executed,
            status: if clamped {
                ActionStatus::Clamped
            } else {
                ActionStatus::Accepted
            },
            force_setpoint_n: setpoint,
        }
    }

    /// Turns `r` back so that its beam is at most `max_tilt_rad` from straight down.
    fn limit_tilt(&mut self, r: UnitQuaternion<f64>, clamped: &mut bool) -> UnitQuaternion<f64> {
        let beam = r * Vector3::z();
        let down = -Vector3::z();
        let tilt = beam.angle(&down);
        if tilt <= self.cfg.max_tilt_rad {
            return r;
        }
        self.state.counters.clamped_tilt += 1;
        *clamped = true;
        let axis = Unit::try_new(beam.cross(&down), 1e-12).unwrap_or(Vector3::x_axis());
        UnitQuaternion::from_axis_angle(&axis, tilt - self.cfg.max_tilt_rad) * r
    }

    /// One servo tick: takes the measured force of the tissue on the probe,
    /// in the `probe` frame (N, see [`force_in_probe`]), and returns the joint
    /// targets. The force loop regulates its compressive part along the beam
    /// (`-z`); the protective band and the hard limit act on its magnitude,
    /// so a tilted or rubbing probe cannot hide force from them.
    pub fn servo(&mut self, force_in_probe: &Vector3<f64>, kin: &impl ProbeKinematics) -> Joints {
        let dt = 1.0 / self.servo_rate_hz;
        let cfg = &self.cfg;
        let (f, f_total) = if force_in_probe.iter().all(|v| v.is_finite()) {
            (-force_in_probe.z, force_in_probe.norm())
        } else {
            // An unreadable sensor is treated as the worst case: retract.
            self.state.counters.bad_force_readings += 1;
            (f64::INFINITY, f64::INFINITY)
        };
        let over = f_total > cfg.force_limit_n;
        if over {
            if !self.state.over_limit {
                self.state.counters.force_limit_trips += 1;
            }
            self.state.counters.force_limit_ticks += 1;
        }
        self.state.over_limit = over;

        // 1. Interpolation, frozen in the protective band. The band looks
        // ahead by the time the arm needs to reverse (its joint acceleration
        // limit), so a force that is rising fast is caught before the limit.
        if f_total.is_finite() {
            if let Some(prev) = self.state.force_prev_n {
                let rise = f_total - prev;
                // Exponential smoothing over ~5 ticks: sensor noise differentiated raw would trip it.
                self.state.force_rate_n += 0.2 * (rise - self.state.force_rate_n);
            }
            self.state.force_prev_n = Some(f_total);
        }
        let lookahead_ticks = LOOKAHEAD_S * self.servo_rate_hz;
        let f_ahead = f_total + self.state.force_rate_n.max(0.0) * lookahead_ticks;
        let in_band = f_ahead > self.hold_threshold_n();
        if in_band {
            self.state.counters.force_hold_ticks += 1;
        } else if self.state.tick < self.ticks_per_action {
            self.state.tick += 1;
        }
        let s = min_jerk(self.state.tick as f64 / self.ticks_per_action as f64);
        let (start, goal) = (&self.state.start, &self.state.goal);
        let p_ref = start.translation.vector.lerp(&goal.translation.vector, s);
        let r_ref = start.rotation.slerp(&goal.rotation, s);
        let axis = r_ref * Vector3::z();

        // 2. Admittance along the probe axis (positive offset = deeper).
        let v_max = cfg.max_linear_speed_m_s;
        let v_ax = if in_band {
            // In the protective band and above the limit: back off at full speed.
            -v_max
        } else {
            let held = match cfg.regulated_force {
                RegulatedForce::Axial => f,
                RegulatedForce::Magnitude => f_total,
            };
            (cfg.admittance_gain * (self.state.force_setpoint_n - held)).clamp(-v_max, v_max)
        };
        self.state.axial_offset_m += v_ax * dt;

        // 3. Workspace, IK, joint limits.
        let wanted = p_ref + axis * self.state.axial_offset_m;
        let mut p_cmd = wanted;
        if clamp_to_box(&mut p_cmd, &cfg.workspace_min_m, &cfg.workspace_max_m) {
            self.state.counters.workspace_limited_ticks += 1;
            // A wall oblique to a tilted beam would push the probe deeper:
            // the box never adds depth (backing out is always allowed).
            let deeper = (p_cmd - wanted).dot(&axis);
            if deeper > 0.0 {
                p_cmd -= axis * deeper;
            }
            // Keep the admittance from winding up against the wall.
            self.state.axial_offset_m = self.state.axial_offset_m.min((p_cmd - p_ref).dot(&axis));
        }
        // Anti-windup: while the arm lags (joint limits), the depth command
        // may lead the probe into the tissue by at most MAX_AXIAL_LEAD_M.
        // The arm's pose now, before this tick's motion (also the hard limit's and the guard's).
        let pose_now = kin.probe_in_base(&self.state.q);
        let p_now = pose_now.translation.vector;
        let lead = (p_cmd - p_now).dot(&axis);
        if lead > MAX_AXIAL_LEAD_M {
            p_cmd -= axis * (lead - MAX_AXIAL_LEAD_M);
            self.state.axial_offset_m -= lead - MAX_AXIAL_LEAD_M;
        }
        let cmd = Isometry3::from_parts(Translation3::from(p_cmd), r_ref);
        let (mut q_new, mut q_ref) = self.track(&cmd, kin, dt);

        // 4. Hard force limit, after everything else: never go deeper while above it.
        if over {
            let now = pose_now;
            let next = kin.probe_in_base(&q_new);
            let now_axis = now.rotation * Vector3::z();
            let deeper = (next.translation.vector - now.translation.vector).dot(&now_axis);
            if deeper > -v_max * dt * 0.5 {
                let mut back = now;
                back.translation.vector -= now_axis * (v_max * dt);
                (q_new, q_ref) = self.track(&back, kin, dt);
            }
        }
        let q_new = self.guard_force(q_new, &pose_now, f_total, kin);
        self.state.q_ref = q_ref;
        for (i, qn) in q_new.iter().enumerate() {
            self.state.qd[i] = (qn - self.state.q[i]) / dt;
        }
        self.state.q = q_new;
        q_new
    }

    /// The force guard (step 5 of the servo), which makes the limit a guarantee: within one tick,
    /// going `x` deeper adds at most `max_contact_stiffness_n_per_m * x` of force (the
    /// validator checks the tissue against that rating), so the face may go at most
    /// `(hold threshold - force) / rating` deeper. A longer step is shortened along its
    /// joint-space line, braking harder than the acceleration limit if it must (a
    /// protective stop: the limit outranks smoothness), and counted.
    fn guard_force(
        &mut self,
        q_new: Joints,
        now: &Isometry3<f64>,
        force_n: f64,
        kin: &impl ProbeKinematics,
    ) -> Joints {
        let q = self.state.q;
        let room_n = (self.hold_threshold_n() - force_n).max(0.0);
        let allowed = room_n / self.cfg.max_contact_stiffness_n_per_m;
        let deeper = face_deepening_m(now, &kin.probe_in_base(&q_new), self.face_reach_m);
        if deeper <= allowed {
            return q_new;
        }
        self.state.counters.force_guard_ticks += 1;
        let alpha = allowed / deeper;
        let shortened: Joints = std::array::from_fn(|i| q[i] + alpha * (q_new[i] - q[i]));
        // FK is not linear in the joints: check the shortened step, hold if it still goes too far.
        if face_deepening_m(now, &kin.probe_in_base(&shortened), self.face_reach_m)
            <= allowed * (1.0 + 1e-6)
        {
            shortened
        } else {
            q
        }
    }

    /// Joint positions one tick towards the IK solution of `target`, within
    /// the joint speed and acceleration limits, and that IK solution (changes
    /// only the counters).
    fn track(
        &mut self,
        target: &Isometry3<f64>,
        kin: &impl ProbeKinematics,
        dt: f64,
    ) -> (Joints, Joints) {
        let q = self.state.q;
        let Some(q_t) = kin
            .probe_ik(target, &q)
            .filter(|s| s.iter().all(|v| v.is_finite()))
        else {
            self.state.counters.ik_failures += 1;
            return (q, self.state.q_ref);
        };
        let v_max = self.cfg.joint_speed_limit_rad_s;
        let a_max = self.cfg.joint_acceleration_limit_rad_s2;
        let mut v = [0.0; N_JOINTS];
        let mut limited = false;
        for i in 0..N_JOINTS {
            let e = q_t[i] - q[i];
            let v_want = e / dt;
            // The reference's own joint speed, so that a moving target is tracked without lag.
            let v_ff = ((q_t[i] - self.state.q_ref[i]) / dt).clamp(-v_max, v_max);
            // Fastest speed relative to the target from which the joint can
            // still stop on it: no overshoot when the acceleration limit bites.
            let v_stop = (2.0 * a_max * e.abs()).sqrt().max(a_max * dt);
            v[i] = v_ff + (v_want - v_ff).clamp(-v_stop, v_stop);
            limited |= (v[i] - v_want).abs() > 1e-12;
        }
        // Speed and acceleration limits scale all joints together: per-joint
        // clipping would bend the Cartesian path, and a bent path of a probe
        // rotating about its face swings the face into the tissue.
        let fastest = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        if fastest > v_max {
            v.iter_mut().for_each(|x| *x *= v_max / fastest);
            limited = true;
        }
        let mut alpha: f64 = 1.0;
        for (vi, vp) in v.iter().zip(&self.state.qd) {
            let change = (vi - vp).abs();
            if change > a_max * dt {
                alpha = alpha.min(a_max * dt / change);
            }
        }
        if alpha < 1.0 {
            limited = true;
        }
        let mut out = q;
        for i in 0..N_JOINTS {
            let vp = self.state.qd[i];
            // A convex blend of two speeds within the limit stays within it.
            let vi = vp + alpha * (v[i] - vp);
            out[i] = q[i] + vi * dt;
        }
        if limited {
            self.state.counters.joint_limited_ticks += 1;
        }
        (out, q_t)
    }
}

/// Name of the probe link in `assets/ur5e_probe.urdf` (centre of the transducer face).
pub const PROBE_LINK: &str = "probe";

impl ProbeKinematics for crate::robot::Robot {
    fn probe_in_base(&self, q: &Joints) -> Isometry3<f64> {
        self.fk(q, PROBE_LINK)
            .expect("a finite 6-joint vector and the shipped probe link are always valid")
    }

    fn probe_ik(&self, target: &Isometry3<f64>, seed: &Joints) -> Option<Joints> {
        let q = self.ik(target, PROBE_LINK, seed).ok()?;
        q.try_into().ok()
    }
}
