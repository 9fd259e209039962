//! Sessions end to end with the real iceoryx2: the four nodes as threads of
//! one process, as separate `us-runtime node` processes, and the controller
//! gate against a policy that outputs NaN or misses its deadline. Every test
//! uses its own iceoryx2 domain and service prefix and a short config
//! (control rate = sample rate = 10 Hz, a few seconds of sim time).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use us_core::config::Config;
use us_core::{quat, Action, Observation};
use us_log::EpisodeData;
use us_runtime::commands::session::{run_session, SessionReport};
use us_runtime::ipc::IpcConfig;
use us_runtime::nodes::controller::ControllerNode;
use us_runtime::nodes::logger::{free_log_path, LoggerNode};
use us_runtime::nodes::policy::{PolicyNode, PolicySource, SonographerSource};
use us_runtime::nodes::sim::SimNode;
use us_runtime::nodes::{StopFlag, TickMsg};

/// A fresh domain, prefix and log directory per test; removes the domain's
/// shared-memory files and the logs on drop.
struct TestSession {
    ipc: IpcConfig,
    dir: PathBuf,
}

impl TestSession {
    fn new(test: &str) -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let ipc = IpcConfig::new(format!("us/test/{test}_{pid}_{n}"))
            .with_domain(format!("uss{pid}x{n}_"));
        let dir = std::env::temp_dir().join(format!("us_session_{test}_{pid}_{n}"));
        std::fs::create_dir_all(&dir).unwrap();
        Self { ipc, dir }
    }

    fn log(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
}

impl Drop for TestSession {
    fn drop(&mut self) {
        let domain = self.ipc.domain.as_deref().unwrap();
        if let Ok(dir) = std::fs::read_dir("/dev/shm") {
            for e in dir.flatten() {
                if e.file_name().to_string_lossy().starts_with(domain) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

const SHORT: &str = "[sim]\nmax_episode_s = 2.0\ncontrol_rate_hz = 10.0\n";

fn config(text: &str) -> Config {
    Config::parse(text, "test").unwrap()
}

fn episodes_of(path: &Path) -> Vec<EpisodeData> {
    us_log::read_episodes(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The sanity every session log must pass: samples, rendered images, finite wrenches,
/// and as its actions the motions actually executed (the recorder's mapping).
fn check_log(e: &EpisodeData) {
    assert!(e.n > 0, "episode {} has no samples", e.index);
    assert_eq!(e.images.len(), e.n * 224 * 224);
    for i in 0..e.n {
        let img = &e.images[i * 224 * 224..(i + 1) * 224 * 224];
        assert!(img.iter().any(|&p| p > 0), "image {i} is black");
    }
    assert!(e.wrench.iter().all(|v| v.is_finite()), "wrench not finite");
    for i in 0..e.n - 1 {
        for a in 0..3 {
            let moved = e.position[(i + 1) * 3 + a] - e.position[i * 3 + a];
            assert!(
                (e.action[i * 7 + a] - moved).abs() < 1e-12,
                "sample {i} axis {a}"
            );
        }
    }
}

/// Largest motion of the probe across its beam axis over the episode, m,
/// and largest rotation from the first orientation, rad.
fn lateral_motion(e: &EpisodeData) -> (f64, f64) {
    let o0 = quat::from_wxyz([
        e.orientation[0],
        e.orientation[1],
        e.orientation[2],
        e.orientation[3],
    ])
    .unwrap();
    let axis = o0 * nalgebra::Vector3::z();
    let p0 = nalgebra::Vector3::new(e.position[0], e.position[1], e.position[2]);
    let (mut lat, mut rot): (f64, f64) = (0.0, 0.0);
    for i in 0..e.n {
        let p = nalgebra::Vector3::new(
            e.position[i * 3],
            e.position[i * 3 + 1],
            e.position[i * 3 + 2],
        );
        let d = p - p0;
        lat = lat.max((d - axis * d.dot(&axis)).norm());
        let o = quat::from_wxyz([
            e.orientation[i * 4],
            e.orientation[i * 4 + 1],
            e.orientation[i * 4 + 2],
            e.orientation[i * 4 + 3],
        ])
        .unwrap();
        rot = rot.max(o0.angle_to(&o));
    }
    (lat, rot)
}

fn sonographer(cfg: &Config) -> Box<dyn PolicySource> {
    Box::new(SonographerSource::new(cfg))
}

#[test]
fn single_process_sonographer_session_logs_a_readable_episode() {
    let t = TestSession::new("single");
    let cfg = config(
        "[sim]\nmax_episode_s = 8.0\ncontrol_rate_hz = 10.0\n[policy]\nconverge_steps = 3\n",
    );
    let log = t.log("single.mcap");
    let r = run_session(&cfg, &t.ipc, &log, sonographer(&cfg)).unwrap();
    assert_eq!(r.sim.episodes.len(), 1);
    let ep = &r.sim.episodes[0];
    let read = us_log::episodes::read_episodes_with_report(&log).unwrap();
    assert!(read.report.is_complete(), "the session log is finished");
    assert!(
        read.report.metadata_value("us.config", "toml").is_some(),
        "config embedded"
    );
    let eps = read.episodes;
    assert_eq!(eps.len(), 1);
    let e = &eps[0];
    check_log(e);
    // The last state has no next one and is not logged, as in the recorder.
    assert_eq!(e.n as u64, ep.samples - 1);
    assert_eq!(r.logger.samples, e.n as u64);
    assert_eq!((r.logger.incomplete, r.logger.sequence_gaps), (0, 0));
    // The counts agree (issue #14: 31 published, 30 logged, "0 lost" without saying why):
    // published = logged + one final state per episode + lost.
    assert_eq!(r.logger.published, ep.samples);
    assert_eq!(r.logger.final_states, 1);
    assert_eq!(r.logger.lost, 0);
    let summary = us_runtime::commands::session::summary(&r);
    let line = format!(
        "samples: {} published, {} logged, 1 final states not logged",
        ep.samples, e.n
    );
    assert!(summary.contains(&line), "{summary}");
    assert_eq!(e.outcome.as_deref(), Some(ep.outcome.as_str()));
    let holds = r.sim.commands[1] + r.sim.commands[2] + r.sim.commands[3];
    if holds == 0 {
        // Phantom 0, seed 0: the sonographer reaches the plane and holds within 8 s.
        assert_eq!(ep.outcome, "converged", "{ep:?}");
    }
    if ep.outcome == "converged" {
        assert!(
            e.label[e.n - 2..].iter().all(|&l| l),
            "converged on acceptable labels"
        );
        assert!(ep.sim_s < cfg.sim.max_episode_s);
    } else {
        assert!((ep.sim_s - cfg.sim.max_episode_s).abs() < 1e-9);
    }
    assert!(ep.peak_force_n <= cfg.controller.force_limit_n);
    assert!(r.sim.real_time_factor > 0.0);
    // Every period's loop latency is in the log, and inspect gives the report's percentiles.
    let inspected = us_log::inspect(&log).unwrap();
    let logged = inspected
        .loop_latency
        .expect("a live session logs its loop latency");
    let reported = r.sim.loop_latency;
    assert_eq!(logged.count as u64, ep.steps);
    assert_eq!(logged.count, reported.count);
    for (a, b) in [
        (logged.p50_s, reported.p50_s),
        (logged.p99_s, reported.p99_s),
        (logged.max_s, reported.max_s),
    ] {
        assert!(
            (a - b).abs() <= 1e-12 * b.max(1e-3),
            "{logged:?} vs {reported:?}"
        );
    }
    assert!(inspected.to_text().contains("loop latency"));
    eprintln!("{}", us_runtime::commands::session::summary(&r));
}

/// A child `us-runtime node NAME`; killed on drop if still running.
struct Node {
    child: Child,
    name: &'static str,
}

impl Node {
    fn spawn(t: &TestSession, config: &Path, name: &'static str, extra: &[&str]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_us-runtime"));
        cmd.args(["node", name, "--prefix", &t.ipc.prefix])
            .args(["--domain", t.ipc.domain.as_deref().unwrap()])
            .arg("--config")
            .arg(config)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        Self {
            child: cmd.spawn().expect("spawn us-runtime node"),
            name,
        }
    }

    /// Waits for exit (at most `timeout`) and returns the node's JSON report.
    fn report(mut self, timeout: Duration) -> serde_json::Value {
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(status.success(), "node {} failed: {status}", self.name);
                break;
            }
            assert!(
                start.elapsed() < timeout,
                "node {} did not finish",
                self.name
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut out = String::new();
        use std::io::Read;
        self.child
            .stdout
            .take()
            .unwrap()
            .read_to_string(&mut out)
            .unwrap();
        let v: serde_json::Value = serde_json::from_str(out.trim()).expect("one JSON line");
        assert_eq!(v["node"], self.name);
        v["report"].clone()
    }
}

impl Drop for Node {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn multi_process_session_matches_the_single_process_one() {
    let t = TestSession::new("multi");
    let cfg = config(SHORT);
    let cfg_path = t.log("sim.toml");
    std::fs::write(&cfg_path, SHORT).unwrap();
    let multi_log = t.log("multi.mcap");
    let logger = Node::spawn(
        &t,
        &cfg_path,
        "logger",
        &["--log", multi_log.to_str().unwrap()],
    );
    let controller = Node::spawn(&t, &cfg_path, "controller", &[]);
    let sim = Node::spawn(&t, &cfg_path, "sim", &[]);
    // The policy is a library user in this (another) process.
    let policy = PolicyNode::new(&t.ipc, sonographer(&cfg))
        .unwrap()
        .run(&StopFlag::new())
        .unwrap();
    let sim = sim.report(Duration::from_secs(30));
    let controller = controller.report(Duration::from_secs(30));
    let logger = logger.report(Duration::from_secs(30));
    let steps = sim["episodes"][0]["steps"].as_u64().unwrap();
    assert_eq!(steps, 20, "2 s at 10 Hz");
    assert_eq!(policy.actions, steps);
    assert_eq!(controller["ticks"].as_u64(), Some(steps));
    assert_eq!(logger["samples"].as_u64(), Some(steps));
    assert_eq!(logger["incomplete"].as_u64(), Some(0));
    assert_eq!(logger["published"].as_u64(), Some(steps + 1));
    assert_eq!(logger["final_states"].as_u64(), Some(1));
    assert_eq!(logger["lost"].as_u64(), Some(0));
    let multi = episodes_of(&multi_log);
    assert_eq!(multi.len(), 1);
    check_log(&multi[0]);
    assert_eq!(multi[0].outcome.as_deref(), Some("timeout"));

    // The same session in one process: lockstep makes it identical when no deadline was missed.
    let t2 = TestSession::new("multi_ref");
    let single_log = t2.log("single.mcap");
    let r = run_session(&cfg, &t2.ipc, &single_log, sonographer(&cfg)).unwrap();
    let single = episodes_of(&single_log);
    let fresh_multi = sim["commands"][0].as_u64().unwrap();
    if fresh_multi == steps && r.sim.commands[0] == steps {
        eprintln!("no deadline missed in either run: comparing bit for bit");
        assert_eq!(single[0].position, multi[0].position);
        assert_eq!(single[0].images, multi[0].images);
    }
}

/// A test source: a fixed action, after an optional sleep.
struct Fixed {
    action: Action,
    sleep: Duration,
}

impl PolicySource for Fixed {
    fn begin_episode(&mut self, _tick: &TickMsg) -> anyhow::Result<()> {
        Ok(())
    }
    fn act(&mut self, _obs: &Observation, _episode_s: f64) -> anyhow::Result<Action> {
        std::thread::sleep(self.sleep);
        Ok(self.action)
    }
}

fn assert_held(r: &SessionReport, log: &Path, cfg: &Config) {
    let e = &episodes_of(log)[0];
    check_log(e);
    let (lat, rot) = lateral_motion(e);
    eprintln!("held: {lat:.2e} m across the beam, {rot:.2e} rad");
    // A 5 mm lateral step per period would have moved it by centimetres.
    assert!(lat < 1e-4, "probe moved {lat} m across the beam while held");
    assert!(rot < 1e-3, "probe turned {rot} rad while held");
    assert!(
        r.sim.episodes[0].peak_force_n <= cfg.controller.force_limit_n,
        "peak {} N above the limit",
        r.sim.episodes[0].peak_force_n
    );
    assert!(
        e.action_executed.iter().all(|&x| x),
        "zero actions are executed unclamped"
    );
}

#[test]
fn nan_actions_are_rejected_counted_and_the_probe_holds() {
    let t = TestSession::new("nan");
    let cfg = config(SHORT);
    let log = t.log("nan.mcap");
    let source = Fixed {
        action: Action::from_array([f64::NAN, 0.005, 0.0, 0.0, 0.0, 0.0, 0.0]),
        sleep: Duration::ZERO,
    };
    let r = run_session(&cfg, &t.ipc, &log, Box::new(source)).unwrap();
    let steps = r.sim.episodes[0].steps;
    assert_eq!(steps, 20);
    let g = r.controller.gate;
    // Under load a tick may also be late; either way nothing the policy sent got through.
    assert_eq!(g.fresh, 0);
    assert_eq!(g.rejected_non_finite + g.deadline_misses, steps);
    assert!(g.rejected_non_finite > 0);
    assert_eq!(r.sim.commands[0], 0);
    assert_eq!(r.sim.commands[2], g.rejected_non_finite);
    assert_held(&r, &log, &cfg);
}

#[test]
fn a_late_policy_misses_its_deadlines_and_the_probe_holds() {
    let t = TestSession::new("late");
    let cfg = config("[sim]\nmax_episode_s = 1.0\ncontrol_rate_hz = 10.0\n");
    let log = t.log("late.mcap");
    // Deadline: 1.5 control periods = 150 ms; this policy answers after 400 ms.
    let source = Fixed {
        action: Action::from_array([0.005, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        sleep: Duration::from_millis(400),
    };
    let started = Instant::now();
    let r = run_session(&cfg, &t.ipc, &log, Box::new(source)).unwrap();
    let steps = r.sim.episodes[0].steps;
    assert_eq!(steps, 10);
    assert_eq!(r.controller.gate.deadline_misses, steps);
    assert_eq!(r.sim.commands[1], steps, "every command is a hold");
    assert_eq!(r.controller.gate.fresh, 0);
    assert!(r.policy.actions > 0, "the policy did answer, too late");
    // Each period waited out its deadline.
    assert!(started.elapsed() >= Duration::from_millis(150 * steps));
    assert_held(&r, &log, &cfg);
}

/// A config running the exported test networks of `tests/data/infer/<sub>`.
fn onnx_config(sub: &str) -> Config {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/infer")
        .join(sub);
    let p = dir.join("policy.onnx");
    let q = dir.join("quality.onnx");
    config(&format!(
        "{SHORT}[policy]\nkind = \"onnx\"\npolicy_onnx = {:?}\nquality_onnx = {:?}\n",
        p.display().to_string(),
        q.display().to_string()
    ))
}

#[test]
fn onnx_session_runs_the_networks_and_logs_quality_live() {
    let t = TestSession::new("onnx");
    let cfg = onnx_config("");
    let log = t.log("onnx.mcap");
    let source = us_runtime::nodes::policy::source_for(&cfg).unwrap();
    let r = run_session(&cfg, &t.ipc, &log, source).unwrap();
    let steps = r.sim.episodes[0].steps;
    assert!(steps > 0);
    assert_eq!(r.policy.actions, steps);
    assert_eq!(r.policy.qualities, steps, "q published for every tick");
    let e = &episodes_of(&log)[0];
    check_log(e);
    // Control rate = sample rate: every logged state was a tick, so every one has its q.
    assert_eq!(e.quality.len(), e.n);
    assert!(
        e.quality.iter().all(|q| (0.0..=1.0).contains(q)),
        "{:?}",
        e.quality
    );
    let g = r.controller.gate;
    assert_eq!(g.fresh + g.rejected_non_finite + g.deadline_misses, steps);
    assert!(r.sim.episodes[0].peak_force_n <= cfg.controller.force_limit_n);
}

#[test]
fn a_diverged_network_is_rejected_by_the_gate_and_the_probe_holds() {
    let t = TestSession::new("onnx_nan");
    let cfg = onnx_config("nan");
    let log = t.log("nan.mcap");
    let source = us_runtime::nodes::policy::source_for(&cfg).unwrap();
    let r = run_session(&cfg, &t.ipc, &log, source).unwrap();
    let g = r.controller.gate;
    assert_eq!(g.fresh, 0);
    assert!(g.rejected_non_finite > 0);
    assert_eq!(
        g.rejected_non_finite + g.deadline_misses,
        r.sim.episodes[0].steps
    );
    assert_held(&r, &log, &cfg);
}

#[test]
fn a_missing_network_is_a_clear_error() {
    let cfg = config("[policy]\nkind = \"onnx\"\npolicy_onnx = \"/nonexistent/policy.onnx\"\n");
    let err = us_runtime::nodes::policy::source_for(&cfg)
        .err()
        .expect("no such file");
    let msg = format!("{err:#}");
    assert!(msg.contains("/nonexistent/policy.onnx"), "{msg}");
}

/// Asserts that `r` failed because a node of `role` already runs on `t`'s prefix.
fn assert_refused<T>(r: anyhow::Result<T>, role: &str, t: &TestSession) {
    let msg = format!(
        "{:#}",
        r.err().expect("a second node of one role is refused")
    );
    assert!(
        msg.contains(&format!(
            "a {role} node is already running on prefix `{}`",
            t.ipc.prefix
        )),
        "{msg}"
    );
}

#[test]
fn a_second_node_of_a_role_on_one_prefix_is_refused_naming_the_prefix() {
    let t = TestSession::new("dup_role");
    let cfg = config(SHORT);
    let logger = LoggerNode::new(&cfg, &t.ipc, &t.log("a.mcap")).unwrap();
    assert_refused(
        LoggerNode::new(&cfg, &t.ipc, &t.log("b.mcap")),
        "logger",
        &t,
    );
    assert!(
        !t.log("b.mcap").exists(),
        "the refused logger created no file"
    );
    let controller = ControllerNode::new(&cfg, &t.ipc).unwrap();
    assert_refused(ControllerNode::new(&cfg, &t.ipc), "controller", &t);
    let policy = PolicyNode::new(&t.ipc, sonographer(&cfg)).unwrap();
    assert_refused(PolicyNode::new(&t.ipc, sonographer(&cfg)), "policy", &t);
    let sim = SimNode::new(&cfg, &t.ipc).unwrap();
    assert_refused(SimNode::new(&cfg, &t.ipc), "sim", &t);
    // Another prefix is another session: no conflict.
    let other = IpcConfig {
        prefix: format!("{}_other", t.ipc.prefix),
        domain: t.ipc.domain.clone(),
    };
    drop(ControllerNode::new(&cfg, &other).unwrap());
    // A node that ended releases its role.
    drop((logger, controller, policy, sim));
    drop(ControllerNode::new(&cfg, &t.ipc).unwrap());
}

#[test]
fn two_loggers_never_share_one_file() {
    let t = TestSession::new("dup_file");
    let cfg = config(SHORT);
    let path = t.log("shared.mcap");
    let _first = LoggerNode::new(&cfg, &t.ipc, &path).unwrap();
    let other = IpcConfig {
        prefix: format!("{}_other", t.ipc.prefix),
        domain: t.ipc.domain.clone(),
    };
    let msg = format!(
        "{:#}",
        LoggerNode::new(&cfg, &other, &path).err().expect("refused")
    );
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("already exists"),
        "{msg}"
    );
    // The node command's default name moves on to a free one instead.
    assert_eq!(free_log_path(&path), t.log("shared-2.mcap"));
    assert_eq!(free_log_path(&t.log("new.mcap")), t.log("new.mcap"));
}

#[test]
fn a_second_node_process_on_one_prefix_exits_with_an_error_naming_the_prefix() {
    let t = TestSession::new("dup_proc");
    let cfg_path = t.log("sim.toml");
    std::fs::write(&cfg_path, SHORT).unwrap();
    let first_log = t.log("first.mcap");
    let _first = Node::spawn(
        &t,
        &cfg_path,
        "logger",
        &["--log", first_log.to_str().unwrap()],
    );
    // The log file is created after the role is claimed.
    let start = Instant::now();
    while !first_log.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "first logger did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = Command::new(env!("CARGO_BIN_EXE_us-runtime"))
        .args(["node", "logger", "--prefix", &t.ipc.prefix])
        .args(["--domain", t.ipc.domain.as_deref().unwrap()])
        .arg("--config")
        .arg(&cfg_path)
        .args(["--log", t.log("second.mcap").to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "the second logger must not run");
    assert!(
        stderr.contains(&format!(
            "a logger node is already running on prefix `{}`",
            t.ipc.prefix
        )),
        "{stderr}"
    );
}

#[test]
fn an_unusable_log_directory_reports_the_loggers_own_error_first() {
    let t = TestSession::new("bad_dir");
    let cfg = config(SHORT);
    // A directory below a regular file cannot be created.
    let file = t.log("not_a_dir");
    std::fs::write(&file, "x").unwrap();
    let log = file.join("sub").join("s.mcap");
    let err = run_session(&cfg, &t.ipc, &log, sonographer(&cfg)).expect_err("no log, no session");
    let msg = format!("{err:#}");
    assert!(
        msg.starts_with("logger node: cannot create log directory")
            && msg.contains(&file.display().to_string()),
        "{msg}"
    );
}

/// Issue #15: a listed scan may give its start pose explicitly (in `base`); the episode starts
/// there, as a sampled start of the same pose does, and a pose the arm cannot reach is an
/// error naming the episode.
#[test]
fn a_listed_scan_starts_at_its_explicit_pose() {
    let t = TestSession::new("pose");
    let mut env = us_sim::env::Env::new(&config(SHORT)).unwrap();
    env.reset(1003, us_sim::env::StartPose::Sampled { seed: 4 })
        .unwrap();
    let pose = env.probe_in_base();
    let p = pose.translation.vector;
    let o = quat::to_wxyz(&pose.rotation);
    let start_distance = env.errors().distance_m;
    let cfg = config(&format!(
        "{SHORT}[policy]\nscans = [{{ phantom_seed = 1003, start_position = [{:?}, {:?}, {:?}], \
         start_orientation = [{:?}, {:?}, {:?}, {:?}] }}, {{ phantom_seed = 1003, start_seed = 4 }}]\n",
        p.x, p.y, p.z, o[0], o[1], o[2], o[3]
    ));
    let r = run_session(&cfg, &t.ipc, &t.log("pose.mcap"), sonographer(&cfg)).unwrap();
    assert_eq!(r.sim.episodes.len(), 2);
    for ep in &r.sim.episodes {
        for (a, b) in ep.start_position.iter().zip([p.x, p.y, p.z]) {
            assert!((a - b).abs() < 1e-9, "{:?} vs {p:?}", ep.start_position);
        }
        for (a, b) in ep.start_orientation.iter().zip(o) {
            assert!((a - b).abs() < 1e-9, "{:?} vs {o:?}", ep.start_orientation);
        }
        assert!((ep.scan.start_distance_m - start_distance).abs() < 1e-9);
    }

    let far = config(&format!(
        "{SHORT}[policy]\nscans = [{{ phantom_seed = 1003, start_position = [3.0, 0.0, 0.1], \
         start_orientation = [0.0, 1.0, 0.0, 0.0] }}]\n"
    ));
    let err = run_session(&far, &t.ipc, &t.log("far.mcap"), sonographer(&far)).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains("resetting episode 0") && msg.contains("reach"),
        "{msg}"
    );
}

/// Issue #16: the Rust loop judges a breath-hold scan as the evaluation does (us_sim::metrics):
/// its summary names the protocol and carries the hold per step.
#[test]
fn a_breath_hold_session_is_judged_inside_the_hold() {
    let t = TestSession::new("hold");
    let cfg = config(
        "[sim]\nmax_episode_s = 3.0\ncontrol_rate_hz = 10.0\n[phantom]\n\
         breathing_amplitude_m = 0.01\nbreathing_pattern = \"breath_hold\"\nbreath_hold_s = 1.0\n\
         breaths_between_holds = 1\n[policy]\nstop_when_converged = false\n",
    );
    let r = run_session(&cfg, &t.ipc, &t.log("hold.mcap"), sonographer(&cfg)).unwrap();
    let scan = &r.sim.episodes[0].scan;
    assert_eq!(scan.judgement, "during_hold");
    // 1 s held, then a 4 s breath: steps 1-9 end inside the hold, 10-30 outside it.
    let expected: Vec<bool> = (1..=30).map(|k| k < 10).collect();
    assert_eq!(scan.breath_held_trace, expected);
    assert!(scan.tracking_rms_m.is_some());
}
