//! Kinematics benchmark: FK, Jacobian and IK of the shipped UR5e + probe.
//!
//! `cargo run --release -p us_core --example bench_kinematics -- [--json]`.
//! The warm-start IK case is what the 500 Hz controller does: the seed is the
//! previous joint vector and the target moved by one servo period of motion.
//! With `--json` the last stdout line is the figure list bench/collect.py merges.

use std::hint::black_box;
use std::time::Instant;

use us_core::robot::{IkOptions, Robot};

/// SplitMix64, so the benchmark needs no dev-dependency at example build time.
fn next(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

fn random_q(robot: &Robot, s: &mut u64) -> Vec<f64> {
    robot
        .joint_limits()
        .iter()
        .map(|l| l.lower + next(s) * (l.upper - l.lower))
        .collect()
}

fn main() {
    let json = std::env::args().any(|a| a == "--json");
    let robot = Robot::ur5e_probe();
    let mut s = 42u64;
    let qs: Vec<Vec<f64>> = (0..2000).map(|_| random_q(&robot, &mut s)).collect();

    let t0 = Instant::now();
    let reps = 100;
    for _ in 0..reps {
        for q in &qs {
            black_box(robot.fk(black_box(q), "probe").unwrap());
        }
    }
    let fk_ns = t0.elapsed().as_secs_f64() * 1e9 / (reps * qs.len()) as f64;

    let t0 = Instant::now();
    for _ in 0..reps {
        for q in &qs {
            black_box(robot.jacobian(black_box(q), "probe").unwrap());
        }
    }
    let jac_ns = t0.elapsed().as_secs_f64() * 1e9 / (reps * qs.len()) as f64;

    // Warm start: one servo period (2 ms) at 180 deg/s moves a joint <= 6.3e-3 rad.
    let mut warm_total = 0.0;
    let mut warm_max: f64 = 0.0;
    let mut warm_alone = 0usize;
    let no_restarts = IkOptions {
        max_restarts: 0,
        ..IkOptions::default()
    };
    for q in &qs {
        let moved: Vec<f64> = q
            .iter()
            .map(|v| v + 6.3e-3 * (2.0 * next(&mut s) - 1.0))
            .collect();
        let target = robot.fk(&moved, "probe").unwrap();
        let t = Instant::now();
        let sol = robot.ik(&target, "probe", q);
        let dt = t.elapsed().as_secs_f64();
        black_box(sol.ok());
        warm_total += dt;
        warm_max = warm_max.max(dt);
        warm_alone += usize::from(robot.ik_with(&target, "probe", q, &no_restarts).is_ok());
    }
    let warm_alone_rate = warm_alone as f64 / qs.len() as f64;
    let warm_us = warm_total * 1e6 / qs.len() as f64;

    let mut far_total = 0.0;
    let mut far_ok = 0usize;
    let n_far = 500;
    for q in qs.iter().take(n_far) {
        let target = robot.fk(q, "probe").unwrap();
        let seed = random_q(&robot, &mut s);
        let t = Instant::now();
        far_ok += usize::from(robot.ik(&target, "probe", &seed).is_ok());
        far_total += t.elapsed().as_secs_f64();
    }
    let far_us = far_total * 1e6 / n_far as f64;
    let far_rate = far_ok as f64 / n_far as f64;

    println!("fk(probe):              {fk_ns:8.1} ns");
    println!("jacobian(probe):        {jac_ns:8.1} ns");
    println!(
        "ik warm start:          {warm_us:8.2} us mean, {:.2} us max",
        warm_max * 1e6
    );
    println!(
        "ik warm start solved without restarts: {:.2} %",
        100.0 * warm_alone_rate
    );
    println!(
        "ik far seed + restarts: {far_us:8.2} us mean, {:.1} % solved",
        100.0 * far_rate
    );
    if json {
        let figs = serde_json_like(&[
            ("fk_probe", fk_ns, "ns"),
            ("jacobian_probe", jac_ns, "ns"),
            ("ik_warm_start_mean", warm_us, "us"),
            ("ik_warm_start_max", warm_max * 1e6, "us"),
            (
                "ik_warm_start_no_restart_success",
                100.0 * warm_alone_rate,
                "%",
            ),
            ("ik_far_seed_mean", far_us, "us"),
            ("ik_far_seed_success", 100.0 * far_rate, "%"),
        ]);
        println!("{figs}");
    }
}

/// The figure list as JSON without a serde_json dependency in us_core.
fn serde_json_like(figs: &[(&str, f64, &str)]) -> String {
    let items: Vec<String> = figs
        .iter()
        .map(|(n, v, u)| format!("{{\"name\": \"{n}\", \"value\": {v}, \"unit\": \"{u}\"}}"))
        .collect();
    format!("[{}]", items.join(", "))
}
