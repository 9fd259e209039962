//! The recording real-time factor and `read_episodes` speed on a real recording.
//!
//! `cargo run --release -p us_record --example bench_record -- [--json] [--demos N] [--out DIR]`
//!
//! Records `--demos` simulated sonographer demonstrations (default 20,
//! `us_record::record_demos`, what `us-runtime record` runs): the real-time
//! factor is sim seconds recorded per wall second; then times `read_episodes`
//! on that recording (best of five; the figures per CPU second, all threads,
//! are steadier on a shared machine). The writer and reader on a synthetic
//! recording are `us_log`'s `bench_log` example.
//!
//! Without `--json` it prints one JSON object with every measurement; with
//! `--json` the last stdout line is the figure list bench/collect.py merges.
//! `--out DIR` keeps the recording in DIR (`demos.mcap`).

use std::path::Path;
use std::time::Instant;

use serde_json::json;

#[path = "../../us_log/examples/common/timing.rs"]
mod timing;
use timing::{figure, time_read, ReadTiming};
/// Records `demos` demonstrations: (measurements, real-time factor, read of the file).
fn record_bench(
    dir: &Path,
    demos: u32,
) -> Result<(serde_json::Value, f64, ReadTiming), Box<dyn std::error::Error>> {
    let cfg = us_core::config::Config::default();
    let path = dir.join("demos.mcap");
    let t = Instant::now();
    let stats = us_record::record_demos(&cfg, &path, demos, cfg.sim.seed)?;
    let wall_s = t.elapsed().as_secs_f64();
    let sim_s = stats.samples as f64 / cfg.sim.sample_rate_hz;
    let rtf = sim_s / wall_s;
    let read = time_read(&path)?;
    let mut v = json!({
        "demos": demos,
        "record_samples": stats.samples,
        "record_sim_s": sim_s,
        "record_wall_s": wall_s,
        "record_real_time_factor": rtf,
    });
    if let (Some(o), serde_json::Value::Object(r)) = (v.as_object_mut(), read.json()) {
        o.extend(r);
    }
    Ok((v, rtf, read))
}

struct Args {
    json: bool,
    demos: u32,
    out: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        json: false,
        demos: 20,
        out: None,
    };
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let mut it = argv.iter();
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--json" => a.json = true,
            "--demos" => {
                let v = it.next().ok_or("--demos needs a value")?;
                a.demos = v
                    .parse()
                    .map_err(|_| format!("--demos {v:?}: expected a whole number"))?;
            }
            "--out" => a.out = Some(it.next().ok_or("--out needs DIR")?.clone()),
            "-h" | "--help" => {
                return Err("usage: bench_record [--json] [--demos N] [--out DIR]".into())
            }
            s => return Err(format!("unknown argument {s:?} (see --help)")),
        }
    }
    if a.demos == 0 {
        return Err("--demos must be at least 1".into());
    }
    Ok(a)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("bench_record: {e}");
            std::process::exit(2);
        }
    };
    let threads = rayon::current_num_threads();
    let dir = match &args.out {
        Some(d) => std::path::PathBuf::from(d),
        None => std::env::temp_dir().join(format!("us_record_bench_{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir)?;
    let result = record_bench(&dir, args.demos);
    if args.out.is_none() {
        std::fs::remove_dir_all(&dir)?;
    }
    let (rec, rtf, read) = result?;
    let all = json!({"record": rec, "threads": threads});
    if !args.json {
        println!("{all}");
        return Ok(());
    }
    eprintln!("{all}");
    let note = format!(
        "us_record::record_demos, {} demos, default config, {} samples, {threads} threads",
        args.demos, read.samples
    );
    let figs = vec![
        figure("record_real_time_factor", rtf, "sim s / wall s", &note),
        figure(
            "log_read_samples_per_s",
            read.samples_per_s(),
            "samples/s",
            &format!("read_episodes on the recording of {note} (issue target >= 20000)"),
        ),
        figure(
            "log_read_samples_per_cpu_s",
            read.samples_per_cpu_s(),
            "samples/cpu-s",
            &note,
        ),
    ];
    println!("{}", serde_json::Value::from(figs));
    Ok(())
}
