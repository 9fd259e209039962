//! MCAP write throughput (zstd) and `read_episodes` speed on a synthetic
//! recording of 224x224 images; prints one JSON object.
//!
//! `cargo run --release -p us_log --example bench_log -- [EPISODES] [SAMPLES]`
//! writes and reads a synthetic speckle recording;
//! `cargo run --release -p us_log --example bench_log -- read FILE.mcap`
//! times `read_episodes` on an existing recording.

use std::time::Instant;

use us_log::synthetic::{self, SyntheticSpec};
use us_log::{Compression, EpisodeStart, LogWriter};

/// CPU seconds used so far by this process, all threads (utime + stime of
/// /proc/self/stat, in clock ticks of 1/100 s): on a shared machine, work per
/// CPU second is steadier than wall time.
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    // Fields 14 and 15 of stat(5), counted from the state field (3) after the name.
    (ticks(11) + ticks(12)) / 100.0
}

/// Times `read_episodes` on an existing file (best of three).
fn read_only(path: &str) -> Result<(), Box<dyn std::error::Error>> {
    let mut best = f64::INFINITY;
    let mut samples = 0;
    let cpu0 = cpu_s();
    for _ in 0..3 {
        let t = Instant::now();
        let eps = us_log::read_episodes(path)?;
        best = best.min(t.elapsed().as_secs_f64());
        samples = eps.iter().map(|e| e.n).sum::<usize>();
    }
    let cpu = (cpu_s() - cpu0) / 3.0;
    let mb = std::fs::metadata(path)?.len() as f64 / 1e6;
    println!(
        "{}",
        serde_json::json!({
            "file": path,
            "file_mb": mb,
            "samples": samples,
            "read_s": best,
            "read_samples_per_s": samples as f64 / best,
            "read_samples_per_cpu_s": samples as f64 / cpu,
            "read_file_mb_per_s": mb / best,
            "threads": rayon::current_num_threads(),
        })
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let argv: Vec<String> = std::env::args().collect();
    if argv.get(1).map(String::as_str) == Some("read") {
        let path = argv.get(2).ok_or("usage: bench_log read FILE.mcap")?;
        return read_only(path);
    }
    let mut args = std::env::args().skip(1);
    let episodes: u32 = args.next().map_or(Ok(10), |s| s.parse())?;
    let samples: u32 = args.next().map_or(Ok(200), |s| s.parse())?;
    let spec = SyntheticSpec {
        episodes,
        samples,
        image_size: 224,
        with_quality: true,
        speckle: true,
    };
    let dir = std::env::temp_dir().join(format!("us_log_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("bench.mcap");
    // The samples are built before the clock starts: only the writer is timed.
    let options = synthetic::options(Compression::Zstd, 4 * 1024 * 1024);
    let built: Vec<Vec<synthetic::OwnedSample>> = (0..episodes)
        .map(|e| {
            (0..samples)
                .map(|i| synthetic::sample(&spec, e, i))
                .collect()
        })
        .collect();
    let tf = synthetic::transforms(0);
    let t0 = Instant::now();
    let wcpu0 = cpu_s();
    let mut w = LogWriter::create(&path, &options)?;
    for (e, ep) in built.iter().enumerate() {
        w.begin_episode(EpisodeStart {
            index: e as u32,
            time_ns: synthetic::episode_start_ns(&spec, e as u32),
            phantom_seed: e as u64,
            start_position: ep[0].position,
            start_orientation: ep[0].orientation,
        })?;
        for s in ep {
            synthetic::write_sample(&mut w, s, &tf)?;
        }
        w.end_episode(ep.last().unwrap().time_ns, "reached")?;
    }
    let stats = w.finish()?;
    let write_only_s = t0.elapsed().as_secs_f64();
    let write_cpu_s = cpu_s() - wcpu0;
    drop(built);
    let n = stats.samples as f64;
    let file_bytes = std::fs::metadata(&path)?.len() as f64;
    let image_bytes = n * 224.0 * 224.0;

    // Best of three: the machine may be shared, the fastest run is the least disturbed.
    let mut read_s = f64::INFINITY;
    let mut read_samples = 0;
    let cpu0 = cpu_s();
    for _ in 0..3 {
        let t1 = Instant::now();
        let eps = us_log::read_episodes(&path)?;
        read_s = read_s.min(t1.elapsed().as_secs_f64());
        read_samples = eps.iter().map(|e| e.n).sum::<usize>();
    }
    let read_cpu_s = (cpu_s() - cpu0) / 3.0;
    assert_eq!(read_samples as u64, stats.samples);

    let t2 = Instant::now();
    let report = us_log::inspect(&path)?;
    let inspect_s = t2.elapsed().as_secs_f64();
    std::fs::remove_dir_all(&dir)?;
    println!(
        "{}",
        serde_json::json!({
            "samples": stats.samples,
            "messages": stats.messages,
            "file_mb": file_bytes / 1e6,
            "compression_ratio": report.compression_ratio,
            "write_s": write_only_s,
            "write_file_mb_per_s": file_bytes / 1e6 / write_only_s,
            "write_image_mb_per_s": image_bytes / 1e6 / write_only_s,
            "write_samples_per_s": n / write_only_s,
            "write_cpu_s": write_cpu_s,
            "read_s": read_s,
            "read_samples_per_s": read_samples as f64 / read_s,
            "read_file_mb_per_s": file_bytes / 1e6 / read_s,
            "read_cpu_s": read_cpu_s,
            "read_samples_per_cpu_s": read_samples as f64 / read_cpu_s,
            "inspect_s": inspect_s,
            "threads": rayon::current_num_threads(),
        })
    );
    Ok(())
}
