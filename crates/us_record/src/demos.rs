//! Recording sonographer demonstrations into an MCAP log: what
//! `us-runtime record` and `us_py.record_demos` both run, so they write the
//! same files.
//!
//! Per demonstration `k`: a fresh env on phantom `(phantom.seed + k) mod
//! 1000` (training patients; seeds >= 1000 are kept for evaluation), a start
//! pose and a sonographer drawn from `(seed, k)`. The hand acts at every
//! sample (the env's control rate is set to the sample rate, as hand-guided
//! demonstrations are), so each step yields exactly one sample. Sample `i`
//! logs the state at `t_i` and, as its action, the motion actually executed
//! to the next sample, `(P[i+1] - P[i], O[i+1] - O[i])` (the reference
//! method's action; the force loop's depth changes are in it). The last state
//! has no next one and is not logged. An episode ends once the sonographer
//! has held still at the target for `sonographer.hold_s` (outcome `reached`) or at
//! `sim.max_episode_s` (outcome `timeout`).
//!
//! Sim time is monotonic over the file: episode `k` starts one sample period
//! after episode `k - 1` ended, and its samples are at that offset plus the
//! env's time since reset (the MCAP log time adds the recording's wall-clock
//! start, `logging.start_time_ns` or the clock at creation). Demonstrations are
//! simulated in parallel (rayon, one batch per core at a time, so memory stays
//! bounded) and written in order.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use us_core::config::Config;
use us_core::Sample;
use us_log::{log_options, EpisodeStart, LogOptions, LogWriter};
use us_sim::env::{Env, EnvError, StartPose};
use us_sim::sonographer::Sonographer;

use crate::{demo_seeds, write_sample, RecordError};

/// What a recording wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordStats {
    /// The file.
    pub path: PathBuf,
    /// Demonstrations (episodes).
    pub episodes: u32,
    /// Samples over all episodes.
    pub samples: u64,
    /// Episodes that ended with the sonographer holding at the target.
    pub reached: u32,
}

/// One simulated demonstration, in memory.
#[derive(Clone, Debug)]
struct Demo {
    phantom_seed: u64,
    /// Every sample from the reset to the end, each with its image: all but the last are
    /// logged (the last has no next sample, so no executed action).
    samples: Vec<(Sample, Vec<u8>)>,
    outcome: &'static str,
}

impl Demo {
    /// Samples the log gets.
    fn logged(&self) -> u64 {
        self.samples.len() as u64 - 1
    }
}

/// Runs demonstration `k` to its end.
fn simulate(cfg: &Config, seed: u64, k: u32) -> Result<Demo, EnvError> {
    let (phantom_seed, start_seed, hand_seed) = demo_seeds(cfg, seed, k);
    let mut env = Env::new(cfg)?;
    let sample_hz = cfg.sim.sample_rate_hz;
    env.set_control_rate_hz(sample_hz)?;
    let obs = env.reset(phantom_seed, StartPose::Sampled { seed: start_seed })?;
    let mut hand = Sonographer::at_sample_rate(&cfg.sonographer, sample_hz, hand_seed);
    let hold_samples = (cfg.sonographer.hold_s * sample_hz).round() as u32;
    let mut samples = vec![(env.sample(), obs.image)];
    let mut held = 0u32;
    let outcome = loop {
        let visible = Some(env.errors().kidney_visible_fraction);
        let action =
            hand.action_for_view(&env.probe_in_base(), &env.standard_plane_in_base(), visible);
        let r = env.step(&action)?;
        let sample = *r
            .samples
            .last()
            .expect("control rate = sample rate gives one sample per step");
        samples.push((sample, env.image().to_vec()));
        held = if hand.is_holding() { held + 1 } else { 0 };
        if held >= hold_samples {
            break "reached";
        }
        if r.done {
            break "timeout";
        }
    };
    Ok(Demo {
        phantom_seed,
        samples,
        outcome,
    })
}

/// Writes one demonstration at log-time offset `offset_ns`; returns the
/// offset of the next one.
fn write_demo(
    w: &mut LogWriter,
    robot: &us_core::robot::Robot,
    index: u32,
    demo: &Demo,
    offset_ns: u64,
    period_ns: u64,
) -> Result<u64, RecordError> {
    let (first, _) = &demo.samples[0];
    w.begin_episode(EpisodeStart {
        index,
        time_ns: offset_ns,
        phantom_seed: demo.phantom_seed,
        start_position: first.position,
        start_orientation: first.orientation,
    })?;
    for pair in demo.samples.windows(2) {
        let ((sample, image), (next, _)) = (&pair[0], &pair[1]);
        write_sample(
            w,
            robot,
            offset_ns + sample.time_ns,
            sample,
            image,
            next,
            None,
        )?;
    }
    let (last, _) = demo
        .samples
        .last()
        .expect("a demonstration starts with a sample");
    let end = offset_ns + last.time_ns;
    w.end_episode(end, demo.outcome)?;
    Ok(end + period_ns)
}

/// What one finished demonstration contributed, reported as it is written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DemoSummary {
    /// Index of the demonstration in the file.
    pub index: u32,
    /// Samples it logged.
    pub samples: u64,
    /// Whether the sonographer reached and held the standard plane.
    pub reached: bool,
}

/// Records `num_demos` sonographer demonstrations under `cfg` into the MCAP
/// file `path` (see the module docs for seeds, actions and episode ends).
pub fn record_demos(
    cfg: &Config,
    path: &Path,
    num_demos: u32,
    seed: u64,
) -> Result<RecordStats, RecordError> {
    record_demos_with_progress(cfg, path, num_demos, seed, &mut |_| {})
}

/// [`record_demos`], calling `progress` after each demonstration is written.
pub fn record_demos_with_progress(
    cfg: &Config,
    path: &Path,
    num_demos: u32,
    seed: u64,
    progress: &mut dyn FnMut(&DemoSummary),
) -> Result<RecordStats, RecordError> {
    if num_demos == 0 {
        return Err(RecordError::InvalidInput(
            "num_demos must be at least 1, got 0".into(),
        ));
    }
    cfg.validate().map_err(|e| RecordError::Env {
        demo: 0,
        source: e.into(),
    })?;
    let robot = us_core::robot::Robot::ur5e_probe();
    let options = LogOptions {
        // The sonographer's demonstrations carry no q(s), whatever policy the config names:
        // a declared channel without messages is an empty topic in every viewer.
        quality: false,
        ..log_options(cfg, robot.joint_names().to_vec())?
    };
    let mut w = LogWriter::create(path, &options)?;
    let period_ns = (1e9 / cfg.sim.sample_rate_hz).round() as u64;
    let batch = rayon::current_num_threads().max(1) as u32;
    let mut offset_ns = 0;
    let mut stats = RecordStats {
        path: path.to_path_buf(),
        episodes: 0,
        samples: 0,
        reached: 0,
    };
    let mut k0 = 0;
    while k0 < num_demos {
        let k1 = (k0 + batch).min(num_demos);
        let demos: Vec<Demo> = (k0..k1)
            .into_par_iter()
            .map(|k| simulate(cfg, seed, k).map_err(|source| RecordError::Env { demo: k, source }))
            .collect::<Result<_, _>>()?;
        for (k, demo) in (k0..k1).zip(&demos) {
            offset_ns = write_demo(&mut w, &robot, k, demo, offset_ns, period_ns)?;
            stats.episodes += 1;
            stats.samples += demo.logged();
            stats.reached += u32::from(demo.outcome == "reached");
            progress(&DemoSummary {
                index: k,
                samples: demo.logged(),
                reached: demo.outcome == "reached",
            });
        }
        k0 = k1;
    }
    w.finish()?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use us_log::schemas::{LABEL, QUALITY};

    fn short() -> Config {
        Config::parse("[sim]\nmax_episode_s = 1.0\n", "test").unwrap()
    }

    #[test]
    fn recording_reads_back_with_executed_motions_as_actions() {
        let path = std::env::temp_dir().join(format!("us_record_rec_{}.mcap", std::process::id()));
        let stats = record_demos(&short(), &path, 2, 7).unwrap();
        let eps = us_log::read_episodes(&path).unwrap();
        // The sonographer has no state-quality network: no `/us/quality` is declared.
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        assert!(summary.channels.len() >= 8);
        assert!(summary.channels.values().all(|c| c.topic != QUALITY.topic));
        std::fs::remove_file(&path).ok();
        assert_eq!(eps.len(), 2);
        assert_eq!(stats.episodes, 2);
        assert_eq!(stats.samples, eps.iter().map(|e| e.n as u64).sum::<u64>());
        for (k, e) in eps.iter().enumerate() {
            // 1 s at 10 Hz: 10 steps, the last state has no action and is not logged.
            assert_eq!(e.n, 10, "episode {k}");
            assert_eq!(e.phantom_seed, k as u64);
            assert_eq!(e.outcome.as_deref(), Some("timeout"));
            for i in 0..e.n - 1 {
                for a in 0..3 {
                    let moved = e.position[(i + 1) * 3 + a] - e.position[i * 3 + a];
                    assert_eq!(e.action[i * 7 + a], moved, "sample {i} axis {a}");
                }
                let o =
                    |j: usize| -> [f64; 4] { std::array::from_fn(|a| e.orientation[j * 4 + a]) };
                let turned = us_core::quat::delta(o(i), o(i + 1));
                for (a, t) in turned.iter().enumerate() {
                    assert_eq!(e.action[i * 7 + 3 + a], *t, "sample {i} dO[{a}]");
                }
                assert_eq!(e.time_ns[i + 1] - e.time_ns[i], 100_000_000);
            }
            assert!(e.images.iter().any(|&p| p > 0), "images are rendered");
        }
        assert!(
            eps[1].time_ns[0] > eps[0].time_ns[9],
            "log time is monotonic"
        );
    }

    #[test]
    fn demonstrations_declare_no_quality_even_under_a_quality_network() {
        let mut cfg = short();
        cfg.policy.kind = "onnx".into();
        cfg.policy.policy_onnx = "policy.onnx".into();
        cfg.policy.quality_onnx = "quality.onnx".into();
        assert!(log_options(&cfg, vec![]).unwrap().quality, "onnx with q");
        // A demonstration recording under that config still has no q(s) to write.
        let path = std::env::temp_dir().join(format!("us_record_recq_{}.mcap", std::process::id()));
        record_demos(&cfg, &path, 1, 3).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).ok();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let topics: Vec<&str> = summary
            .channels
            .values()
            .map(|c| c.topic.as_str())
            .collect();
        assert!(topics.contains(&LABEL.topic), "{topics:?}");
        assert!(
            !topics.contains(&QUALITY.topic),
            "a demonstration recording declares /us/quality: {topics:?}"
        );
    }

    #[test]
    fn zero_demos_is_an_error() {
        let dir = std::env::temp_dir().join(format!("us_record_rec0_{}.mcap", std::process::id()));
        let err = record_demos(&Config::default(), &dir, 0, 0).unwrap_err();
        assert!(err.to_string().contains("num_demos"), "{err}");
    }
}
