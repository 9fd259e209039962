//! `us-testkit log-selftest`: writes a synthetic recording whose
//! every value is known in closed form (`us_log::synthetic`), for the crash
//! test (`--hang`: stop before finishing and wait to be killed) and for the
//! Python test that reads it with the official `mcap` package.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;

use crate::log::{self, synthetic};

/// Arguments of `log-selftest`.
#[derive(Debug, Args)]
pub struct LogSelftestArgs {
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    /// Episodes.
    #[arg(long, default_value_t = 2)]
    pub episodes: u32,
    /// Samples per episode.
    #[arg(long, default_value_t = 10)]
    pub samples: u32,
    /// Target chunk size, bytes.
    #[arg(long, default_value_t = 4 * 1024 * 1024)]
    pub chunk_size: u64,
    /// Chunk compression: zstd, lz4 or none.
    #[arg(long, default_value = "zstd")]
    pub compression: String,
    /// Leave out `/us/quality`.
    #[arg(long)]
    pub no_quality: bool,
    /// After writing, leave the last episode open and the file unfinished,
    /// print `ready` and sleep until killed.
    #[arg(long)]
    pub hang: bool,
    /// Sleep this long after every sample (with `--hang`: print `started`
    /// first, so a test can kill the writer while it is writing).
    #[arg(long, default_value_t = 0)]
    pub sample_delay_ms: u64,
}

/// The synthetic episodes with a pause after every sample.
fn write_slowly(
    w: &mut log::LogWriter,
    spec: &synthetic::SyntheticSpec,
    args: &LogSelftestArgs,
) -> anyhow::Result<()> {
    let pause = std::time::Duration::from_millis(args.sample_delay_ms);
    for e in 0..spec.episodes {
        let first = synthetic::sample(spec, e, 0);
        w.begin_episode(log::EpisodeStart {
            index: e,
            time_ns: synthetic::episode_start_ns(spec, e),
            phantom_seed: 100 + u64::from(e),
            start_position: first.sample.position,
            start_orientation: first.sample.orientation,
        })?;
        for i in 0..spec.samples {
            synthetic::write_sample(w, &synthetic::sample(spec, e, i), &synthetic::transforms(i))?;
            std::thread::sleep(pause);
        }
        if !args.hang || e + 1 < spec.episodes {
            let end = synthetic::episode_start_ns(spec, e)
                + (u64::from(spec.samples) + 1) * synthetic::SAMPLE_PERIOD_NS;
            w.end_episode(end, if e % 2 == 0 { "reached" } else { "timeout" })?;
        }
    }
    Ok(())
}

/// Writes the recording (and with `--hang`, waits to be killed).
pub fn run(args: &LogSelftestArgs) -> anyhow::Result<()> {
    let spec = synthetic::SyntheticSpec {
        episodes: args.episodes,
        samples: args.samples,
        image_size: us_core::IMAGE_SIZE as u32,
        with_quality: !args.no_quality,
        speckle: false,
    };
    let options = log::LogOptions {
        quality: spec.with_quality,
        ..synthetic::options(log::Compression::parse(&args.compression)?, args.chunk_size)
    };
    let mut w = log::LogWriter::create(&args.out, &options)?;
    if args.sample_delay_ms > 0 {
        println!("started");
        std::io::stdout().flush()?;
        write_slowly(&mut w, &spec, args)?;
    } else {
        synthetic::write_episodes(&mut w, &spec, !args.hang)?;
    }
    if args.hang {
        let stats = w.stats();
        println!(
            "ready {} samples {} messages",
            stats.samples, stats.messages
        );
        std::io::stdout().flush()?;
        // Keep the writer (and its unwritten last chunk) alive until SIGKILL.
        loop {
            std::thread::sleep(std::time::Duration::from_secs(3600));
        }
    }
    let stats = w.finish()?;
    println!(
        "{}",
        serde_json::json!({"samples": stats.samples, "messages": stats.messages, "episodes": stats.episodes})
    );
    Ok(())
}
