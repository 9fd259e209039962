//! Image-topic transport benchmark: iceoryx2 zero-copy vs a Unix-domain
//! socket copy of the same 224x224 bytes, measured in the same run.
//!
//! Publisher (this process) and subscriber (a child process, this binary
//! re-executed with `--role`) are separate processes. Per transport:
//! - latency: ping-pong; the publisher stamps a frame the moment it is
//!   rendered, the subscriber checks the frame's sequence and first/last
//!   pixel and answers with an 8-byte ack; round trip = image one way + ack
//!   back. p50/p99 over `--samples` frames after `--warmup` frames.
//! - throughput: `--window` frames in flight (fewer than the subscriber
//!   buffer, so iceoryx2's overflow never drops one), `--frames` frames.
//!
//! Both sides poll on both transports (the socket is non-blocking): spin
//! for a few microseconds, then `sched_yield` between attempts, so neither
//! pays for a scheduler wake-up the other avoids, and a loaded machine still
//! runs the peer. Run:
//! `cargo run -p us_runtime --example bench_ipc [-- --samples 5000] [--json]`; prints JSON
//! (with `--json`, the last stdout line is the figure list bench/collect.py merges).

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use iceoryx2::prelude::ZeroCopySend;
use serde_json::json;
use us_runtime::ipc::{
    synthetic_image, IpcConfig, IpcNode, TopicMessage, IMAGE_LEN, SUBSCRIBER_BUFFER,
};

/// Acknowledgement of one frame, from subscriber back to publisher.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("us::BenchAck")]
struct BenchAck {
    sequence: u64,
}

impl TopicMessage for BenchAck {
    const TOPIC: &'static str = "bench_ack";
}

#[derive(Debug, Parser)]
struct Args {
    /// Internal: run as the subscriber child (`iox` or `uds`).
    #[arg(long)]
    role: Option<String>,
    /// Internal: iceoryx2 prefix / socket path for the child.
    #[arg(long, default_value = "")]
    target: String,
    /// Total frames for the child to serve.
    #[arg(long, default_value_t = 0)]
    total: u64,
    /// Latency samples per transport.
    #[arg(long, default_value_t = 3000)]
    samples: u64,
    /// Frames before measuring.
    #[arg(long, default_value_t = 300)]
    warmup: u64,
    /// Print the full report on stderr and, as the last stdout line, the
    /// figure list bench/collect.py merges.
    #[arg(long)]
    json: bool,
    /// Frames of the throughput run.
    #[arg(long, default_value_t = 5000)]
    frames: u64,
    /// Frames in flight in the throughput run.
    #[arg(long, default_value_t = 4)]
    window: u64,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    match args.role.as_deref() {
        Some("iox") => iox_subscriber(&args),
        Some("uds") => uds_subscriber(&args),
        Some(r) => anyhow::bail!("unknown --role {r:?}, expected iox or uds"),
        None => run(&args),
    }
}

/// What the subscriber checks per frame: cheap, but proves the right frame arrived.
fn frame_ok(seq: u64, pixels: &[u8], reference: &[Vec<u8>]) -> bool {
    let r = &reference[(seq % reference.len() as u64) as usize];
    pixels.len() == IMAGE_LEN && pixels[0] == r[0] && pixels[IMAGE_LEN - 1] == r[IMAGE_LEN - 1]
}

/// A few distinct synthetic frames, cycled so consecutive frames differ.
fn reference_frames() -> Vec<Vec<u8>> {
    (0..4)
        .map(|s| {
            let mut b = vec![0; IMAGE_LEN];
            synthetic_image(s, &mut b);
            b
        })
        .collect()
}

fn iox_subscriber(args: &Args) -> anyhow::Result<()> {
    let cfg = IpcConfig::new(args.target.clone());
    let node = IpcNode::open(&cfg, "bench_sub")?;
    let sub = node.image_subscriber()?;
    let ack = node.publisher::<BenchAck>()?;
    let reference = reference_frames();
    println!("ready");
    let mut served = 0;
    let mut attempt = 0;
    while served < args.total {
        let Some(img) = sub.receive()? else {
            backoff(&mut attempt);
            continue;
        };
        attempt = 0;
        let seq = img.header().sequence;
        anyhow::ensure!(
            frame_ok(seq, img.pixels(), &reference),
            "frame {seq} corrupt"
        );
        drop(img);
        ack.publish(BenchAck { sequence: seq })?;
        served += 1;
    }
    Ok(())
}

/// Back-off of a polling loop: spin briefly (no syscall), then yield the CPU.
fn backoff(attempt: &mut u32) {
    *attempt += 1;
    if *attempt < 1000 {
        std::hint::spin_loop();
    } else {
        std::thread::yield_now();
    }
}

fn read_exact_spin(s: &mut UnixStream, buf: &mut [u8]) -> std::io::Result<()> {
    let (mut off, mut attempt) = (0, 0);
    while off < buf.len() {
        match s.read(&mut buf[off..]) {
            Ok(0) => return Err(ErrorKind::UnexpectedEof.into()),
            Ok(n) => off += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => backoff(&mut attempt),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn write_all_spin(s: &mut UnixStream, buf: &[u8]) -> std::io::Result<()> {
    let (mut off, mut attempt) = (0, 0);
    while off < buf.len() {
        match s.write(&buf[off..]) {
            Ok(n) => off += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => backoff(&mut attempt),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Length-prefixed frame: u64 sequence, u32 length, then the pixels.
const UDS_HEADER: usize = 12;

fn uds_subscriber(args: &Args) -> anyhow::Result<()> {
    let mut s = UnixStream::connect(&args.target)?;
    s.set_nonblocking(true)?;
    let reference = reference_frames();
    let mut header = [0u8; UDS_HEADER];
    let mut pixels = vec![0u8; IMAGE_LEN];
    println!("ready");
    for _ in 0..args.total {
        read_exact_spin(&mut s, &mut header)?;
        let seq = u64::from_le_bytes(header[..8].try_into().unwrap());
        let len = u32::from_le_bytes(header[8..].try_into().unwrap()) as usize;
        anyhow::ensure!(len == IMAGE_LEN, "frame {seq} has length {len}");
        read_exact_spin(&mut s, &mut pixels)?;
        anyhow::ensure!(frame_ok(seq, &pixels, &reference), "frame {seq} corrupt");
        write_all_spin(&mut s, &seq.to_le_bytes())?;
    }
    Ok(())
}

fn spawn_child(role: &str, target: &str, total: u64) -> anyhow::Result<Child> {
    let mut child = Command::new(std::env::current_exe()?)
        .args(["--role", role, "--target", target])
        .args(["--total", &total.to_string()])
        .stdout(Stdio::piped())
        .spawn()?;
    let mut line = [0u8; 6];
    child.stdout.as_mut().unwrap().read_exact(&mut line)?;
    anyhow::ensure!(&line == b"ready\n", "child did not start");
    Ok(child)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn summary(mut rtt_us: Vec<f64>, frames: u64, elapsed: Duration, window: u64) -> serde_json::Value {
    rtt_us.sort_by(f64::total_cmp);
    let fps = frames as f64 / elapsed.as_secs_f64();
    json!({
        "round_trip_us": {
            "p50": percentile(&rtt_us, 0.5),
            "p99": percentile(&rtt_us, 0.99),
            "min": rtt_us[0],
            "mean": rtt_us.iter().sum::<f64>() / rtt_us.len() as f64,
            "n": rtt_us.len(),
        },
        "throughput": {
            "frames_per_s": fps,
            "mb_per_s": fps * IMAGE_LEN as f64 / 1e6,
            "frames": frames,
            "window": window,
        },
    })
}

fn bench_iox(args: &Args, frames: &[Vec<u8>]) -> anyhow::Result<serde_json::Value> {
    let pid = std::process::id();
    // Default domain: a private one would leave its node counter in /dev/shm.
    let cfg = IpcConfig::new(format!("us/bench/{pid}"));
    let node = IpcNode::open(&cfg, "bench_pub")?;
    let mut publisher = node.image_publisher()?;
    let acks = node.subscriber::<BenchAck>()?;
    let total = args.warmup + args.samples + args.frames;
    let mut child = spawn_child("iox", &cfg.prefix, total)?;
    publisher.wait_for_subscribers(1, Duration::from_secs(10))?;
    let start = Instant::now();
    while acks.publisher_count() < 1 {
        anyhow::ensure!(
            start.elapsed() < Duration::from_secs(10),
            "no ack publisher"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut send = |seq: u64| -> anyhow::Result<Instant> {
        let mut t0 = Instant::now();
        publisher
            .publish_with(seq, |buf| {
                // The "renderer": the frame's pixels, written into shared memory.
                buf.copy_from_slice(&frames[(seq % frames.len() as u64) as usize]);
                t0 = Instant::now();
                Ok::<(), std::convert::Infallible>(())
            })
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(t0)
    };
    let wait_ack = |seq: u64| -> anyhow::Result<()> {
        let mut attempt = 0;
        loop {
            if let Some(a) = acks.receive()? {
                anyhow::ensure!(a.sequence == seq, "ack {} for frame {seq}", a.sequence);
                return Ok(());
            }
            backoff(&mut attempt);
        }
    };
    let mut rtt = Vec::with_capacity(args.samples as usize);
    for seq in 0..args.warmup + args.samples {
        let t0 = send(seq)?;
        wait_ack(seq)?;
        if seq >= args.warmup {
            rtt.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    let first = args.warmup + args.samples;
    let t = Instant::now();
    let (mut sent, mut acked) = (first, first);
    while acked < total {
        if sent < total && sent - acked < args.window {
            send(sent)?;
            sent += 1;
        } else {
            wait_ack(acked)?;
            acked += 1;
        }
    }
    let elapsed = t.elapsed();
    anyhow::ensure!(child.wait()?.success(), "iceoryx2 subscriber failed");
    Ok(summary(rtt, args.frames, elapsed, args.window))
}

fn bench_uds(args: &Args, frames: &[Vec<u8>]) -> anyhow::Result<serde_json::Value> {
    let path = std::env::temp_dir().join(format!("us_bench_ipc_{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let total = args.warmup + args.samples + args.frames;
    let mut child = spawn_child("uds", path.to_str().unwrap(), total)?;
    let (mut s, _) = listener.accept()?;
    std::fs::remove_file(&path)?;
    s.set_nonblocking(true)?;
    let mut header = [0u8; UDS_HEADER];
    let mut send = |s: &mut UnixStream, seq: u64| -> anyhow::Result<Instant> {
        // The frame is already rendered in the publisher's own buffer; the
        // socket copies it into the kernel and out again into the subscriber's.
        let frame = &frames[(seq % frames.len() as u64) as usize];
        let t0 = Instant::now();
        header[..8].copy_from_slice(&seq.to_le_bytes());
        header[8..].copy_from_slice(&(IMAGE_LEN as u32).to_le_bytes());
        write_all_spin(s, &header)?;
        write_all_spin(s, frame)?;
        Ok(t0)
    };
    let wait_ack = |s: &mut UnixStream, seq: u64| -> anyhow::Result<()> {
        let mut a = [0u8; 8];
        read_exact_spin(s, &mut a)?;
        let got = u64::from_le_bytes(a);
        anyhow::ensure!(got == seq, "ack {got} for frame {seq}");
        Ok(())
    };
    let mut rtt = Vec::with_capacity(args.samples as usize);
    for seq in 0..args.warmup + args.samples {
        let t0 = send(&mut s, seq)?;
        wait_ack(&mut s, seq)?;
        if seq >= args.warmup {
            rtt.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    let first = args.warmup + args.samples;
    let t = Instant::now();
    let (mut sent, mut acked) = (first, first);
    while acked < total {
        if sent < total && sent - acked < args.window {
            send(&mut s, sent)?;
            sent += 1;
        } else {
            wait_ack(&mut s, acked)?;
            acked += 1;
        }
    }
    let elapsed = t.elapsed();
    anyhow::ensure!(child.wait()?.success(), "socket subscriber failed");
    Ok(summary(rtt, args.frames, elapsed, args.window))
}

fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.samples > 0 && args.frames > 0,
        "--samples and --frames must be > 0"
    );
    anyhow::ensure!(
        args.window >= 1 && args.window < SUBSCRIBER_BUFFER as u64,
        "--window must be in [1, {}) so no frame overflows the subscriber buffer",
        SUBSCRIBER_BUFFER
    );
    let frames = reference_frames();
    // Latency on a shared machine is only meaningful next to its load.
    let loadavg = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let iox = bench_iox(args, &frames)?;
    let uds = bench_uds(args, &frames)?;
    let r = |a: &serde_json::Value, b: &serde_json::Value, k: &str, f: &str| {
        a[k][f].as_f64().unwrap() / b[k][f].as_f64().unwrap()
    };
    let out = json!({
        "bench": "ipc_image",
        "image_bytes": IMAGE_LEN,
        "setup": "publisher and subscriber in separate processes; both poll (spin, then sched_yield); \
                  round trip = image one way + 8-byte ack back",
        "profile": if cfg!(debug_assertions) { "dev" } else { "release" },
        "cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        "loadavg_1min_at_start": loadavg.split_whitespace().next().and_then(|v| v.parse::<f64>().ok()),
        "iceoryx2": iox,
        "uds": uds,
        "ratio": {
            "round_trip_p50_uds_over_iceoryx2": r(&uds, &iox, "round_trip_us", "p50"),
            "round_trip_p99_uds_over_iceoryx2": r(&uds, &iox, "round_trip_us", "p99"),
            "throughput_iceoryx2_over_uds": r(&iox, &uds, "throughput", "frames_per_s"),
        },
    });
    if !args.json {
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    eprintln!("{}", serde_json::to_string_pretty(&out)?);
    let note = format!(
        "224x224 mono8 image topic, publisher and subscriber processes, round trip = image + 8-byte ack; \
         baseline: the same bytes copied through a Unix-domain socket in the same run; load {}",
        out["loadavg_1min_at_start"]
    );
    let fig = |name: &str, k: &str, f: &str, unit: &str, ratio: f64| {
        json!({
            "name": name,
            "value": iox[k][f],
            "unit": unit,
            "baseline": {"name": "unix_domain_socket", "value": uds[k][f], "unit": unit},
            "ratio": ratio,
            "note": note,
        })
    };
    let figs = json!([
        fig(
            "ipc_image_round_trip_p50",
            "round_trip_us",
            "p50",
            "us",
            r(&uds, &iox, "round_trip_us", "p50")
        ),
        fig(
            "ipc_image_round_trip_p99",
            "round_trip_us",
            "p99",
            "us",
            r(&uds, &iox, "round_trip_us", "p99")
        ),
        fig(
            "ipc_image_throughput",
            "throughput",
            "frames_per_s",
            "frames/s",
            r(&iox, &uds, "throughput", "frames_per_s")
        ),
        fig(
            "ipc_image_throughput_mb",
            "throughput",
            "mb_per_s",
            "MB/s",
            r(&iox, &uds, "throughput", "mb_per_s")
        ),
    ]);
    println!("{figs}");
    Ok(())
}
