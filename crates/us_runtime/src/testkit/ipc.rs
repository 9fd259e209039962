//! `us-testkit ipc-echo` / `ipc-publish`: a subscriber and a publisher of the image topic in
//! their own process, for cross-process tests and for checking a live session by hand. Both
//! print JSON lines on stdout.

use core::time::Duration;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Args;
use serde_json::json;

use crate::ipc::{checksum, synthetic_image, IpcConfig, IpcNode};

/// Sim-time step between synthetic frames: the reference 10 Hz sample rate.
const SYNTHETIC_FRAME_NS: u64 = 100_000_000;

/// Where to find the topics.
#[derive(Debug, Args)]
pub struct TopicArgs {
    /// Service-name prefix; the image topic is `<prefix>/image`.
    #[arg(long)]
    pub prefix: String,
    /// iceoryx2 domain (resource file prefix) to isolate from other sessions.
    #[arg(long)]
    pub domain: Option<String>,
}

impl TopicArgs {
    fn config(&self) -> IpcConfig {
        IpcConfig {
            prefix: self.prefix.clone(),
            domain: self.domain.clone(),
        }
    }
}

/// `ipc-echo`: subscribe to the image topic and print one line per image.
#[derive(Debug, Args)]
pub struct EchoArgs {
    /// Topic location.
    #[command(flatten)]
    pub topic: TopicArgs,
    /// Exit after this many images (default: run until idle or timeout).
    #[arg(long)]
    pub count: Option<u64>,
    /// Fail if no image arrives for this long, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub timeout_s: f64,
    /// Exit successfully once images stop for this long, milliseconds (after the first image).
    #[arg(long)]
    pub idle_exit_ms: Option<u64>,
    /// Sleep this long after each image, milliseconds: a deliberately slow subscriber.
    #[arg(long, default_value_t = 0)]
    pub sleep_ms: u64,
}

/// `ipc-publish`: publish synthetic images of known content.
#[derive(Debug, Args)]
pub struct PublishArgs {
    /// Topic location.
    #[command(flatten)]
    pub topic: TopicArgs,
    /// Number of images.
    #[arg(long)]
    pub count: u64,
    /// Pause between images, milliseconds.
    #[arg(long, default_value_t = 0.0)]
    pub interval_ms: f64,
    /// Wait for this many subscribers before the first image.
    #[arg(long, default_value_t = 0)]
    pub wait_subscribers: usize,
    /// Longest wait for subscribers, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub wait_timeout_s: f64,
    /// Stay alive this long after the last image, seconds (for kill tests).
    #[arg(long, default_value_t = 0.0)]
    pub hold_s: f64,
}

/// `v` in `unit`s (`per_second` of them in a second) as a duration; rejects
/// negative and non-finite values naming the flag.
fn duration(flag: &str, v: f64, unit: &str, per_second: f64) -> anyhow::Result<Duration> {
    if !(v.is_finite() && v >= 0.0) {
        bail!("--{flag} must be a finite number of {unit} >= 0, got {v}");
    }
    Ok(Duration::from_secs_f64(v / per_second))
}

fn seconds(flag: &str, v: f64) -> anyhow::Result<Duration> {
    duration(flag, v, "seconds", 1.0)
}

/// Runs `ipc-echo`.
pub fn echo(args: &EchoArgs) -> anyhow::Result<()> {
    let timeout = seconds("timeout-s", args.timeout_s)?;
    let node = IpcNode::open(&args.topic.config(), "us_ipc_echo")?;
    let sub = node.image_subscriber()?;
    println!(
        "{}",
        json!({"event": "ready", "pid": std::process::id(), "service": sub.service_name(),
               "cleaned_dead_nodes": node.cleanup_report().removed().count()})
    );
    let idle = args.idle_exit_ms.map(Duration::from_millis);
    let mut received = 0u64;
    let mut last = Instant::now();
    while args.count.is_none_or(|n| received < n) {
        let Some(img) = sub.receive()? else {
            let quiet = last.elapsed();
            if received > 0 && idle.is_some_and(|d| quiet >= d) {
                break;
            }
            if quiet >= timeout {
                bail!(
                    "no image on {} for {timeout:?} (received {received})",
                    sub.service_name()
                );
            }
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        let h = img.header();
        println!(
            "{}",
            json!({"sequence": h.sequence, "time_ns": h.time_ns,
                   "checksum": checksum(img.pixels()), "len": img.pixels().len()})
        );
        drop(img);
        received += 1;
        if args.sleep_ms > 0 {
            std::thread::sleep(Duration::from_millis(args.sleep_ms));
        }
        last = Instant::now();
    }
    println!("{}", json!({"event": "done", "received": received}));
    Ok(())
}

/// Runs `ipc-publish`.
pub fn publish(args: &PublishArgs) -> anyhow::Result<()> {
    let interval = duration("interval-ms", args.interval_ms, "milliseconds", 1e3)?;
    let wait = seconds("wait-timeout-s", args.wait_timeout_s)?;
    let hold = seconds("hold-s", args.hold_s)?;
    let node = IpcNode::open(&args.topic.config(), "us_ipc_publish")?;
    let mut publisher = node.image_publisher()?;
    println!(
        "{}",
        json!({"event": "ready", "pid": std::process::id(), "service": publisher.service_name(),
               "cleaned_dead_nodes": node.cleanup_report().removed().count()})
    );
    publisher
        .wait_for_subscribers(args.wait_subscribers, wait)
        .context("ipc-publish --wait-subscribers")?;
    for _ in 0..args.count {
        let seq = publisher.next_sequence();
        let mut sum = 0;
        let p = publisher.publish_with(seq * SYNTHETIC_FRAME_NS, |buf| {
            synthetic_image(seq, buf);
            sum = checksum(buf);
            Ok::<(), std::convert::Infallible>(())
        })?;
        println!(
            "{}",
            json!({"sequence": p.sequence, "checksum": sum, "delivered": p.delivered})
        );
        if !interval.is_zero() {
            std::thread::sleep(interval);
        }
    }
    println!("{}", json!({"event": "done", "published": args.count}));
    std::thread::sleep(hold);
    Ok(())
}
