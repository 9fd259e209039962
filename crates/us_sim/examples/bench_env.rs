//! Measures env throughput and the closed-loop sonographer.
//!
//! `cargo run --release -p us_sim --example bench_env -- [--json] [--episodes N] [--steps N]`
//!
//! Without `--json` it prints one JSON object of the figures below; with
//! `--json` the last stdout line is a JSON list of `{"name", "value", "unit"}`
//! (the format `bench/collect.py` merges).
//!
//! - `steps_per_s_default`: `Env::step` at the configured rates (2 Hz control,
//!   500 Hz servo, 10 Hz sample: 250 servo ticks and 5 rendered samples per step);
//! - `steps_per_s_headless_500hz`: one servo tick per step, no images (the
//!   force-limit property test's setting);
//! - `sonographer_*`: the hand-guiding sonographer at 10 Hz (images rendered)
//!   from seeded starts on phantoms 0..N: success = reached an acceptable state
//!   and then held it for 20 consecutive samples.

use std::time::Instant;

use us_core::config::Config;
use us_core::Action;
use us_sim::env::{Env, StartPose};
use us_sim::sonographer::Sonographer;

/// Consecutive acceptable samples (2 s at 10 Hz) that count as holding the standard plane.
const HOLD_STEPS: usize = 20;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut episodes = 10u64;
    let mut steps = 40usize;
    let mut json = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--episodes" => episodes = args.next().ok_or("--episodes needs a value")?.parse()?,
            "--steps" => steps = args.next().ok_or("--steps needs a value")?.parse()?,
            "--json" => json = true,
            "--bench" => {}
            other => {
                return Err(format!(
                    "unknown argument {other:?}: expected --json, --episodes N or --steps N"
                )
                .into())
            }
        }
    }
    let cfg = Config::default();
    let mut env = Env::new(&cfg)?;

    env.reset(0, StartPose::Sampled { seed: 1 })?;
    let t = Instant::now();
    for _ in 0..steps {
        env.step(&Action::default())?;
    }
    let default_rate = steps as f64 / t.elapsed().as_secs_f64();

    env.set_render_images(false);
    env.set_control_rate_hz(cfg.sim.servo_rate_hz)?;
    env.reset(0, StartPose::Sampled { seed: 2 })?;
    let n = 5000;
    let t = Instant::now();
    for _ in 0..n {
        env.step(&Action::default())?;
    }
    let headless_rate = n as f64 / t.elapsed().as_secs_f64();

    env.set_render_images(true);
    env.set_control_rate_hz(cfg.sim.sample_rate_hz)?;
    let mut successes = 0;
    let mut steps_to_accept = Vec::new();
    let mut final_dist_mm = Vec::new();
    let t = Instant::now();
    let mut total_steps = 0usize;
    for ep in 0..episodes {
        env.reset(ep, StartPose::Sampled { seed: 100 + ep })?;
        let mut son = Sonographer::new(&cfg.sonographer, 200 + ep);
        let mut first = None;
        let mut held = 0usize;
        let max_steps = (cfg.sim.max_episode_s * cfg.sim.sample_rate_hz) as usize;
        for k in 0..max_steps {
            let a = son.action_for(&env.probe_in_base(), &env.standard_plane_in_base());
            let r = env.step(&a)?;
            total_steps += 1;
            if first.is_some() {
                held = if r.acceptable { held + 1 } else { 0 };
                if held >= HOLD_STEPS {
                    break;
                }
            } else if r.acceptable {
                first = Some(k + 1);
            }
        }
        // Success: reached the standard plane and then stayed on it for HOLD_STEPS samples.
        if let (Some(k), true) = (first, held >= HOLD_STEPS) {
            successes += 1;
            steps_to_accept.push(k as f64);
        }
        final_dist_mm.push(env.errors().distance_m * 1e3);
    }
    let son_rate = total_steps as f64 / t.elapsed().as_secs_f64();
    let mean = |v: &[f64]| {
        if v.is_empty() {
            f64::NAN
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    let success_rate = successes as f64 / episodes as f64;
    let mean_steps = mean(&steps_to_accept);
    let mean_dist = mean(&final_dist_mm);
    if json {
        // NaN (no success) is not JSON: report it as null.
        let num = |v: f64| v.is_finite().then_some(v);
        let list = serde_json::json!([
            {"name": "env_steps_per_s_default", "value": num(default_rate), "unit": "steps/s",
             "note": "2 Hz control, 500 Hz servo, 10 Hz images (250 servo ticks, 5 images per step)"},
            {"name": "env_steps_per_s_headless_500hz", "value": num(headless_rate), "unit": "steps/s",
             "note": "one servo tick per step, no images"},
            {"name": "sonographer_episodes", "value": episodes, "unit": "episodes"},
            {"name": "sonographer_success_rate", "value": num(success_rate), "unit": "fraction"},
            {"name": "sonographer_mean_steps_to_accept", "value": num(mean_steps), "unit": "steps"},
            {"name": "sonographer_mean_final_distance_mm", "value": num(mean_dist), "unit": "mm"},
            {"name": "sonographer_steps_per_s_10hz", "value": num(son_rate), "unit": "steps/s"},
        ]);
        println!("{list}");
    } else {
        println!(
            "{{\"steps_per_s_default\": {default_rate:.2}, \"steps_per_s_headless_500hz\": {headless_rate:.1}, \
             \"sonographer_episodes\": {episodes}, \"sonographer_success_rate\": {success_rate:.3}, \
             \"sonographer_mean_steps_to_accept\": {mean_steps:.1}, \"sonographer_mean_final_distance_mm\": {mean_dist:.2}, \
             \"sonographer_steps_per_s_10hz\": {son_rate:.1}}}"
        );
    }
    Ok(())
}
