//! The force-limit soak: random configs the validator accepts, adversarial actions, the
//! true normal force checked on every servo tick (`us_sim::soak`).
//!
//! `cargo run --release -p us_sim --example soak_force_limit -- [--json] [--ticks N] [--seed S]`
//!
//! Runs configs until `--ticks` servo ticks (default 1,000,000) have been simulated, 40
//! adversarial actions each, on 2 threads. Prints the figures; with `--json` the last line
//! is the list `bench/collect.py` merges. Exits 1 if any tick went over its config's limit.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use us_sim::soak::{attack, random_config, AttackReport};

/// Adversarial actions per config.
const ACTIONS_PER_CONFIG: u64 = 40;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut ticks = 1_000_000u64;
    let mut seed = 0u64;
    let mut json = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--ticks" => ticks = args.next().ok_or("--ticks needs a value")?.parse()?,
            "--seed" => seed = args.next().ok_or("--seed needs a value")?.parse()?,
            "--json" => json = true,
            "--bench" => {}
            other => {
                return Err(format!(
                    "unknown argument {other:?}: expected --json, --ticks N or --seed S"
                )
                .into())
            }
        }
    }
    let t0 = std::time::Instant::now();
    let (mut total, mut accepted, mut rejected) = (AttackReport::default(), 0u64, 0u64);
    total.max_over_limit_n = f64::NEG_INFINITY;
    let mut batch = 0u64;
    while total.servo_ticks < ticks {
        // One batch of configs per round, attacked in parallel; each config has its own seed.
        let results: Vec<Option<AttackReport>> = (0..16u64)
            .into_par_iter()
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(
                    seed ^ (batch * 16 + i).wrapping_mul(0x9e37_79b9_7f4a_7c15),
                );
                let cfg = random_config(&mut rng);
                cfg.validate().ok()?;
                let phantom = rng.random_range(0..1000);
                Some(
                    attack(&cfg, phantom, ACTIONS_PER_CONFIG, &mut rng)
                        .expect("an accepted config runs"),
                )
            })
            .collect();
        batch += 1;
        for r in results {
            let Some(r) = r else {
                rejected += 1;
                continue;
            };
            accepted += 1;
            total.servo_ticks += r.servo_ticks;
            total.actions += r.actions;
            total.max_force_n = total.max_force_n.max(r.max_force_n);
            total.max_over_limit_n = total.max_over_limit_n.max(r.max_over_limit_n);
            total.periods_over_limit += r.periods_over_limit;
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let over = total.max_over_limit_n.max(0.0);
    let figures = serde_json::json!([
        {"name": "force_soak_servo_ticks", "value": total.servo_ticks, "unit": "ticks",
         "note": format!("{accepted} accepted random configs ({rejected} refused by the validator), {} adversarial actions, {secs:.0} s", total.actions)},
        {"name": "force_soak_max_over_limit_n", "value": over, "unit": "N",
         "note": format!("largest true normal force minus its config's force_limit_n over every tick (closest approach {:.3} N)", total.max_over_limit_n)},
        {"name": "force_soak_periods_over_limit", "value": total.periods_over_limit, "unit": "control periods"},
    ]);
    if json {
        println!("{figures}");
    } else {
        println!("{}", serde_json::to_string_pretty(&figures)?);
    }
    if total.periods_over_limit > 0 {
        eprintln!(
            "soak: the true force went over the limit in {} control periods",
            total.periods_over_limit
        );
        std::process::exit(1);
    }
    Ok(())
}
