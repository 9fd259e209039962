//! Hostile run-time inputs to the env (issue #14): a control rate the config
//! would reject, and a snapshot restored into an env of another config.

use us_core::config::Config;
use us_core::Action;
use us_sim::env::{Env, EnvError, StartPose};

fn env_of(text: &str) -> Env {
    Env::new(&Config::parse(text, "test").unwrap()).unwrap()
}

#[test]
fn a_control_rate_outside_the_config_range_is_rejected_naming_value_and_range() {
    let mut env = env_of("");
    // 1e-4 Hz divides the 500 Hz servo rate: the old check let one step run for hours.
    for hz in [1e-4, 0.05, 2000.0, f64::NAN, -10.0, 0.0] {
        let e = env.set_control_rate_hz(hz).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, EnvError::Config(_)), "{hz}: {e:?}");
        assert!(
            msg.contains("sim.control_rate_hz") && msg.contains("[0.1, 1000]"),
            "{hz}: {msg}"
        );
        assert_eq!(
            env.control_rate_hz(),
            2.0,
            "a rejected rate changes nothing"
        );
    }
    let e = env.set_control_rate_hz(3.0).unwrap_err().to_string();
    assert!(e.contains("divides sim.servo_rate_hz"), "{e}");
    // Within the range and dividing 500 Hz: accepted, as a config would be.
    for hz in [0.1, 10.0, 500.0] {
        env.set_control_rate_hz(hz).unwrap();
        assert_eq!(env.control_rate_hz(), hz);
    }
}

#[test]
fn a_snapshot_of_another_config_is_rejected_naming_the_sections() {
    let mut a = env_of("[sim]\ncontrol_rate_hz = 10.0\n");
    let mut b = env_of("[sim]\ncontrol_rate_hz = 10.0\n[contact]\nstiffness_n_per_m = 900.0\n");
    a.set_render_images(false);
    b.set_render_images(false);
    a.reset(2, StartPose::Sampled { seed: 1 }).unwrap();
    b.reset(2, StartPose::Sampled { seed: 1 }).unwrap();
    let snap = a.snapshot();
    let e = b.restore(&snap).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, EnvError::SnapshotConfig(_)), "{e:?}");
    assert!(
        msg.contains("[contact]") && !msg.contains("[sim]") && msg.contains("another config"),
        "{msg}"
    );
    // The same config, another env: restores and continues bit-identically.
    let mut c = env_of("[sim]\ncontrol_rate_hz = 10.0\n");
    c.set_render_images(false);
    c.restore(&snap).unwrap();
    let step = Action {
        dp: [1e-4, 0.0, 0.0],
        ..Action::default()
    };
    let (ra, rc) = (a.step(&step).unwrap(), c.step(&step).unwrap());
    assert_eq!(ra.observation.position, rc.observation.position);
    assert_eq!(ra.observation.wrench, rc.observation.wrench);
}
