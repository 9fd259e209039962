//! Timing helpers the benchmark examples share (`us_log`'s `bench_log` and `us_record`'s
//! `bench_record`, which include this file by path): CPU time, the `read_episodes` timing
//! and the figure entries of bench/collect.py.

use std::path::Path;
use std::time::Instant;

use serde_json::json;

/// CPU seconds used so far by this process, all threads (utime + stime of
/// /proc/self/stat, in clock ticks of 1/100 s): on a shared machine, work per
/// CPU second is steadier than wall time.
pub fn cpu_s() -> f64 {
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

/// `read_episodes` timings of one file.
pub struct ReadTiming {
    /// Samples in the file.
    pub samples: usize,
    /// Best wall time of one read, s.
    pub best_s: f64,
    /// Mean CPU time of one read (all threads), s.
    pub cpu_s: f64,
    /// File size, MB.
    pub file_mb: f64,
}

impl ReadTiming {
    /// Samples read per wall second.
    pub fn samples_per_s(&self) -> f64 {
        self.samples as f64 / self.best_s
    }

    /// Samples read per CPU second.
    pub fn samples_per_cpu_s(&self) -> f64 {
        self.samples as f64 / self.cpu_s
    }

    /// The measurements as JSON.
    pub fn json(&self) -> serde_json::Value {
        json!({
            "samples": self.samples,
            "file_mb": self.file_mb,
            "read_s": self.best_s,
            "read_samples_per_s": self.samples_per_s(),
            "read_samples_per_cpu_s": self.samples_per_cpu_s(),
            "read_file_mb_per_s": self.file_mb / self.best_s,
        })
    }
}

/// Times `read_episodes` on `path`: best of `REPS` wall times, mean CPU time.
pub fn time_read(path: &Path) -> Result<ReadTiming, Box<dyn std::error::Error>> {
    const REPS: usize = 5;
    let mut best_s = f64::INFINITY;
    let mut samples = 0;
    let cpu0 = cpu_s();
    for _ in 0..REPS {
        let t = Instant::now();
        let eps = us_log::read_episodes(path)?;
        best_s = best_s.min(t.elapsed().as_secs_f64());
        samples = eps.iter().map(|e| e.n).sum::<usize>();
    }
    Ok(ReadTiming {
        samples,
        best_s,
        cpu_s: (cpu_s() - cpu0) / REPS as f64,
        file_mb: std::fs::metadata(path)?.len() as f64 / 1e6,
    })
}

/// One entry of the figure list bench/collect.py merges.
pub fn figure(name: &str, value: f64, unit: &str, note: &str) -> serde_json::Value {
    json!({"name": name, "value": value, "unit": unit, "note": note})
}
