//! `us-runtime --config sim.toml`: runs the session the config describes,
//! its four nodes (logger, controller, policy, sim) as threads of this
//! process on a service prefix unique to the run, and prints a summary.
//!
//! The same nodes run as separate processes with `us-runtime node NAME
//! --config sim.toml --prefix P` (see [`super::node`]).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use us_core::config::Config;

use crate::ipc::{cleanup_stale_nodes, IpcConfig};
use crate::nodes::controller::{ControllerNode, ControllerReport};
use crate::nodes::logger::{LoggerNode, LoggerReport};
use crate::nodes::policy::{source_for, PolicyNode, PolicyReport, PolicySource};
use crate::nodes::sim::{SimNode, SimReport, PEERS};
use crate::nodes::StopFlag;

/// A service prefix no other run uses: `us/<pid>-<unix ns>`.
pub fn unique_prefix() -> String {
    let ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("us/run{}-{ns}", std::process::id())
}

/// The session's log file: `logging.dir/session-<prefix with '/' as '_'>.mcap`.
pub fn session_log_path(cfg: &Config, prefix: &str) -> PathBuf {
    Path::new(&cfg.logging.dir).join(format!("session-{}.mcap", prefix.replace('/', "_")))
}

/// What every node of a session reported.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SessionReport {
    /// Service prefix of the run.
    pub prefix: String,
    /// Dead nodes of earlier runs whose resources were removed at start.
    pub stale_nodes_removed: usize,
    /// The sim's episodes and timing.
    pub sim: SimReport,
    /// The action gate's counters.
    pub controller: ControllerReport,
    /// The policy's counts.
    pub policy: PolicyReport,
    /// The log.
    pub logger: LoggerReport,
    /// Wall time from start to every node joined, s.
    pub wall_s: f64,
}

/// Joins a node thread, turning a panic into an error naming the node.
fn join<T>(name: &str, h: thread::JoinHandle<anyhow::Result<T>>) -> anyhow::Result<T> {
    match h.join() {
        Ok(r) => r.with_context(|| format!("{name} node")),
        Err(_) => anyhow::bail!("{name} node panicked"),
    }
}

/// Which node failed first. One failure stops every node, and the others
/// then fail too ("stopped while waiting"): the first is the root cause.
#[derive(Clone, Default)]
struct FirstFailure(Arc<Mutex<Option<&'static str>>>);

impl FirstFailure {
    /// Records `name` if no node failed before it, then raises `stop`.
    fn fail(&self, name: &'static str, stop: &StopFlag) {
        let mut first = self.0.lock().unwrap_or_else(|p| p.into_inner());
        first.get_or_insert(name);
        stop.stop();
    }

    /// The node that failed first, if any did.
    fn first(&self) -> Option<&'static str> {
        *self.0.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The error of the node that failed first, naming the nodes that stopped after it.
fn root_cause(first: Option<&str>, errors: Vec<(&str, anyhow::Error)>) -> anyhow::Error {
    let i = first
        .and_then(|f| errors.iter().position(|(n, _)| *n == f))
        .unwrap_or(0);
    let mut errors = errors;
    let (name, root) = errors.remove(i);
    if errors.is_empty() {
        return root;
    }
    // The root cause first, whole; what followed from it after.
    let after: Vec<String> = errors.iter().map(|(_, e)| format!("{e:#}")).collect();
    anyhow::anyhow!(
        "{root:#}\n(the {name} node failed first; then: {})",
        after.join("; ")
    )
}

/// Runs the session of `cfg` with the nodes as threads on `ipc`, logging
/// into `log_path`; `source` drives the policy node.
pub fn run_session(
    cfg: &Config,
    ipc: &IpcConfig,
    log_path: &Path,
    source: Box<dyn PolicySource>,
) -> anyhow::Result<SessionReport> {
    cfg.validate()?;
    let started = Instant::now();
    let removed = cleanup_stale_nodes(ipc)?.removed().count();
    let stop = StopFlag::new();
    let failure = FirstFailure::default();
    // Each node opens its own iceoryx2 node inside its thread (ipc::Service ports stay on one thread).
    let spawn = |name: &'static str| thread::Builder::new().name(format!("us-{name}"));
    let logger = {
        let (cfg, ipc, path, stop, failure) = (
            cfg.clone(),
            ipc.clone(),
            log_path.to_path_buf(),
            stop.clone(),
            failure.clone(),
        );
        spawn("logger").spawn(move || {
            let r = LoggerNode::new(&cfg, &ipc, &path).and_then(|n| n.run(&stop));
            if r.is_err() {
                failure.fail("logger", &stop);
            }
            r
        })?
    };
    let controller = {
        let (cfg, ipc, stop, failure) = (cfg.clone(), ipc.clone(), stop.clone(), failure.clone());
        spawn("controller").spawn(move || {
            let r = ControllerNode::new(&cfg, &ipc).and_then(|n| n.run(&stop));
            if r.is_err() {
                failure.fail("controller", &stop);
            }
            r
        })?
    };
    let policy = {
        let (ipc, stop, failure) = (ipc.clone(), stop.clone(), failure.clone());
        spawn("policy").spawn(move || {
            let r = PolicyNode::new(&ipc, source).and_then(|n| n.run(&stop));
            if r.is_err() {
                failure.fail("policy", &stop);
            }
            r
        })?
    };
    let sim = {
        let (cfg, ipc, stop, failure) = (cfg.clone(), ipc.clone(), stop.clone(), failure.clone());
        spawn("sim").spawn(move || {
            let r = SimNode::new(&cfg, &ipc).and_then(|n| n.run(&stop, PEERS));
            if r.is_err() {
                failure.fail("sim", &stop);
            }
            r
        })?
    };
    // Join all before reporting, so no thread outlives a failed session.
    let results = (
        join("sim", sim),
        join("policy", policy),
        join("controller", controller),
        join("logger", logger),
    );
    match results {
        (Ok(sim), Ok(policy), Ok(controller), Ok(logger)) => Ok(SessionReport {
            prefix: ipc.prefix.clone(),
            stale_nodes_removed: removed,
            sim,
            policy,
            controller,
            logger,
            wall_s: started.elapsed().as_secs_f64(),
        }),
        (sim, policy, controller, logger) => {
            let errors = [
                ("sim", sim.err()),
                ("policy", policy.err()),
                ("controller", controller.err()),
                ("logger", logger.err()),
            ]
            .into_iter()
            .filter_map(|(n, e)| e.map(|e| (n, e)))
            .collect();
            Err(root_cause(failure.first(), errors))
        }
    }
}

/// The one-screen summary of a session.
pub fn summary(r: &SessionReport) -> String {
    let mut s = String::new();
    let sim_s: f64 = r.sim.episodes.iter().map(|e| e.sim_s).sum();
    s.push_str(&format!(
        "session {}: {} episode(s), {:.1} s sim in {:.1} s wall (real-time factor {:.2})\n",
        r.prefix,
        r.sim.episodes.len(),
        sim_s,
        r.sim.wall_s,
        r.sim.real_time_factor
    ));
    s.push_str(
        "  ep  phantom  outcome     steps  samples  dist mm  angle deg  peak N  limit ticks\n",
    );
    for e in &r.sim.episodes {
        s.push_str(&format!(
            "  {:>2}  {:>7}  {:<10}  {:>5}  {:>7}  {:>7.1}  {:>9.2}  {:>6.1}  {:>11}\n",
            e.index,
            e.phantom_seed,
            e.outcome,
            e.steps,
            e.samples,
            e.final_distance_m * 1e3,
            e.final_angle_rad.to_degrees(),
            e.peak_force_n,
            e.force_limit_ticks
        ));
    }
    let lat = &r.sim.loop_latency;
    s.push_str(&format!(
        "  loop latency (tick published -> command at the sim): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} periods\n",
        lat.p50_s * 1e3,
        lat.p99_s * 1e3,
        lat.max_s * 1e3,
        lat.count
    ));
    let c = &r.sim.commands;
    let g = &r.controller.gate;
    s.push_str(&format!(
        "  commands: {} fresh, {} held (late), {} held (rejected NaN/inf), {} retract; gate counted \
         {} deadline misses, {} non-finite\n",
        c[0], c[1], c[2], c[3], g.deadline_misses, g.rejected_non_finite
    ));
    s.push_str(&format!(
        "  policy: {} actions ({:.2} ms mean), {} skipped ticks, {} quality values\n",
        r.policy.actions,
        r.policy.mean_act_s * 1e3,
        r.policy.skipped_ticks,
        r.policy.qualities
    ));
    let l = &r.logger;
    s.push_str(&format!(
        "  messages: {} published over IPC, {} written to the log\n",
        r.sim.messages, l.messages
    ));
    // Each episode's last state has no next one, so no action: the sim publishes it, the log
    // (as the recorder's) leaves it out. Lost is what is left: published, neither logged nor final.
    s.push_str(&format!(
        "  samples: {} published, {} logged, {} final states not logged (no action follows them), \
         {} lost ({} incomplete, {} sequence gaps)\n",
        r.sim.episodes.iter().map(|e| e.samples).sum::<u64>(),
        l.samples,
        l.final_states,
        l.lost,
        l.incomplete,
        l.sequence_gaps
    ));
    s.push_str(&format!(
        "  log: {}\n  stale iceoryx2 nodes removed at start: {}\n",
        r.logger.path.display(),
        r.stale_nodes_removed
    ));
    s
}

/// Writes `report` as JSON to `path` (the per-scan summary the Python side reads).
pub fn write_summary(report: &SessionReport, path: &Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the summary's directory {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(report).context("serialising the session summary")?;
    std::fs::write(path, text + "\n")
        .with_context(|| format!("writing the session summary {}", path.display()))
}

/// Loads and validates the config, runs its session, prints the summary and writes the
/// summary JSON (`summary`, else `policy.summary_json` unless empty).
pub fn run(config: Option<&Path>, summary_json: Option<&Path>) -> anyhow::Result<()> {
    let path = config.context("no --config given: pass --config configs/sim.toml")?;
    let cfg = Config::from_file(path)?;
    let source = source_for(&cfg)?;
    let ipc = IpcConfig::new(unique_prefix());
    let log_path = session_log_path(&cfg, &ipc.prefix);
    let report = run_session(&cfg, &ipc, &log_path, source)?;
    print!("{}", summary(&report));
    let json = summary_json.map(Path::to_path_buf).or_else(|| {
        (!cfg.policy.summary_json.is_empty()).then(|| cfg.policy.summary_json.clone().into())
    });
    if let Some(json) = json {
        write_summary(&report, &json)?;
        println!("  summary: {}", json.display());
    }
    Ok(())
}
