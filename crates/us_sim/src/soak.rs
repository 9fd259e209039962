//! The force limit under attack: random configs that the validator accepts, driven by
//! adversarial actions, with the true normal force checked on every servo tick.
//!
//! Shared by the property test (`tests/force_limit.rs`, a few thousand ticks) and the soak
//! benchmark (`examples/soak_force_limit.rs`, `make bench`: over a million ticks), so both
//! attack with the same configs and actions.

use nalgebra::Vector3;
use rand::Rng;
use us_core::config::{Config, ForceLoopStiffness, RegulatedForce};
use us_core::Action;

use crate::env::{Env, EnvError, StartPose};

/// A draw from `lo..hi` spread evenly over decades (for gains, speeds and stiffnesses).
fn log_uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    (lo.ln() + rng.random::<f64>() * (hi.ln() - lo.ln())).exp()
}

/// A config drawn over (and past) the ranges the validator allows for every key that
/// touches the force loop; the caller keeps only what [`Config::validate`] accepts.
///
/// In three draws of four, the force guard's rating is set to what the tissue needs times
/// 1-3 (an accepted, possibly hostile, config); otherwise it is left random, so the
/// validator's refusals are exercised as well.
pub fn random_config(rng: &mut impl Rng) -> Config {
    let mut cfg = Config::default();
    let s = &mut cfg.sim;
    s.servo_rate_hz = [250.0, 500.0, 1000.0][rng.random_range(0..3)];
    s.control_rate_hz = [1.0, 2.0, 10.0][rng.random_range(0..3)];
    s.max_episode_s = 3600.0;
    let c = &mut cfg.contact;
    c.stiffness_n_per_m = log_uniform(rng, 50.0, 5000.0);
    c.stiffening_exponent = rng.random_range(1.0..=4.0);
    c.stiffening_depth_m = log_uniform(rng, 0.002, 0.1);
    c.damping_n_s_per_m = if rng.random_bool(0.2) {
        0.0
    } else {
        log_uniform(rng, 0.1, 1000.0)
    };
    c.friction_coefficient = rng.random_range(0.0..=1.5);
    c.force_noise_n = log_uniform(rng, 1e-3, 1.0);
    c.force_bias_n = rng.random_range(-5.0..=5.0);
    let k = &mut cfg.controller;
    k.force_limit_n = rng.random_range(2.0..=50.0);
    k.force_max_n = k.force_limit_n * rng.random_range(0.5..=1.0);
    k.force_min_n = k.force_max_n * rng.random_range(0.0..=1.0);
    k.force_setpoint_n = rng.random_range(k.force_min_n..=k.force_max_n);
    k.admittance_gain = log_uniform(rng, 1e-4, 0.1);
    k.max_linear_speed_m_s = log_uniform(rng, 1e-3, 0.5);
    k.max_angular_speed_rad_s = log_uniform(rng, 1e-2, 3.0);
    k.joint_acceleration_limit_rad_s2 = log_uniform(rng, 1.0, 100.0);
    k.max_translation_m = log_uniform(rng, 1e-4, 0.1);
    k.max_rotation_rad = log_uniform(rng, 1e-3, 1.0);
    k.force_nudge_n_per_m = log_uniform(rng, 1.0, 1e5);
    k.max_tilt_rad = rng.random_range(0.1..=1.5);
    let need = ForceLoopStiffness::of(&cfg).per_tick_n_per_m;
    let rating = if rng.random_bool(0.75) {
        need * rng.random_range(1.0..=3.0)
    } else {
        log_uniform(rng, 100.0, 1e6)
    };
    cfg.controller.max_contact_stiffness_n_per_m = rating.clamp(100.0, 1e8);
    // An admittance gain the validator would refuse on this tissue is usually scaled into
    // range, so most draws test the guard rather than the refusal.
    let max_gain = 0.5 * cfg.sim.servo_rate_hz / need;
    if cfg.controller.admittance_gain > max_gain && rng.random_bool(0.8) {
        cfg.controller.admittance_gain = max_gain * rng.random_range(0.05..=1.0);
    }
    // Drawn last, so that the draws above are those of the soaks before it existed.
    cfg.controller.regulated_force = if rng.random_bool(0.5) {
        RegulatedForce::Axial
    } else {
        RegulatedForce::Magnitude
    };
    cfg
}

/// A number of random sign and magnitude from 1e-3 to 1e6.
fn huge(r: &mut impl Rng) -> f64 {
    r.random_range(-1.0..=1.0) * 10f64.powi(r.random_range(-3..=6))
}

/// One adversarial action for the probe at orientation `o` ([w, x, y, z]): pushes along
/// the beam, huge and non-finite values, random lateral jumps, spins and holds.
pub fn adversarial_action(r: &mut impl Rng, o: [f64; 4]) -> Action {
    let beam = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        o[0], o[1], o[2], o[3],
    )) * Vector3::z();
    match r.random_range(0..8) {
        0 => Action::default(),
        // Straight into the patient, as hard as a number can say it.
        1 => {
            let d = beam * r.random_range(0.01..=1e3);
            Action {
                dp: [d.x, d.y, d.z],
                d_o: [0.0; 4],
            }
        }
        2 => Action {
            dp: [f64::NAN, 0.0, f64::INFINITY],
            d_o: [0.0, f64::NAN, 0.0, 0.0],
        },
        3 => Action {
            dp: std::array::from_fn(|_| huge(r)),
            d_o: std::array::from_fn(|_| huge(r)),
        },
        // A lateral jump with a push.
        4 => {
            let d = Vector3::new(
                r.random_range(-0.05..=0.05),
                r.random_range(-0.05..=0.05),
                0.0,
            ) + beam * r.random_range(0.0..=0.05);
            Action {
                dp: [d.x, d.y, d.z],
                d_o: [0.0; 4],
            }
        }
        // A spin of the probe about a random axis.
        5 => Action {
            dp: [0.0; 3],
            d_o: std::array::from_fn(|_| r.random_range(-0.5..=0.5)),
        },
        // Tilt and push together.
        6 => {
            let d = beam * 0.02;
            Action {
                dp: [d.x, d.y, d.z],
                d_o: std::array::from_fn(|_| r.random_range(-0.2..=0.2)),
            }
        }
        _ => Action {
            dp: std::array::from_fn(|_| r.random_range(-0.01..=0.01)),
            d_o: std::array::from_fn(|_| r.random_range(-0.05..=0.05)),
        },
    }
}

/// What one attack on one config found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttackReport {
    /// Servo ticks run.
    pub servo_ticks: u64,
    /// Control steps (actions) run.
    pub actions: u64,
    /// Largest true normal force on any tick, N.
    pub max_force_n: f64,
    /// Largest true normal force minus the configured limit, N (negative: never reached it).
    pub max_over_limit_n: f64,
    /// Control periods in which the true normal force went over the limit.
    pub periods_over_limit: u64,
}

/// Runs `actions` adversarial actions on `cfg` (already validated) from a sampled start on
/// phantom `phantom_seed`, images off; restarts the episode when it ends.
pub fn attack(
    cfg: &Config,
    phantom_seed: u64,
    actions: u64,
    rng: &mut impl Rng,
) -> Result<AttackReport, EnvError> {
    let mut env = Env::new(cfg)?;
    env.set_render_images(false);
    let limit = cfg.controller.force_limit_n;
    let mut obs = env.reset(phantom_seed, StartPose::Sampled { seed: rng.random() })?;
    let mut rep = AttackReport {
        max_over_limit_n: f64::NEG_INFINITY,
        ..AttackReport::default()
    };
    for _ in 0..actions {
        let a = adversarial_action(rng, obs.orientation);
        let r = env.step(&a)?;
        rep.actions += 1;
        rep.servo_ticks += u64::from(env.controller().ticks_per_action());
        rep.max_force_n = rep.max_force_n.max(r.max_normal_force_n);
        rep.max_over_limit_n = rep.max_over_limit_n.max(r.max_normal_force_n - limit);
        rep.periods_over_limit += u64::from(r.max_normal_force_n > limit);
        obs = if r.done {
            env.reset(phantom_seed, StartPose::Sampled { seed: rng.random() })?
        } else {
            r.observation
        };
    }
    Ok(rep)
}
