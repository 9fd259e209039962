//! Throughput of `ContactModel::step` at the servo rate, printed as JSON.
//!
//! `cargo run --release -p us_sim --example bench_contact [-- --json]` (or
//! without `--release` for the dev profile). Prints a detail line, then (last
//! line) the figure list that `bench/collect.py` merges; `--json` is accepted
//! for that script and changes nothing. The skin is a flank-like cylinder patch
//! meshed as finely as a phantom patch (200 x 200 vertices, ~80k triangles);
//! the probe is the default 16 x 5 convex face. Three regimes: lifted off
//! (early-out), pressed and sliding (the common case in an episode), and a
//! scan with tilt and varying depth.

use std::hint::black_box;
use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use us_core::config::{ContactConfig, ProbeConfig};
use us_sim::contact::{ContactModel, ProbeFace, SkinSurface};

const DT: f64 = 0.002;
const RADIUS: f64 = 0.15;

fn probe_at(x: f64, y: f64, depth: f64, tilt: f64) -> Isometry3<f64> {
    // On the cylinder z = sqrt(R^2 - y^2): outward normal (0, y, z) / R.
    let z = (RADIUS * RADIUS - y * y).sqrt();
    let normal = Vector3::new(0.0, y, z) / RADIUS;
    // normal = R_x(-phi) z, phi = atan2(y, z); the probe looks along -normal.
    let phi = y.atan2(z);
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -phi)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), tilt);
    Isometry3::from_parts(
        Translation3::from(Vector3::new(x, y, z) - normal * depth),
        down * tilt,
    )
}

/// CPU seconds this process has used (user + system, from /proc/self/stat):
/// on a shared machine wall time also counts other processes' turns.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every mainstream Linux configuration.
    Some(ticks / 100.0)
}

/// Steps along `pose`; returns (steps/s wall, ns/step wall, ns/step CPU).
fn run(
    model: &mut ContactModel,
    n: usize,
    pose: impl Fn(usize) -> Isometry3<f64>,
) -> (f64, f64, f64) {
    let poses: Vec<_> = (0..n).map(pose).collect();
    let cpu0 = cpu_seconds();
    let start = Instant::now();
    let mut acc = 0.0;
    for p in &poses {
        acc += model.step(black_box(p), DT).normal_force_n;
    }
    let secs = start.elapsed().as_secs_f64();
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    black_box(acc);
    (n as f64 / secs, secs / n as f64 * 1e9, cpu / n as f64 * 1e9)
}

fn main() {
    let skin = SkinSurface::from_height_fn((-0.15, 0.15), (-0.12, 0.12), 200, 200, |_, y| {
        (RADIUS * RADIUS - y * y).sqrt()
    })
    .expect("cylinder patch");
    let triangles = skin.indices().len();
    let face = ProbeFace::from_probe_config(&ProbeConfig::default()).expect("default face");
    let points = face.points().len();
    let build = Instant::now();
    let mut model = ContactModel::new(
        skin,
        face,
        Isometry3::translation(0.0, 0.0, 0.12),
        &ContactConfig::default(),
        0,
    )
    .expect("contact model");
    let build_ms = build.elapsed().as_secs_f64() * 1e3;

    let n = 300_000;
    // Warm-up.
    run(&mut model, 10_000, |k| {
        probe_at(0.0, 0.0, 0.01, 0.0 * k as f64)
    });
    let (lift_sps, lift_ns, lift_cpu) = run(&mut model, n, |k| {
        probe_at(0.0, 0.0, -0.05 - 1e-7 * k as f64, 0.0)
    });
    model.reset();
    let (slide_sps, slide_ns, slide_cpu) = run(&mut model, n, |k| {
        probe_at(-0.05 + 0.01 * DT * k as f64 % 0.1, 0.02, 0.012, 0.0)
    });
    model.reset();
    let (scan_sps, scan_ns, scan_cpu) = run(&mut model, n, |k| {
        let t = k as f64 * DT;
        probe_at(
            0.04 * (0.5 * t).sin(),
            0.03 * (0.3 * t).sin(),
            0.012 + 0.004 * (2.0 * t).sin(),
            0.15 * (0.7 * t).sin(),
        )
    });
    // Baseline: the same sliding press with every query answered cold by
    // parry's BVH (reset before each step drops the cached triangles).
    let n_cold = 20_000;
    let slide = |k: usize| probe_at(-0.05 + (0.01 * DT * k as f64) % 0.1, 0.02, 0.012, 0.0);
    let poses: Vec<_> = (0..n_cold).map(slide).collect();
    let cpu0 = cpu_seconds();
    let start = Instant::now();
    let mut acc = 0.0;
    for p in &poses {
        model.reset();
        acc += model.step(black_box(p), DT).normal_force_n;
    }
    black_box(acc);
    let cold_ns = start.elapsed().as_secs_f64() / n_cold as f64 * 1e9;
    let cold_cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / n_cold as f64 * 1e9,
        _ => f64::NAN,
    };

    let profile = if cfg!(debug_assertions) {
        "dev"
    } else {
        "release"
    };
    // Detail line, then the figure list bench/collect.py reads (last line).
    println!(
        "{{\"bench\": \"contact_step\", \"profile\": \"{profile}\", \"skin_triangles\": {triangles}, \"face_points\": {points}, \"build_ms\": {build_ms:.2}, \"steps\": {n}, \
\"lifted_off\": {{\"steps_per_s\": {lift_sps:.0}, \"ns_per_step\": {lift_ns:.0}, \"cpu_ns_per_step\": {lift_cpu:.0}}}, \
\"pressed_sliding\": {{\"steps_per_s\": {slide_sps:.0}, \"ns_per_step\": {slide_ns:.0}, \"cpu_ns_per_step\": {slide_cpu:.0}}}, \
\"scan\": {{\"steps_per_s\": {scan_sps:.0}, \"ns_per_step\": {scan_ns:.0}, \"cpu_ns_per_step\": {scan_cpu:.0}}}, \
\"cold_bvh_baseline\": {{\"ns_per_step\": {cold_ns:.0}, \"cpu_ns_per_step\": {cold_cpu:.0}}}}}"
    );
    let note = format!(
        "{profile} build; {points} face samples on a {triangles}-triangle skin; CPU time (wall time also counts other processes on a shared machine)"
    );
    println!(
        "[{{\"name\": \"contact_step_pressed_sliding\", \"value\": {slide_cpu:.0}, \"unit\": \"ns/step\", \
\"baseline\": {{\"name\": \"contact_step_cold_bvh_queries\", \"value\": {cold_cpu:.0}, \"unit\": \"ns/step\"}}, \
\"ratio\": {ratio:.2}, \"note\": \"{note}\"}}, \
{{\"name\": \"contact_step_scan\", \"value\": {scan_cpu:.0}, \"unit\": \"ns/step\", \"note\": \"{note}\"}}, \
{{\"name\": \"contact_step_lifted_off\", \"value\": {lift_cpu:.0}, \"unit\": \"ns/step\", \"note\": \"{note}\"}}, \
{{\"name\": \"contact_steps_per_s_pressed\", \"value\": {sps:.0}, \"unit\": \"steps/s\", \"note\": \"{note}\"}}]",
        ratio = cold_cpu / slide_cpu,
        sps = 1e9 / slide_cpu,
    );
}
