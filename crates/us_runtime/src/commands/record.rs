//! `us-runtime record --demos N --out DIR`: records sonographer
//! demonstrations into one MCAP file, with a progress bar.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use us_core::config::Config;
use us_record::{record_demos_with_progress, DemoSummary};

/// Arguments of `us-runtime record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Number of demonstrations (episodes) to record.
    #[arg(long, default_value_t = 1)]
    pub demos: u32,
    /// Output directory (the file is named after seed and count) or a `.mcap` path.
    #[arg(long, default_value = "logs")]
    pub out: PathBuf,
    /// Recording seed: start poses and sonographer imperfections (phantoms come from `[phantom] seed`).
    #[arg(long)]
    pub seed: Option<u64>,
}

/// Where the recording goes: `out` itself if it names a `.mcap` file, else a file inside it.
pub fn output_path(out: &Path, seed: u64, demos: u32) -> PathBuf {
    if out.extension().is_some_and(|e| e == "mcap") {
        out.to_path_buf()
    } else {
        out.join(format!("demos-seed{seed}-n{demos}.mcap"))
    }
}

/// Records the demonstrations and prints a JSON summary line on stdout.
pub fn run(args: &RecordArgs, config: Option<&Path>) -> anyhow::Result<()> {
    let cfg = match config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    let seed = args.seed.unwrap_or(cfg.sim.seed);
    let path = output_path(&args.out, seed, args.demos);
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create output directory {}", dir.display()))?;
    }
    let bar = ProgressBar::new(u64::from(args.demos));
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} demos, {msg} ({elapsed_precise}, eta {eta})",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    bar.set_prefix("recording");
    let started = Instant::now();
    let (mut samples, mut reached) = (0u64, 0u32);
    let stats =
        record_demos_with_progress(&cfg, &path, args.demos, seed, &mut |d: &DemoSummary| {
            samples += d.samples;
            reached += u32::from(d.reached);
            bar.set_message(format!("{samples} samples, {reached} reached"));
            bar.inc(1);
        })
        .with_context(|| format!("recording into {}", path.display()))?;
    bar.finish();
    let wall_s = started.elapsed().as_secs_f64();
    let sim_s = stats.samples as f64 / cfg.sim.sample_rate_hz;
    let summary = serde_json::json!({
        "path": stats.path.display().to_string(),
        "episodes": stats.episodes,
        "samples": stats.samples,
        "reached": stats.reached,
        "wall_s": wall_s,
        "real_time_factor": sim_s / wall_s.max(1e-9),
    });
    println!("{summary}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_path_names_a_file_inside_a_directory_or_keeps_an_mcap_path() {
        assert_eq!(
            output_path(Path::new("logs"), 3, 100),
            PathBuf::from("logs/demos-seed3-n100.mcap")
        );
        assert_eq!(
            output_path(Path::new("x/run.mcap"), 3, 100),
            PathBuf::from("x/run.mcap")
        );
    }
}
