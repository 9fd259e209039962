//! The force limit as a guarantee (issue #14): for every config the validator accepts and
//! every action sequence, the true normal force stays at or below `force_limit_n`.
//!
//! The property test draws configs and attacks with `us_sim::soak` (the same generator the
//! million-tick soak of `make bench` uses); the regression tests are the hostile configs
//! that went past the limit before the force guard, the validator's checks and the tare.

use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use us_core::config::{Config, ConfigError, ForceLoopStiffness};
use us_core::Action;
use us_sim::env::{Env, StartPose};
use us_sim::soak::{attack, random_config};

/// Runs `steps` zero actions on `cfg` and returns the largest true normal force.
fn max_force_holding_still(cfg: &Config, steps: usize) -> f64 {
    let mut env = Env::new(cfg).expect("an accepted config builds an env");
    env.set_render_images(false);
    env.reset(3, StartPose::Sampled { seed: 7 }).unwrap();
    (0..steps)
        .map(|_| env.step(&Action::default()).unwrap().max_normal_force_n)
        .fold(0.0, f64::max)
}

/// The first hostile config of issue #14: stiff, quickly stiffening tissue and a fast, hot
/// admittance loop (about 10,000 N within 100 steps before).
fn stiff_and_hot() -> Config {
    let mut cfg = Config::default();
    cfg.controller.admittance_gain = 0.1;
    cfg.controller.max_linear_speed_m_s = 0.5;
    cfg.contact.stiffness_n_per_m = 5000.0;
    cfg.contact.stiffening_depth_m = 0.002;
    cfg.contact.stiffening_exponent = 4.0;
    cfg
}

#[test]
fn tissue_stiffer_than_the_guard_is_rated_for_is_refused_with_the_bound() {
    let err = stiff_and_hot().validate().unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, ConfigError::Inconsistent { .. }), "{msg}");
    assert!(
        msg.contains("controller.max_contact_stiffness_n_per_m"),
        "{msg}"
    );
    assert!(msg.contains("contact.stiffness_n_per_m"), "{msg}");
    // It names the value that would be accepted.
    let need = ForceLoopStiffness::of(&stiff_and_hot()).per_tick_n_per_m;
    assert!(msg.contains(&format!("{:.0}", need.ceil())), "{msg}");
}

#[test]
fn an_admittance_loop_that_would_ring_is_refused() {
    let mut cfg = stiff_and_hot();
    cfg.controller.max_contact_stiffness_n_per_m = 1e6;
    let msg = cfg.validate().unwrap_err().to_string();
    assert!(msg.contains("controller.admittance_gain"), "{msg}");
    assert!(msg.contains("loop gain"), "{msg}");
}

#[test]
fn a_sensor_noisier_than_the_protective_band_is_refused() {
    let mut cfg = Config::default();
    cfg.contact.force_noise_n = 2.0; // 3 sigma = 6 N > (20 - 15) / 2
    let msg = cfg.validate().unwrap_err().to_string();
    assert!(msg.contains("contact.force_noise_n"), "{msg}");
}

#[test]
fn stiff_tissue_with_a_fast_servo_holds_the_limit_once_rated() {
    // The hostile tissue, the fastest approach the validator allows on it.
    let mut cfg = stiff_and_hot();
    let need = ForceLoopStiffness::of(&cfg).per_tick_n_per_m;
    cfg.controller.max_contact_stiffness_n_per_m = need;
    cfg.controller.admittance_gain = 0.5 * cfg.sim.servo_rate_hz / need;
    cfg.validate().expect("rated and within the loop gain");
    let worst = max_force_holding_still(&cfg, 100);
    assert!(
        worst <= cfg.controller.force_limit_n,
        "true normal force reached {worst} N, limit {} N",
        cfg.controller.force_limit_n
    );
}

#[test]
fn a_positive_sensor_bias_cannot_hide_force_from_the_limit() {
    // Before the tare: +5 N of bias on a 20 N setpoint held a true 23.5 N on every step.
    let mut cfg = Config::default();
    cfg.contact.force_bias_n = 5.0;
    cfg.controller.force_setpoint_n = cfg.controller.force_max_n;
    let mut env = Env::new(&cfg).unwrap();
    env.set_render_images(false);
    env.reset(3, StartPose::Sampled { seed: 7 }).unwrap();
    let mut worst: f64 = 0.0;
    let mut last = 0.0;
    for _ in 0..40 {
        let r = env.step(&Action::default()).unwrap();
        worst = worst.max(r.max_normal_force_n);
        last = r.contact.normal_force_n;
    }
    assert!(worst <= cfg.controller.force_limit_n, "reached {worst} N");
    // The loop holds the true force at the setpoint, not the setpoint minus the bias.
    assert!(
        (last - cfg.controller.force_setpoint_n).abs() < 1.0,
        "holds {last} N"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(24)
    ))]

    /// Random accepted configs, adversarial actions: never over the limit.
    #[test]
    fn no_accepted_config_and_no_action_sequence_exceeds_the_limit(seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let cfg = random_config(&mut rng);
        prop_assume!(cfg.validate().is_ok());
        let r = attack(&cfg, seed % 1000, 8, &mut rng).unwrap();
        prop_assert!(
            r.max_over_limit_n <= 0.0,
            "true force {} N over the {} N limit; config {:?}",
            r.max_over_limit_n, cfg.controller.force_limit_n, cfg
        );
    }
}
