//! The iceoryx2 image and sensor topics with the real iceoryx2, across real
//! processes: the `us-runtime ipc-echo` / `ipc-publish` subcommands run as
//! children. Every test uses its own iceoryx2 domain and service prefix, so
//! tests running in parallel (or another session on the machine) never see
//! each other's nodes, services or dead-node cleanups.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use serde_json::Value;
use us_runtime::ipc::{
    checksum, cleanup_stale_nodes, synthetic_checksum, synthetic_image, ActionMsg, IpcConfig,
    IpcNode, JointStateMsg, ProbePoseMsg, PublishError, QualityMsg, WrenchMsg, IMAGE_LEN,
    SUBSCRIBER_BUFFER,
};

/// A fresh domain + prefix per test (pid and a counter make it unique); on
/// drop it deletes whatever the domain left in /dev/shm, which is only
/// iceoryx2's per-domain node counter once every node is gone.
struct TestDomain {
    cfg: IpcConfig,
}

impl TestDomain {
    fn new(test: &str) -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let pid = std::process::id();
        let cfg = IpcConfig::new(format!("us/test/{test}_{pid}_{n}"))
            .with_domain(format!("ust{pid}x{n}_"));
        Self { cfg }
    }
}

impl Drop for TestDomain {
    fn drop(&mut self) {
        let domain = self.cfg.domain.as_deref().unwrap();
        if let Ok(dir) = std::fs::read_dir("/dev/shm") {
            for e in dir.flatten() {
                if e.file_name().to_string_lossy().starts_with(domain) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

/// A child `us-testkit` whose stdout JSON lines arrive on a channel; killed on drop.
struct Proc {
    child: Child,
    lines: Receiver<Value>,
}

impl Proc {
    fn spawn(cfg: &IpcConfig, sub: &str, extra: &[&str]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_us-testkit"));
        cmd.arg(sub).args(["--prefix", &cfg.prefix]);
        if let Some(d) = &cfg.domain {
            cmd.args(["--domain", d]);
        }
        let mut child = cmd
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn us-testkit");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                let v: Value = serde_json::from_str(&line)
                    .unwrap_or_else(|e| panic!("child printed non-JSON {line:?}: {e}"));
                if tx.send(v).is_err() {
                    break;
                }
            }
        });
        Self { child, lines }
    }

    fn next(&self, timeout: Duration) -> Value {
        match self.lines.recv_timeout(timeout) {
            Ok(v) => v,
            Err(RecvTimeoutError::Timeout) => panic!("no line from child within {timeout:?}"),
            Err(RecvTimeoutError::Disconnected) => panic!("child closed stdout"),
        }
    }

    /// Waits for the `{"event": "ready"}` line the child prints once its port exists.
    fn wait_ready(&self) -> Value {
        let v = self.next(Duration::from_secs(10));
        assert_eq!(v["event"], "ready", "first line should be ready: {v}");
        v
    }

    /// All remaining lines until the child exits, and its exit status.
    fn finish(mut self, timeout: Duration) -> (Vec<Value>, bool) {
        let start = Instant::now();
        let mut out = Vec::new();
        loop {
            match self.lines.recv_timeout(Duration::from_millis(50)) {
                Ok(v) => out.push(v),
                Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) => {
                    assert!(
                        start.elapsed() < timeout,
                        "child did not finish in {timeout:?}"
                    );
                }
            }
        }
        let ok = self.child.wait().unwrap().success();
        (out, ok)
    }

    fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    fn kill9(&mut self) {
        // std's Child::kill sends SIGKILL on Unix: no destructor, no cleanup runs.
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Publishes `n` synthetic frames as fast as possible; returns the elapsed time.
fn publish_burst(p: &mut us_runtime::ipc::ImagePublisher, n: u64) -> Duration {
    let start = Instant::now();
    for _ in 0..n {
        let seq = p.next_sequence();
        p.publish_with(seq, |buf| {
            synthetic_image(seq, buf);
            Ok::<(), ()>(())
        })
        .expect("publish never fails or blocks");
    }
    start.elapsed()
}

/// Generous bound for a run that must not wait on subscribers: 10x the
/// unloaded time plus scheduling slack on a busy 2-core CI machine; a blocked
/// publisher would take seconds (see each test).
fn not_stalled_bound(unloaded: Duration) -> Duration {
    unloaded * 10 + Duration::from_millis(300)
}

#[test]
fn subscriber_in_another_process_receives_every_image_intact() {
    let domain_guard = TestDomain::new("every");
    let cfg = domain_guard.cfg.clone();
    let node = IpcNode::open(&cfg, "test_pub").unwrap();
    let mut publisher = node.image_publisher().unwrap();
    const N: u64 = 200;
    let echo = Proc::spawn(&cfg, "ipc-echo", &["--count", &N.to_string()]);
    echo.wait_ready();
    // Handshake: without history a subscriber only gets what is sent after it connected.
    publisher
        .wait_for_subscribers(1, Duration::from_secs(5))
        .unwrap();

    // Keep at most 4 frames in flight (< the subscriber buffer), i.e. a
    // subscriber that keeps up: then nothing may be lost.
    let window = 4;
    assert!(window < SUBSCRIBER_BUFFER as u64);
    let mut sent_sums = Vec::new();
    let mut echoed = Vec::new();
    while echoed.len() < N as usize {
        if (sent_sums.len() as u64) < N && sent_sums.len() - echoed.len() < window as usize {
            let seq = publisher.next_sequence();
            let mut sum = 0;
            let p = publisher
                .publish_with(1_000 + seq * 100_000_000, |buf| {
                    synthetic_image(seq, buf);
                    sum = checksum(buf);
                    Ok::<(), ()>(())
                })
                .unwrap();
            assert_eq!(p.sequence, seq);
            assert_eq!(p.delivered, 1, "frame {seq} reached the one subscriber");
            sent_sums.push(sum);
        } else {
            echoed.push(echo.next(Duration::from_secs(10)));
        }
    }
    for (i, line) in echoed.iter().enumerate() {
        let i = i as u64;
        assert_eq!(line["sequence"], i, "in order, none lost: {line}");
        assert_eq!(line["time_ns"], 1_000 + i * 100_000_000);
        assert_eq!(line["len"], IMAGE_LEN);
        assert_eq!(line["checksum"], sent_sums[i as usize], "frame {i} content");
        assert_eq!(line["checksum"], synthetic_checksum(i));
    }
    let (rest, ok) = echo.finish(Duration::from_secs(10));
    assert!(ok, "ipc-echo exited with failure");
    assert_eq!(rest.last().unwrap()["received"], N);
}

#[test]
fn slow_subscriber_never_stalls_the_publisher() {
    let domain_guard = TestDomain::new("slow");
    let cfg = domain_guard.cfg.clone();
    let node = IpcNode::open(&cfg, "test_pub").unwrap();
    let mut publisher = node.image_publisher().unwrap();
    const N: u64 = 300;
    const SLEEP_MS: u64 = 20;
    let unloaded = publish_burst(&mut publisher, N);
    let first = publisher.next_sequence();

    let echo = Proc::spawn(
        &cfg,
        "ipc-echo",
        &[
            "--sleep-ms",
            &SLEEP_MS.to_string(),
            "--idle-exit-ms",
            "1500",
        ],
    );
    echo.wait_ready();
    publisher
        .wait_for_subscribers(1, Duration::from_secs(5))
        .unwrap();
    let loaded = publish_burst(&mut publisher, N);
    // A publisher that waited for this subscriber would need about
    // (N - buffer) * 20 ms = 5.8 s.
    let blocking = Duration::from_millis((N - SUBSCRIBER_BUFFER as u64) * SLEEP_MS);
    let bound = not_stalled_bound(unloaded).min(blocking / 4);
    assert!(
        loaded < bound,
        "publishing {N} frames took {loaded:?} with a slow subscriber vs {unloaded:?} unloaded \
         (bound {bound:?})"
    );

    let (lines, ok) = echo.finish(Duration::from_secs(20));
    assert!(ok);
    let frames: Vec<&Value> = lines
        .iter()
        .filter(|v| v.get("sequence").is_some())
        .collect();
    let seqs: Vec<u64> = frames
        .iter()
        .map(|v| v["sequence"].as_u64().unwrap())
        .collect();
    assert!(
        (seqs.len() as u64) < N,
        "a slow subscriber must lose frames, got all"
    );
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "order kept: {seqs:?}");
    assert!(
        seqs[0] + 1 >= first,
        "nothing older than the one history frame from before it connected"
    );
    assert_eq!(
        *seqs.last().unwrap(),
        first + N - 1,
        "overflow drops the oldest, so the newest frame survives"
    );
    for v in frames {
        let s = v["sequence"].as_u64().unwrap();
        assert_eq!(v["checksum"], synthetic_checksum(s), "frame {s} intact");
    }
}

#[test]
fn killed_subscriber_never_stalls_the_publisher_and_is_cleaned_up() {
    let domain_guard = TestDomain::new("killed_sub");
    let cfg = domain_guard.cfg.clone();
    let node = IpcNode::open(&cfg, "test_pub").unwrap();
    let mut publisher = node.image_publisher().unwrap();
    const N: u64 = 300;
    let unloaded = publish_burst(&mut publisher, N);

    let mut echo = Proc::spawn(&cfg, "ipc-echo", &["--timeout-s", "30"]);
    echo.wait_ready();
    publisher
        .wait_for_subscribers(1, Duration::from_secs(5))
        .unwrap();
    publish_burst(&mut publisher, 20);
    let dead_pid = echo.pid();
    echo.kill9();

    // Its queue is full and never drained again, and it may have died holding samples.
    let after_kill = publish_burst(&mut publisher, N);
    assert!(
        after_kill < not_stalled_bound(unloaded),
        "{N} frames took {after_kill:?} after a subscriber was killed vs {unloaded:?} unloaded"
    );
    assert_eq!(
        publisher.subscriber_count(),
        1,
        "dead port still registered"
    );

    let report = cleanup_stale_nodes(&cfg).unwrap();
    let removed: Vec<_> = report.removed().filter_map(|d| d.pid).collect();
    assert_eq!(removed, vec![dead_pid], "report: {report:?}");
    assert_eq!(
        publisher.subscriber_count(),
        0,
        "dead subscriber port removed"
    );

    // The publisher keeps running: a new subscriber gets new frames intact.
    let sub = node.image_subscriber().unwrap();
    let seq = publisher.next_sequence();
    publish_burst(&mut publisher, 1);
    // First the one history frame from before it joined, then the new one.
    let history = sub.receive().unwrap().expect("history frame");
    assert_eq!(history.header().sequence, seq - 1);
    let img = sub.receive().unwrap().expect("frame after the kill");
    assert_eq!(img.header().sequence, seq);
    assert_eq!(checksum(img.pixels()), synthetic_checksum(seq));
}

/// Shared-memory files of `domain` except its `global_mgmt` segment (a
/// 16-byte node counter iceoryx2 keeps for the domain's lifetime).
fn shm_files(domain: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter(|n| n.starts_with(domain) && !n.ends_with(".global_mgmt"))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn stale_publisher_killed_with_sigkill_is_cleaned_at_start() {
    let domain_guard = TestDomain::new("stale");
    let cfg = domain_guard.cfg.clone();
    let domain = cfg.domain.clone().unwrap();
    let mut publisher_proc = Proc::spawn(&cfg, "ipc-publish", &["--count", "5", "--hold-s", "30"]);
    publisher_proc.wait_ready();
    let mut published = 0;
    while published < 5 {
        let v = publisher_proc.next(Duration::from_secs(10));
        if v.get("sequence").is_some() {
            published += 1;
        }
    }
    let dead_pid = publisher_proc.pid();
    publisher_proc.kill9();
    assert!(
        !shm_files(&domain).is_empty(),
        "a SIGKILLed publisher leaves its shared memory behind"
    );

    // Opening a node cleans first and reports what it removed.
    let node = IpcNode::open(&cfg, "test_new_pub").unwrap();
    let removed: Vec<_> = node
        .cleanup_report()
        .removed()
        .filter_map(|d| d.pid)
        .collect();
    assert_eq!(removed, vec![dead_pid], "{:?}", node.cleanup_report());
    assert!(
        cleanup_stale_nodes(&cfg).unwrap().dead.is_empty(),
        "nothing left"
    );
    assert_eq!(
        cleanup_stale_nodes(&cfg).unwrap().alive,
        1,
        "only the new node lives in the domain"
    );
    assert!(
        shm_files(&domain).is_empty(),
        "dead publisher's segments removed: {:?}",
        shm_files(&domain)
    );

    // A new publisher on the same service works, across processes again.
    let mut publisher = node.image_publisher().unwrap();
    let echo = Proc::spawn(&cfg, "ipc-echo", &["--count", "3"]);
    echo.wait_ready();
    publisher
        .wait_for_subscribers(1, Duration::from_secs(5))
        .unwrap();
    publish_burst(&mut publisher, 3);
    let (lines, ok) = echo.finish(Duration::from_secs(10));
    assert!(ok);
    let seqs: Vec<u64> = lines
        .iter()
        .filter_map(|v| v.get("sequence")?.as_u64())
        .collect();
    assert_eq!(
        seqs,
        vec![0, 1, 2],
        "fresh publisher starts its own sequence"
    );
    for v in &lines[..3] {
        assert_eq!(
            v["checksum"],
            synthetic_checksum(v["sequence"].as_u64().unwrap())
        );
    }
    drop(publisher);
    drop(node);
    assert!(
        shm_files(&domain).is_empty(),
        "test leaves no shared memory"
    );
}

#[test]
fn failed_render_sends_nothing_and_keeps_the_sequence() {
    let domain_guard = TestDomain::new("render_err");
    let cfg = domain_guard.cfg.clone();
    let node = IpcNode::open(&cfg, "test").unwrap();
    let mut publisher = node.image_publisher().unwrap();
    let sub = node.image_subscriber().unwrap();
    let err = publisher
        .publish_with(0, |_| Err("renderer broke"))
        .unwrap_err();
    assert!(matches!(err, PublishError::Render("renderer broke")));
    assert_eq!(publisher.next_sequence(), 0);
    assert!(sub.receive().unwrap().is_none(), "nothing was sent");
    // The loan went back: the segment still serves every later frame.
    for _ in 0..3 * SUBSCRIBER_BUFFER {
        let _ = publisher.publish_with(0, |_| Err(()));
    }
    publish_burst(&mut publisher, 1);
    let img = sub.receive().unwrap().unwrap();
    assert_eq!(img.header().sequence, 0);
    assert_eq!(checksum(img.pixels()), synthetic_checksum(0));
    assert!(publisher.publish_copy(0, &[0u8; 10]).is_err());
}

#[test]
fn sensor_topics_carry_their_values_and_late_subscribers_get_the_latest() {
    let domain_guard = TestDomain::new("sensors");
    let cfg = domain_guard.cfg.clone();
    let node = IpcNode::open(&cfg, "test").unwrap();
    let wrench_pub = node.publisher::<WrenchMsg>().unwrap();
    let wrench_sub = node.subscriber::<WrenchMsg>().unwrap();
    assert_eq!(wrench_sub.service_name(), format!("{}/wrench", cfg.prefix));
    for i in 0..3u64 {
        let w = WrenchMsg {
            time_ns: i,
            sequence: i,
            wrench: [0.1, -0.2, 8.5 + i as f64, 0.01, 0.02, -0.03],
        };
        assert_eq!(wrench_pub.publish(w).unwrap(), 1);
    }
    for i in 0..3u64 {
        let got = wrench_sub.receive().unwrap().unwrap();
        assert_eq!(got.sequence, i);
        assert_eq!(got.wrench[2], 8.5 + i as f64);
    }
    assert!(wrench_sub.receive().unwrap().is_none());

    // History of one: a subscriber that joins late starts from the newest sample.
    let late = node.subscriber::<WrenchMsg>().unwrap();
    wrench_pub.update_connections().unwrap();
    assert_eq!(late.latest().unwrap().unwrap().sequence, 2);

    let action_pub = node.publisher::<ActionMsg>().unwrap();
    let action_sub = node.subscriber::<ActionMsg>().unwrap();
    let a = ActionMsg {
        time_ns: 5,
        sequence: 0,
        action: [0.001, 0.0, -0.002, 0.0, 0.01, 0.0, 0.0],
    };
    action_pub.publish(a).unwrap();
    assert_eq!(action_sub.receive().unwrap(), Some(a));

    let pose_pub = node.publisher::<ProbePoseMsg>().unwrap();
    let pose_sub = node.subscriber::<ProbePoseMsg>().unwrap();
    let p = ProbePoseMsg {
        time_ns: 9,
        sequence: 4,
        position: [0.4, 0.1, 0.3],
        orientation: [0.0, 1.0, 0.0, 0.0],
    };
    pose_pub.publish(p).unwrap();
    let got = pose_sub.receive().unwrap().unwrap();
    assert_eq!(got, p);
    assert_eq!(got.to_pose().unwrap().parent, "base");

    let js_pub = node.publisher::<JointStateMsg>().unwrap();
    let js_sub = node.subscriber::<JointStateMsg>().unwrap();
    let js = JointStateMsg {
        time_ns: 1,
        sequence: 0,
        position: [0.0, -1.2, 1.4, 0.1, 1.3, -0.2],
        velocity: [0.1; 6],
    };
    js_pub.publish(js).unwrap();
    assert_eq!(js_sub.receive().unwrap(), Some(js));

    let q_pub = node.publisher::<QualityMsg>().unwrap();
    let q_sub = node.subscriber::<QualityMsg>().unwrap();
    q_pub
        .publish(QualityMsg::new(3, 0, 0.75, Some(true)).unwrap())
        .unwrap();
    let q = q_sub.receive().unwrap().unwrap();
    assert_eq!((q.quality, q.label()), (0.75, Some(true)));
}

#[test]
fn ipc_tools_live_outside_the_product_binary_and_reject_bad_input_clearly() {
    let product = env!("CARGO_BIN_EXE_us-runtime");
    let help = Command::new(product).arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        !help.contains("ipc-echo") && !help.contains("ipc-publish"),
        "{help}"
    );
    let out = Command::new(product)
        .args(["ipc-echo", "--prefix", "us/x"])
        .output()
        .unwrap();
    assert!(!out.status.success(), "us-runtime still has ipc-echo");
    let bin = env!("CARGO_BIN_EXE_us-testkit");

    let domain_guard = TestDomain::new("badargs");
    let cfg = domain_guard.cfg.clone();
    let out = Command::new(bin)
        .args(["ipc-publish", "--prefix", &cfg.prefix, "--count", "1"])
        .arg("--interval-ms=-5")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--interval-ms") && err.contains("milliseconds >= 0"),
        "{err}"
    );

    let out = Command::new(bin)
        .args(["ipc-echo", "--prefix", "us//bad", "--count", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("us//bad") && err.contains("empty segment"),
        "{err}"
    );
}

#[test]
fn simulator_renders_straight_into_the_loaned_sample() {
    use us_sim::ground_truth::standard_plane;
    use us_sim::phantom::{Breathing, Phantom};
    use us_sim::ultrasound::Renderer;

    let domain_guard = TestDomain::new("render");
    let cfg = domain_guard.cfg.clone();
    let node = IpcNode::open(&cfg, "test_sim").unwrap();
    let mut publisher = node.image_publisher().unwrap();
    let sub = node.image_subscriber().unwrap();

    let phantom = Phantom::from_seed(11, Breathing::none());
    let pose = standard_plane(&phantom, 0.0);
    let mut renderer = Renderer::new(&us_core::config::ProbeConfig::default());
    publisher
        .publish_with(0, |buf| renderer.render(&phantom, &pose, 0.0, &[1.0], buf))
        .unwrap();
    let mut reference = vec![0u8; IMAGE_LEN];
    renderer
        .render(&phantom, &pose, 0.0, &[1.0], &mut reference)
        .unwrap();
    let img = sub.receive().unwrap().expect("rendered frame");
    assert_eq!(
        img.pixels(),
        &reference[..],
        "subscriber sees the rendered bytes"
    );
    assert!(
        reference.iter().filter(|&&p| p > 0).count() > IMAGE_LEN / 10,
        "a real B-mode image, not an empty buffer"
    );
}
