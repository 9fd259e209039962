//! Rendering throughput: images/s on one core (`Renderer::render`) and on all
//! cores (`Renderer::render_batch`, rayon), at 224x224.
//!
//! `cargo run --release -p us_sim --example bench_render -- [--json] [--seconds S]`

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use us_core::config::ProbeConfig;
use us_sim::ground_truth::standard_plane;
use us_sim::phantom::{Breathing, Phantom};
use us_sim::ultrasound::{RenderJob, Renderer, IMAGE_PIXELS, N_LINES, N_SAMPLES};

/// CPU seconds this thread has used (Linux `/proc/thread-self/stat`, 10 ms
/// ticks), so the single-core rate is per core even on a busy machine.
fn thread_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut json = false;
    let mut seconds = 2.0f64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--json" => json = true,
            "--seconds" => seconds = args.next().ok_or("--seconds needs a value")?.parse()?,
            "--bench" => {}
            other => return Err(format!("unknown argument {other:?}").into()),
        }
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
    // Warm-up (builds the lattice, touches the tables).
    for p in poses.iter().take(8) {
        renderer.render(&phantom, p, 0.0, &coupling, &mut out)?;
    }
    let cpu0 = thread_cpu_s();
    let start = Instant::now();
    let mut n = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        let p = &poses[n % poses.len()];
        renderer.render(&phantom, p, n as f64 * 0.1, &coupling, &mut out)?;
        n += 1;
    }
    let single = n as f64 / start.elapsed().as_secs_f64();
    let per_cpu_s = match (cpu0, thread_cpu_s()) {
        (Some(a), Some(b)) if b > a => Some(n as f64 / (b - a)),
        _ => None,
    };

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
    let start = Instant::now();
    let mut m = 0usize;
    while start.elapsed().as_secs_f64() < seconds {
        renderer.render_batch(&jobs, &mut outs)?;
        m += batch;
    }
    let all = m as f64 / start.elapsed().as_secs_f64();
    if json {
        println!(
            "{}",
            serde_json::json!({
                "benchmark": "us_sim.render",
                "image": [224, 224],
                "polar_grid": [N_LINES, N_SAMPLES],
                "single_core_images_per_s": single,
                "single_core_ms_per_image": 1000.0 / single,
                "images_per_cpu_second": per_cpu_s,
                "load_average": std::fs::read_to_string("/proc/loadavg").ok().map(|l| l.trim().to_string()),
                "threads": threads,
                "all_cores_images_per_s": all,
                "speedup": all / single,
            })
        );
    } else {
        println!(
            "single core: {single:.0} images/s ({:.3} ms/image)",
            1000.0 / single
        );
        println!("{threads} threads (render_batch): {all:.0} images/s");
    }
    Ok(())
}
