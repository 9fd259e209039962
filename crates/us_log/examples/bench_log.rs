//! MCAP write throughput (zstd) and `read_episodes` speed on a synthetic
//! recording of 224x224 images; prints one JSON object.
//!
//! `cargo run --release -p us_log --example bench_log -- [EPISODES] [SAMPLES]`

use std::time::Instant;

use us_log::synthetic::{self, SyntheticSpec};
use us_log::{Compression, EpisodeStart, LogWriter};

fn main() -> Result<(), Box<dyn std::error::Error>> {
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
    drop(built);
    let n = stats.samples as f64;
    let file_bytes = std::fs::metadata(&path)?.len() as f64;
    let image_bytes = n * 224.0 * 224.0;

    let t1 = Instant::now();
    let eps = us_log::read_episodes(&path)?;
    let read_s = t1.elapsed().as_secs_f64();
    let read_samples: usize = eps.iter().map(|e| e.n).sum();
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
            "read_s": read_s,
            "read_samples_per_s": read_samples as f64 / read_s,
            "read_file_mb_per_s": file_bytes / 1e6 / read_s,
            "inspect_s": inspect_s,
            "threads": rayon::current_num_threads(),
        })
    );
    Ok(())
}
