//! Zero-copy sensor IPC over iceoryx2 publish-subscribe services.
//!
//! Every topic of a session is one iceoryx2 service named
//! `<prefix>/<topic>` (e.g. `us/run42/image`), so a viewer, a logger or a
//! Python subscriber in another process attaches without the publisher
//! knowing. The image is rendered straight into a loaned shared-memory
//! sample ([`ImagePublisher::publish_with`]); subscribers read it in place.
//!
//! Quality of service, identical for every port so any process may create
//! the service first:
//! - Subscribers have bounded buffers with *safe overflow*: a full buffer
//!   drops its oldest sample, so the publisher never waits for a slow, stuck
//!   or killed subscriber (sensor data is only worth its newest value).
//! - The publisher's data segment is sized statically for the worst case
//!   (all subscribers full and borrowing), so a loan never fails at run time.
//! - A history of one sample lets a late subscriber start from the latest
//!   value (handed over at the publisher's next send or
//!   `update_connections`); a subscriber that needs *every* sample must
//!   connect before the first one is sent
//!   ([`ImagePublisher::wait_for_subscribers`]).
//!
//! A process killed with SIGKILL leaves its node, ports and shared memory
//! behind; [`IpcNode::open`] first runs [`cleanup_stale_nodes`], which finds
//! dead nodes by iceoryx2's node monitoring and removes their resources.
//!
//! iceoryx2 also scans for dead nodes whenever a node is created; running the
//! scan ourselves first is what lets [`IpcNode::cleanup_report`] say what was
//! removed.
//!
//! Ports use the `ipc::Service` flavour, which takes no locks on the hot path
//! and is not meant to be shared between threads: open one [`IpcNode`] per
//! thread and keep its ports there.

pub mod messages;

use core::time::Duration;
use std::time::Instant;

use iceoryx2::node::NodeView;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

pub use messages::{
    checksum, synthetic_checksum, synthetic_image, ActionMsg, ImageHeader, JointStateMsg,
    ProbePoseMsg, QualityMsg, TopicMessage, WrenchMsg, IMAGE_LEN, JOINTS,
};
use us_core::types::IMAGE_SIZE;

/// Topic (last service-name segment) of the B-mode image.
pub const IMAGE_TOPIC: &str = "image";

/// Samples a subscriber queues before the oldest is dropped: 3.2 s of images at 10 Hz
/// sim time, which lets a logger absorb the bursts of a sim running ~10x faster than
/// real time (about 14 MB of shared memory for the image topic's 8 subscribers).
pub const SUBSCRIBER_BUFFER: usize = 32;
/// Samples a subscriber may hold (borrow) at the same time.
pub const SUBSCRIBER_MAX_BORROWED: usize = 2;
/// Samples a publisher keeps for late subscribers.
pub const HISTORY: usize = 1;
/// Subscribers per topic: sim-side consumers (policy, logger) plus viewers.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Publishers per topic: the sim and, e.g., a replay tool.
pub const MAX_PUBLISHERS: usize = 2;
/// Nodes that may open one topic.
pub const MAX_NODES: usize = 16;
/// Samples a publisher may hold loaned at once (one being rendered, one spare).
pub const PUBLISHER_MAX_LOANED: usize = 2;

/// Port factory of the image service: `[u8]` pixels behind an [`ImageHeader`].
type ImageFactory = PubSubFactory<ipc::Service, [u8], ImageHeader>;

/// Failure of the IPC layer; each variant says what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// A prefix, domain or topic that cannot form an iceoryx2 name.
    #[error("invalid IPC name {name:?}: {reason}")]
    InvalidName {
        /// The offending name.
        name: String,
        /// What is wrong and what is expected.
        reason: String,
    },
    /// An iceoryx2 call failed.
    #[error("iceoryx2 {operation} failed for {target}: {detail}")]
    Iceoryx {
        /// What was attempted, e.g. `service open`.
        operation: &'static str,
        /// The service or node it concerned.
        target: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A received or to-be-sent message violates its contract.
    #[error("invalid message: {0}")]
    InvalidMessage(String),
    /// Waiting for a counterpart port timed out.
    #[error("timed out after {waited:?} waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: String,
        /// How long.
        waited: Duration,
    },
}

fn iox_err(operation: &'static str, target: &str, e: impl core::fmt::Debug) -> IpcError {
    IpcError::Iceoryx {
        operation,
        target: target.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Where the topics of a session live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcConfig {
    /// Service-name prefix, e.g. `us/<session>`; topics become `<prefix>/<topic>`.
    pub prefix: String,
    /// Optional iceoryx2 domain (the file prefix of all its resources): nodes
    /// in different domains never see each other, not even in `Node::list`.
    /// `None` uses iceoryx2's global configuration (`iox2_`).
    pub domain: Option<String>,
}

impl IpcConfig {
    /// A config with the given service prefix in the default domain.
    pub fn new(prefix: impl Into<String>) -> Self {
        Self {
            prefix: prefix.into(),
            domain: None,
        }
    }

    /// Same config in an isolated iceoryx2 domain.
    pub fn with_domain(mut self, domain: impl Into<String>) -> Self {
        self.domain = Some(domain.into());
        self
    }

    /// Full service name of `topic`; fails on an empty or malformed prefix or topic.
    pub fn service_name(&self, topic: &str) -> Result<String, IpcError> {
        validate_segments(&self.prefix, "prefix")?;
        validate_segments(topic, "topic")?;
        let name = format!("{}/{}", self.prefix, topic);
        ServiceName::new(&name).map_err(|e| IpcError::InvalidName {
            name: name.clone(),
            reason: format!("not a valid iceoryx2 service name ({e:?})"),
        })?;
        Ok(name)
    }

    /// The iceoryx2 configuration of this config's domain.
    pub fn iceoryx_config(&self) -> Result<Config, IpcError> {
        quiet_iceoryx_logs();
        let mut config = Config::global_config().clone();
        if let Some(domain) = &self.domain {
            let ok = !domain.is_empty()
                && domain
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            let file_name = FileName::new(domain.as_bytes()).ok().filter(|_| ok);
            config.global.prefix = file_name.ok_or_else(|| IpcError::InvalidName {
                name: domain.clone(),
                reason: "an iceoryx2 domain must be a non-empty file name of ASCII letters, \
                         digits, '_' or '-'"
                    .into(),
            })?;
        }
        Ok(config)
    }
}

/// iceoryx2 logs warnings (e.g. "no config file") to stderr by default;
/// the runtime's output is its own, so only errors are shown unless
/// `IOX2_LOG_LEVEL` asks for more.
fn quiet_iceoryx_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// Prefixes and topics are `/`-separated segments of letters, digits, `_`, `-`, `.`.
fn validate_segments(s: &str, what: &str) -> Result<(), IpcError> {
    let bad = |reason: &str| IpcError::InvalidName {
        name: s.to_string(),
        reason: format!("{what} {reason}"),
    };
    if s.is_empty() {
        return Err(bad("is empty; expected e.g. \"us/session1\""));
    }
    for seg in s.split('/') {
        if seg.is_empty() {
            return Err(bad(
                "has an empty segment (leading, trailing or double '/')",
            ));
        }
        if !seg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
        {
            return Err(bad(&format!(
                "segment {seg:?} may only hold ASCII letters, digits, '_', '-' or '.'"
            )));
        }
    }
    Ok(())
}

/// A dead node found by [`cleanup_stale_nodes`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DeadNode {
    /// Process id the node belonged to, when its details were readable.
    pub pid: Option<i32>,
    /// Node name (may be empty).
    pub name: String,
    /// `None` when its resources were removed, else why not.
    pub error: Option<String>,
}

/// What [`cleanup_stale_nodes`] found and did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Nodes of live processes (including this one's).
    pub alive: usize,
    /// Dead nodes, cleaned or not.
    pub dead: Vec<DeadNode>,
    /// Nodes whose state could not be read (permissions, corruption).
    pub inaccessible: usize,
}

impl CleanupReport {
    /// Dead nodes whose resources were removed.
    pub fn removed(&self) -> impl Iterator<Item = &DeadNode> {
        self.dead.iter().filter(|d| d.error.is_none())
    }
}

/// Finds every node of dead processes in the domain and removes its stale
/// resources (node files, its ports in every service, and services nobody
/// else holds). Called by [`IpcNode::open`] before it creates its own node.
pub fn cleanup_stale_nodes(config: &IpcConfig) -> Result<CleanupReport, IpcError> {
    let iox = config.iceoryx_config()?;
    let mut report = CleanupReport::default();
    Node::<ipc::Service>::list(&iox, |state| {
        match state {
            NodeState::Alive(_) => report.alive += 1,
            NodeState::Dead(view) => {
                let (pid, name) = match view.details() {
                    Some(d) => (Some(d.process_id().value()), d.name().as_str().to_string()),
                    None => (None, String::new()),
                };
                let error = match view.try_remove_stale_resources() {
                    // Someone else got there first: the resources are gone either way.
                    Ok(()) | Err(iceoryx2::node::NodeCleanupFailure::ResourcesAlreadyCleanedUp) => {
                        None
                    }
                    Err(e) => Some(format!("{e:?}")),
                };
                report.dead.push(DeadNode { pid, name, error });
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => report.inaccessible += 1,
        }
        CallbackProgression::Continue
    })
    .map_err(|e| iox_err("node list", "dead-node cleanup", e))?;
    Ok(report)
}

/// One process's (or thread's) membership in the session's IPC: an iceoryx2
/// node plus the names of the session's topics.
pub struct IpcNode {
    node: Node<ipc::Service>,
    config: IpcConfig,
    cleanup: CleanupReport,
}

impl IpcNode {
    /// Cleans stale nodes, then creates a node named `name` (for `iox2 node list`).
    pub fn open(config: &IpcConfig, name: &str) -> Result<Self, IpcError> {
        // Validate the prefix before touching any shared state.
        config.service_name(IMAGE_TOPIC)?;
        let cleanup = cleanup_stale_nodes(config)?;
        let node_name = NodeName::new(name).map_err(|e| IpcError::InvalidName {
            name: name.to_string(),
            reason: format!("not a valid iceoryx2 node name ({e:?})"),
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config.iceoryx_config()?)
            // The runtime handles SIGINT/SIGTERM itself; iceoryx2 must not swallow them.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| iox_err("node create", name, e))?;
        Ok(Self {
            node,
            config: config.clone(),
            cleanup,
        })
    }

    /// The config the node was opened with.
    pub fn config(&self) -> &IpcConfig {
        &self.config
    }

    /// What the stale-node cleanup at open found.
    pub fn cleanup_report(&self) -> &CleanupReport {
        &self.cleanup
    }

    fn service_name(&self, topic: &str) -> Result<(String, ServiceName), IpcError> {
        let name = self.config.service_name(topic)?;
        let sn = ServiceName::new(&name).map_err(|e| iox_err("service name", &name, e))?;
        Ok((name, sn))
    }

    fn image_service(&self) -> Result<(String, ImageFactory), IpcError> {
        let (name, sn) = self.service_name(IMAGE_TOPIC)?;
        let factory = self
            .node
            .service_builder(&sn)
            .publish_subscribe::<[u8]>()
            .user_header::<ImageHeader>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(SUBSCRIBER_MAX_BORROWED)
            .history_size(HISTORY)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(MAX_PUBLISHERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| iox_err("service open", &name, e))?;
        Ok((name, factory))
    }

    fn typed_service<T: TopicMessage>(
        &self,
    ) -> Result<(String, PubSubFactory<ipc::Service, T, ()>), IpcError> {
        let (name, sn) = self.service_name(T::TOPIC)?;
        let factory = self
            .node
            .service_builder(&sn)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(SUBSCRIBER_MAX_BORROWED)
            .history_size(HISTORY)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_publishers(MAX_PUBLISHERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| iox_err("service open", &name, e))?;
        Ok((name, factory))
    }

    /// A publisher of 224x224 images on `<prefix>/image`.
    pub fn image_publisher(&self) -> Result<ImagePublisher, IpcError> {
        let (name, factory) = self.image_service()?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(IMAGE_LEN)
            // Images never grow: a fixed segment keeps loans allocation-free.
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(PUBLISHER_MAX_LOANED)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| iox_err("publisher create", &name, e))?;
        Ok(ImagePublisher {
            name,
            factory,
            publisher,
            sequence: 0,
        })
    }

    /// A subscriber of `<prefix>/image`.
    pub fn image_subscriber(&self) -> Result<ImageSubscriber, IpcError> {
        let (name, factory) = self.image_service()?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| iox_err("subscriber create", &name, e))?;
        Ok(ImageSubscriber {
            name,
            factory,
            subscriber,
        })
    }

    /// A publisher of the fixed-size message `T` on `<prefix>/<T::TOPIC>`.
    pub fn publisher<T: TopicMessage>(&self) -> Result<TopicPublisher<T>, IpcError> {
        let (name, factory) = self.typed_service::<T>()?;
        let publisher = factory
            .publisher_builder()
            .max_loaned_samples(PUBLISHER_MAX_LOANED)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| iox_err("publisher create", &name, e))?;
        Ok(TopicPublisher {
            name,
            factory,
            publisher,
        })
    }

    /// A subscriber of `<prefix>/<T::TOPIC>`.
    pub fn subscriber<T: TopicMessage>(&self) -> Result<TopicSubscriber<T>, IpcError> {
        let (name, factory) = self.typed_service::<T>()?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| iox_err("subscriber create", &name, e))?;
        Ok(TopicSubscriber {
            name,
            factory,
            subscriber,
        })
    }
}

/// Polls `count()` until it reaches `n` or `timeout` passes.
fn wait_for_count(
    what: String,
    n: usize,
    timeout: Duration,
    count: impl Fn() -> usize,
) -> Result<(), IpcError> {
    let start = Instant::now();
    while count() < n {
        if start.elapsed() > timeout {
            return Err(IpcError::Timeout {
                what,
                waited: timeout,
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}

/// What one publish did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Published {
    /// Sequence number the sample carried.
    pub sequence: u64,
    /// Subscribers it was delivered to (a full buffer dropped its oldest sample instead of blocking).
    pub delivered: usize,
}

/// Failure of [`ImagePublisher::publish_with`]: the renderer's or the IPC's.
#[derive(Debug, thiserror::Error)]
pub enum PublishError<E> {
    /// The render callback failed; nothing was sent.
    #[error("render into the loaned image failed: {0}")]
    Render(E),
    /// Loan or send failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// Publishes images rendered in place into shared memory.
pub struct ImagePublisher {
    name: String,
    factory: ImageFactory,
    publisher: Publisher<ipc::Service, [u8], ImageHeader>,
    sequence: u64,
}

impl ImagePublisher {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Sequence number the next image will carry.
    pub fn next_sequence(&self) -> u64 {
        self.sequence
    }

    /// Subscribers currently registered with the service (dead ones until cleaned).
    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Blocks until at least `n` subscribers are registered, so none misses the first image.
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<(), IpcError> {
        wait_for_count(
            format!("{n} subscriber(s) on {}", self.name),
            n,
            timeout,
            || self.subscriber_count(),
        )
    }

    /// Connects subscribers that joined since the last send and hands them
    /// the history; `send` does this implicitly, so call it only to serve a
    /// late subscriber before the next frame.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher
            .update_connections()
            .map_err(|e| iox_err("update connections", &self.name, e))
    }

    /// Loans a 224x224 sample, lets `render` write the pixels in place, and
    /// sends it with a header of `time_ns` and the next sequence number.
    ///
    /// The sample is zeroed before `render` sees it: that makes the `&mut
    /// [u8]` sound over freshly loaned memory and means a renderer that skips
    /// pixels never leaks an older frame; it costs one 50 kB memset. If
    /// `render` fails the loan is returned unsent and the sequence is not used.
    pub fn publish_with<E>(
        &mut self,
        time_ns: u64,
        render: impl FnOnce(&mut [u8]) -> Result<(), E>,
    ) -> Result<Published, PublishError<E>> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(IMAGE_LEN)
            .map_err(|e| iox_err("loan", &self.name, e))?;
        *sample.user_header_mut() = ImageHeader {
            time_ns,
            sequence: self.sequence,
            width: IMAGE_SIZE as u32,
            height: IMAGE_SIZE as u32,
        };
        for px in sample.payload_mut() {
            px.write(0);
        }
        // SAFETY: every element was initialised by the loop above.
        let mut sample = unsafe { sample.assume_init() };
        render(sample.payload_mut()).map_err(PublishError::Render)?;
        let delivered = sample.send().map_err(|e| iox_err("send", &self.name, e))?;
        let sequence = self.sequence;
        self.sequence += 1;
        Ok(Published {
            sequence,
            delivered,
        })
    }

    /// Publishes a copy of an existing image (replay, tests); prefer [`Self::publish_with`].
    pub fn publish_copy(&mut self, time_ns: u64, image: &[u8]) -> Result<Published, IpcError> {
        if image.len() != IMAGE_LEN {
            return Err(IpcError::InvalidMessage(format!(
                "image has {} bytes, expected {IMAGE_LEN} ({IMAGE_SIZE}x{IMAGE_SIZE})",
                image.len()
            )));
        }
        self.publish_with(time_ns, |buf| {
            buf.copy_from_slice(image);
            Ok::<(), IpcError>(())
        })
        .map_err(|e| match e {
            PublishError::Render(e) | PublishError::Ipc(e) => e,
        })
    }
}

/// A received image, still in shared memory; dropping it returns the sample.
pub struct ImageSample {
    sample: Sample<ipc::Service, [u8], ImageHeader>,
}

impl ImageSample {
    /// Time, sequence and size of the frame.
    pub fn header(&self) -> &ImageHeader {
        self.sample.user_header()
    }

    /// The 224x224 pixels, row 0 at the transducer face.
    pub fn pixels(&self) -> &[u8] {
        self.sample.payload()
    }
}

/// Receives images published on `<prefix>/image`.
pub struct ImageSubscriber {
    name: String,
    factory: ImageFactory,
    subscriber: Subscriber<ipc::Service, [u8], ImageHeader>,
}

impl ImageSubscriber {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Publishers currently registered with the service.
    pub fn publisher_count(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    /// Blocks until at least `n` publishers are registered.
    pub fn wait_for_publishers(&self, n: usize, timeout: Duration) -> Result<(), IpcError> {
        wait_for_count(
            format!("{n} publisher(s) on {}", self.name),
            n,
            timeout,
            || self.publisher_count(),
        )
    }

    /// The oldest queued image, if any; never blocks. A frame whose header
    /// or length is not 224x224 is an error (a foreign or corrupt publisher).
    pub fn receive(&self) -> Result<Option<ImageSample>, IpcError> {
        let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| iox_err("receive", &self.name, e))?
        else {
            return Ok(None);
        };
        let h = *sample.user_header();
        if h.width as usize != IMAGE_SIZE
            || h.height as usize != IMAGE_SIZE
            || sample.payload().len() != IMAGE_LEN
        {
            return Err(IpcError::InvalidMessage(format!(
                "image {} on {} is {}x{} with {} bytes, expected {IMAGE_SIZE}x{IMAGE_SIZE} with \
                 {IMAGE_LEN} bytes",
                h.sequence,
                self.name,
                h.width,
                h.height,
                sample.payload().len()
            )));
        }
        Ok(Some(ImageSample { sample }))
    }

    /// Waits (polling every `poll`) for the next image until `timeout`; `None` on timeout.
    pub fn receive_timeout(
        &self,
        timeout: Duration,
        poll: Duration,
    ) -> Result<Option<ImageSample>, IpcError> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.receive()? {
                return Ok(Some(s));
            }
            if start.elapsed() >= timeout {
                return Ok(None);
            }
            std::thread::sleep(poll);
        }
    }
}

/// Publishes a fixed-size message type on its topic.
pub struct TopicPublisher<T: TopicMessage> {
    name: String,
    factory: PubSubFactory<ipc::Service, T, ()>,
    publisher: Publisher<ipc::Service, T, ()>,
}

impl<T: TopicMessage> TopicPublisher<T> {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Subscribers currently registered with the service.
    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Blocks until at least `n` subscribers are registered.
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<(), IpcError> {
        wait_for_count(
            format!("{n} subscriber(s) on {}", self.name),
            n,
            timeout,
            || self.subscriber_count(),
        )
    }

    /// Connects late subscribers and hands them the history (`publish` does this implicitly).
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher
            .update_connections()
            .map_err(|e| iox_err("update connections", &self.name, e))
    }

    /// Writes `msg` into a loaned sample and sends it; returns the number of receivers.
    pub fn publish(&self, msg: T) -> Result<usize, IpcError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| iox_err("loan", &self.name, e))?;
        sample
            .write_payload(msg)
            .send()
            .map_err(|e| iox_err("send", &self.name, e))
    }
}

/// Receives a fixed-size message type from its topic.
pub struct TopicSubscriber<T: TopicMessage> {
    name: String,
    factory: PubSubFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
}

impl<T: TopicMessage> TopicSubscriber<T> {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Publishers currently registered with the service.
    pub fn publisher_count(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }

    /// The oldest queued message, copied out (they are a few dozen bytes); never blocks.
    pub fn receive(&self) -> Result<Option<T>, IpcError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(|e| iox_err("receive", &self.name, e))?
            .map(|s| *s.payload()))
    }

    /// Drains the queue and returns the newest message, if any.
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut last = None;
        while let Some(m) = self.receive()? {
            last = Some(m);
        }
        Ok(last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn service_names_derive_from_the_prefix() {
        let c = IpcConfig::new("us/run-1");
        assert_eq!(c.service_name("image").unwrap(), "us/run-1/image");
        assert_eq!(c.service_name(WrenchMsg::TOPIC).unwrap(), "us/run-1/wrench");
    }

    #[test]
    fn malformed_names_are_rejected_with_reason() {
        for bad in ["", "/us", "us/", "us//x", "us/a b"] {
            let err = IpcConfig::new(bad).service_name("image").unwrap_err();
            assert!(err.to_string().contains("prefix"), "{bad:?}: {err}");
        }
        let err = IpcConfig::new("us")
            .with_domain("a/b")
            .iceoryx_config()
            .unwrap_err();
        assert!(err.to_string().contains("domain"), "{err}");
    }

    #[test]
    fn domain_sets_the_iceoryx_file_prefix() {
        let c = IpcConfig::new("us").with_domain("us_test_dom");
        assert_eq!(
            c.iceoryx_config().unwrap().global.prefix.to_string(),
            "us_test_dom"
        );
    }
}
