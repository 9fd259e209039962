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
//!   ([`PublisherPort::wait_for_subscribers`]).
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
//!
//! The files, one idea each: `error` (what fails), `config` (names and
//! domains), `cleanup` (dead nodes), `node` ([`IpcNode`] and the services it
//! opens, all with the QoS above), `port` (what the image and the topic
//! publishers share), `image` (the image topic) and `topic` (the fixed-size
//! message topics); `messages` holds the layouts.

mod cleanup;
mod config;
mod error;
mod image;
pub mod messages;
mod node;
mod port;
mod topic;

pub use cleanup::{cleanup_stale_nodes, CleanupReport, DeadNode};
pub use config::IpcConfig;
pub use error::{IpcError, PublishError};
pub use image::{ImagePublisher, ImageSample, ImageSubscriber, Published};
pub use messages::{
    checksum, synthetic_checksum, synthetic_image, ActionMsg, ImageHeader, JointStateMsg,
    ProbePoseMsg, QualityMsg, TopicMessage, WrenchMsg, IMAGE_LEN, JOINTS,
};
pub use node::IpcNode;
pub use port::{PublisherPort, SubscriberPort};
pub use topic::{TopicPublisher, TopicSubscriber};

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
