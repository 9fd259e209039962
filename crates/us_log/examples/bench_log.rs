//! MCAP write throughput (zstd) and `read_episodes` speed on a synthetic recording.
//!
//! `cargo run --release -p us_log --example bench_log -- [--json] [--episodes N] [--samples N]`
//!
//! Writes a synthetic speckle recording of `--episodes` x `--samples` 224x224
//! samples (default 20 x 200) and times the writer alone (the samples are
//! built before the clock starts), then `read_episodes` on it. The recording
//! real-time factor and `read_episodes` on a real (simulated) recording are
//! `us_record`'s `bench_record` example: this crate never runs the simulator.
//!
//! Without `--json` it prints one JSON object with every measurement; with
//! `--json` the last stdout line is the figure list bench/collect.py merges.
//! `--out DIR` keeps the recording in DIR (`synthetic.mcap`). `bench_log read
//! FILE.mcap` (or `--read FILE.mcap`) only times `read_episodes` on an
//! existing recording. Reads are best of five; the figures per CPU second (all
//! threads) are steadier on a shared machine.

use std::path::Path;
use std::time::Instant;

use serde_json::json;

#[path = "common/timing.rs"]
mod timing;
use timing::{cpu_s, figure, time_read, ReadTiming};
use us_log::synthetic::{self, SyntheticSpec};
use us_log::{Compression, EpisodeStart, LogWriter};
/// Synthetic write + read: (measurements, write file MB/s, write image MB/s, read).
fn synthetic_bench(
    dir: &Path,
    episodes: u32,
    samples: u32,
) -> Result<(serde_json::Value, f64, f64, ReadTiming), Box<dyn std::error::Error>> {
    let spec = SyntheticSpec {
        episodes,
        samples,
        image_size: 224,
        with_quality: true,
        speckle: true,
    };
    let path = dir.join("synthetic.mcap");
    // The samples are built before the clock starts: only the writer is timed.
    let options = synthetic::options(Compression::Zstd, 4 * 1024 * 1024);
    let built: Vec<Vec<synthetic::SyntheticSample>> = (0..episodes)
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
            start_position: ep[0].sample.position,
            start_orientation: ep[0].sample.orientation,
        })?;
        for s in ep {
            synthetic::write_sample(&mut w, s, &tf)?;
        }
        w.end_episode(ep.last().unwrap().sample.time_ns, "reached")?;
    }
    let stats = w.finish()?;
    let write_s = t0.elapsed().as_secs_f64();
    let write_cpu_s = cpu_s() - wcpu0;
    drop(built);
    let n = stats.samples as f64;
    let file_mb = std::fs::metadata(&path)?.len() as f64 / 1e6;
    let image_mb = n * 224.0 * 224.0 / 1e6;
    let read = time_read(&path)?;
    assert_eq!(read.samples as u64, stats.samples);
    let t2 = Instant::now();
    let report = us_log::inspect(&path)?;
    let inspect_s = t2.elapsed().as_secs_f64();
    let (write_mb_s, write_image_mb_s) = (file_mb / write_s, image_mb / write_s);
    let mut v = json!({
        "samples": stats.samples,
        "messages": stats.messages,
        "file_mb": file_mb,
        "compression_ratio": report.compression_ratio,
        "write_s": write_s,
        "write_file_mb_per_s": write_mb_s,
        "write_image_mb_per_s": write_image_mb_s,
        "write_samples_per_s": n / write_s,
        "write_cpu_s": write_cpu_s,
        "inspect_s": inspect_s,
    });
    if let (Some(o), serde_json::Value::Object(r)) = (v.as_object_mut(), read.json()) {
        o.extend(r);
    }
    Ok((v, write_mb_s, write_image_mb_s, read))
}

struct Args {
    json: bool,
    episodes: u32,
    samples: u32,
    read: Option<String>,
    out: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        json: false,
        episodes: 20,
        samples: 200,
        read: None,
        out: None,
    };
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let mut it = argv.iter();
    let mut positional = Vec::new();
    let num = |flag: &str, v: Option<&String>| -> Result<u32, String> {
        let v = v.ok_or(format!("{flag} needs a value"))?;
        v.parse()
            .map_err(|_| format!("{flag} {v:?}: expected a whole number"))
    };
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--json" => a.json = true,
            "--episodes" => a.episodes = num("--episodes", it.next())?,
            "--samples" => a.samples = num("--samples", it.next())?,
            "--out" => a.out = Some(it.next().ok_or("--out needs DIR")?.clone()),
            "--read" | "read" => {
                a.read = Some(it.next().ok_or("read needs FILE.mcap")?.clone());
            }
            "-h" | "--help" => {
                return Err(
                    "usage: bench_log [--json] [--episodes N] [--samples N] [--out DIR] \
                     | bench_log read FILE.mcap"
                        .into(),
                )
            }
            s if s.starts_with('-') => return Err(format!("unknown option {s:?} (see --help)")),
            s => positional.push(s.to_string()),
        }
    }
    // The older positional form: `bench_log [EPISODES] [SAMPLES]`.
    let mut pos = positional.iter();
    if let Some(e) = pos.next() {
        a.episodes = num("EPISODES", Some(e))?;
    }
    if let Some(s) = pos.next() {
        a.samples = num("SAMPLES", Some(s))?;
    }
    if a.episodes == 0 || a.samples == 0 {
        return Err("--episodes and --samples must be at least 1".into());
    }
    Ok(a)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("bench_log: {e}");
            std::process::exit(2);
        }
    };
    let threads = rayon::current_num_threads();
    if let Some(path) = &args.read {
        let r = time_read(Path::new(path))?;
        let mut v = r.json();
        v["file"] = json!(path);
        v["threads"] = json!(threads);
        if args.json {
            eprintln!("{v}");
            let figs = [
                figure(
                    "log_read_samples_per_s",
                    r.samples_per_s(),
                    "samples/s",
                    path,
                ),
                figure(
                    "log_read_samples_per_cpu_s",
                    r.samples_per_cpu_s(),
                    "samples/cpu-s",
                    path,
                ),
            ];
            println!("{}", serde_json::Value::from(figs.to_vec()));
        } else {
            println!("{v}");
        }
        return Ok(());
    }
    let dir = match &args.out {
        Some(d) => std::path::PathBuf::from(d),
        None => std::env::temp_dir().join(format!("us_log_bench_{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir)?;
    let result = synthetic_bench(&dir, args.episodes, args.samples);
    if args.out.is_none() {
        std::fs::remove_dir_all(&dir)?;
    }
    let (syn, write_mb_s, write_image_mb_s, syn_read) = result?;
    let all = json!({"synthetic": syn, "threads": threads});
    if !args.json {
        println!("{all}");
        return Ok(());
    }
    eprintln!("{all}");
    let syn_note = format!(
        "synthetic speckle recording, {} x {} samples of 224x224, zstd, {threads} threads",
        args.episodes, args.samples
    );
    let figs = vec![
        figure("log_write_mb_per_s", write_mb_s, "MB/s", &syn_note),
        figure(
            "log_write_image_mb_per_s",
            write_image_mb_s,
            "MB/s",
            &syn_note,
        ),
        figure(
            "log_read_samples_per_s_synthetic",
            syn_read.samples_per_s(),
            "samples/s",
            &syn_note,
        ),
        figure(
            "log_read_samples_per_cpu_s_synthetic",
            syn_read.samples_per_cpu_s(),
            "samples/cpu-s",
            &syn_note,
        ),
    ];
    println!("{}", serde_json::Value::from(figs));
    Ok(())
}
