//! Rendering throughput at 224x224: images per CPU-second and per wall-second
//! on one thread (`Renderer::render`), and images/s of `Renderer::render_batch`
//! on all rayon threads.
//!
//! `cargo run --release -p us_sim --example bench_render -- [--json] [--seconds S] [--reps R] [--images N] [--stages]`
//!
//! The machine this runs on is often shared, so the single-thread figure that
//! matters is CPU time per image (from `/proc/thread-self/schedstat`, in ns;
//! wall time counts other processes' time slices too). Each of `--reps`
//! repetitions runs for `--seconds`; medians are reported. `--images N`
//! renders exactly N images once on one thread and skips the batch (for
//! instruction counts under `valgrind --tool=callgrind`). `--stages` prints
//! the CPU time of the phantom's tissue classification (which the renderer
//! calls for every sample) next to that of a whole render. With `--json` the
//! last stdout line is a JSON list of `{"name", "value", "unit"}`.

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use us_core::config::ProbeConfig;
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Breathing, Phantom};
use us_sim::ultrasound::{RenderJob, Renderer, IMAGE_PIXELS, N_LINES, N_SAMPLES};

/// CPU seconds this thread has used: `/proc/thread-self/schedstat` (ns run
/// time), else `/proc/thread-self/stat` (10 ms ticks); None off Linux.
fn thread_cpu_s() -> Option<f64> {
    if let Ok(s) = std::fs::read_to_string("/proc/thread-self/schedstat") {
        if let Some(ns) = s
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<f64>().ok())
        {
            return Some(ns * 1e-9);
        }
    }
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// `Phantom::sample_line` compiled as the renderer runs it (with AVX2 where
/// the CPU has it; the renderer dispatches the same way).
fn classify_line(
    phantom: &Phantom,
    apex: &nalgebra::Point3<f64>,
    dir: &Vector3<f64>,
    ranges: &[f64],
    out: &mut [us_sim::phantom::TissueSample],
) {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn avx2(
            phantom: &Phantom,
            apex: &nalgebra::Point3<f64>,
            dir: &Vector3<f64>,
            ranges: &[f64],
            out: &mut [us_sim::phantom::TissueSample],
        ) {
            phantom.sample_line(apex, dir, ranges, 0.0, out);
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { avx2(phantom, apex, dir, ranges, out) };
            return;
        }
    }
    phantom.sample_line(apex, dir, ranges, 0.0, out);
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut json = false;
    let mut seconds = 2.0f64;
    let mut reps = 3usize;
    let mut images: Option<usize> = None;
    let mut stages = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = true,
            "--seconds" => seconds = args.next().ok_or("--seconds needs a value")?.parse()?,
            "--reps" => reps = args.next().ok_or("--reps needs a value")?.parse()?,
            "--images" => images = Some(args.next().ok_or("--images needs a value")?.parse()?),
            "--bench" => {}
            "--stages" => stages = true,
            other => {
                return Err(format!(
                "unknown argument {other:?}: expected --json, --seconds S, --reps R, --images N or --stages"
            )
                .into())
            }
        }
    }
    if !(seconds.is_finite() && seconds > 0.0) || reps == 0 {
        return Err("--seconds must be > 0 and --reps >= 1".into());
    }
    let phantom = Phantom::from_seed(0, Breathing::new(0.01, 4.0)?);
    let cfg = ProbeConfig::default();
    let mut renderer = Renderer::new(&cfg);
    let std = standard_plane(&phantom, 0.0);
    // A scan-like sweep of poses so caches see realistic variety.
    let poses: Vec<Isometry3<f64>> = (0..64)
        .map(|i| {
            let d = std.rotation
                * Vector3::new((i as f64 - 32.0) * 0.0005, (i % 7) as f64 * 0.001, 0.0);
            Isometry3::from_parts(Translation3::from(std.translation.vector + d), std.rotation)
        })
        .collect();
    let coupling = [1.0f32; 8];
    let mut out = vec![0u8; IMAGE_PIXELS];
    if stages {
        // Cost of the phantom's tissue classification alone (every sample of
        // every line, as the renderer asks for it), against a whole render.
        let g = renderer.geometry().clone();
        let ranges: Vec<f64> = (0..g.n_samples).map(|k| g.sample_range(k)).collect();
        let mut line = vec![phantom.sample(&nalgebra::Point3::origin(), 0.0); g.n_samples];
        let n = 300;
        let cpu0 = thread_cpu_s().unwrap_or(0.0);
        let mut acc = 0usize;
        for i in 0..n {
            let pose = &poses[i % poses.len()];
            let apex = pose * nalgebra::Point3::new(0.0, 0.0, -g.radius_m);
            for l in 0..g.n_lines {
                let (s, c) = g.line_angle(l).sin_cos();
                let dir = pose.rotation * Vector3::new(s, 0.0, c);
                classify_line(&phantom, &apex, &dir, &ranges, &mut line);
                acc += line[g.n_samples / 2].tissue as usize;
            }
        }
        let cpu1 = thread_cpu_s().unwrap_or(0.0);
        let classify_ms = (cpu1 - cpu0) * 1e3 / n as f64;
        let cpu0 = thread_cpu_s().unwrap_or(0.0);
        for i in 0..n {
            let p = &poses[i % poses.len()];
            renderer.render(&phantom, p, i as f64 * 0.1, &coupling, &mut out)?;
        }
        let cpu1 = thread_cpu_s().unwrap_or(0.0);
        let render_ms = (cpu1 - cpu0) * 1e3 / n as f64;
        println!(
            "render {render_ms:.3} ms CPU per image, of which tissue classification \
             (Phantom::sample_line, every sample) {classify_ms:.3} ms ({:.0} %; checksum {acc})",
            100.0 * classify_ms / render_ms
        );
        return Ok(());
    }
    if let Some(n) = images {
        for i in 0..n {
            let p = &poses[i % poses.len()];
            renderer.render(&phantom, p, i as f64 * 0.1, &coupling, &mut out)?;
        }
        println!("rendered {n} images");
        return Ok(());
    }
    // Warm-up (builds the lattice, touches the tables).
    for p in poses.iter().take(8) {
        renderer.render(&phantom, p, 0.0, &coupling, &mut out)?;
    }
    let (mut per_cpu, mut per_wall) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        let cpu0 = thread_cpu_s();
        let start = Instant::now();
        let mut n = 0usize;
        while start.elapsed().as_secs_f64() < seconds {
            let p = &poses[n % poses.len()];
            renderer.render(&phantom, p, n as f64 * 0.1, &coupling, &mut out)?;
            n += 1;
        }
        per_wall.push(n as f64 / start.elapsed().as_secs_f64());
        if let (Some(a), Some(b)) = (cpu0, thread_cpu_s()) {
            if b > a {
                per_cpu.push(n as f64 / (b - a));
            }
        }
    }
    let wall = median(&mut per_wall);
    let cpu = (!per_cpu.is_empty()).then(|| median(&mut per_cpu));

    let threads = rayon::current_num_threads();
    let batch = 256usize;
    let jobs: Vec<RenderJob<'_>> = (0..batch)
        .map(|i| RenderJob {
            phantom: &phantom,
            probe_in_world: poses[i % poses.len()],
            t_s: i as f64 * 0.1,
            coupling: &coupling,
        })
        .collect();
    let mut outs = vec![0u8; batch * IMAGE_PIXELS];
    renderer.render_batch(&jobs, &mut outs)?;
    let mut per_batch = Vec::new();
    for _ in 0..reps {
        let start = Instant::now();
        let mut m = 0usize;
        while start.elapsed().as_secs_f64() < seconds {
            renderer.render_batch(&jobs, &mut outs)?;
            m += batch;
        }
        per_batch.push(m as f64 / start.elapsed().as_secs_f64());
    }
    let all = median(&mut per_batch);
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|l| l.trim().to_string());
    if json {
        let mut list = vec![
            serde_json::json!({"name": "render_single_thread_images_per_cpu_s", "value": cpu, "unit": "images/s"}),
            serde_json::json!({"name": "render_single_thread_cpu_ms_per_image", "value": cpu.map(|c| 1000.0 / c), "unit": "ms"}),
            serde_json::json!({"name": "render_single_thread_images_per_wall_s", "value": wall, "unit": "images/s"}),
            serde_json::json!({"name": "render_batch_images_per_wall_s", "value": all, "unit": "images/s"}),
            serde_json::json!({"name": "render_batch_threads", "value": threads, "unit": "threads"}),
        ];
        list.push(serde_json::json!({"name": "image_size", "value": 224, "unit": "px"}));
        list.push(serde_json::json!({"name": "polar_grid", "value": [N_LINES, N_SAMPLES], "unit": "lines x samples"}));
        list.push(serde_json::json!({"name": "load_average", "value": load, "unit": "1/5/15 min"}));
        println!("{}", serde_json::Value::Array(list));
    } else {
        match cpu {
            Some(c) => println!(
                "one thread: {c:.0} images per CPU-second ({:.3} ms CPU/image), {wall:.0} images/s wall",
                1000.0 / c
            ),
            None => println!("one thread: {wall:.0} images/s wall"),
        }
        println!("{threads} threads (render_batch): {all:.0} images/s wall");
        if let Some(l) = load {
            println!("load average: {l}");
        }
    }
    Ok(())
}
