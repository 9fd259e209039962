//! What every port of a session shares: one quality of service, and each
//! side's own methods (name, the other side's count, waiting for it; a
//! publisher also connects late subscribers), written once for the image and
//! the topic ports.

use core::fmt::Debug;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use super::error::iox_err;
use super::{
    IpcError, HISTORY, MAX_NODES, MAX_PUBLISHERS, MAX_SUBSCRIBERS, SUBSCRIBER_BUFFER,
    SUBSCRIBER_MAX_BORROWED,
};

/// The session's quality of service on a service builder: one place, so that
/// every service is opened with the same settings and any process may create it.
pub(super) fn with_qos<P, H>(
    builder: PubSubBuilder<P, H, ipc::Service>,
) -> PubSubBuilder<P, H, ipc::Service>
where
    P: Debug + IceoryxSend + ?Sized,
    H: Debug + ZeroCopySend,
{
    builder
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .subscriber_max_borrowed_samples(SUBSCRIBER_MAX_BORROWED)
        .history_size(HISTORY)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
}

/// Polls `count()` until it reaches `n` or `timeout` passes.
pub(super) fn wait_for_count(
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

/// A publisher port with its service: what [`ImagePublisher`](super::ImagePublisher)
/// and [`TopicPublisher`](super::TopicPublisher) both are, whose methods they
/// offer through `Deref` (each adds only how it loans, writes and sends).
pub struct PublisherPort<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> {
    pub(super) name: String,
    pub(super) factory: PubSubFactory<ipc::Service, P, H>,
    pub(super) publisher: Publisher<ipc::Service, P, H>,
}

impl<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> PublisherPort<P, H> {
    /// Full service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Subscribers currently registered with the service (dead ones until cleaned).
    pub fn subscriber_count(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }

    /// Blocks until at least `n` subscribers are registered, so none misses the first sample.
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<(), IpcError> {
        wait_for_count(
            format!("{n} subscriber(s) on {}", self.name),
            n,
            timeout,
            || self.subscriber_count(),
        )
    }

    /// Connects subscribers that joined since the last send and hands them
    /// the history; a send does this implicitly, so call it only to serve a
    /// late subscriber before the next sample.
    pub fn update_connections(&self) -> Result<(), IpcError> {
        self.publisher
            .update_connections()
            .map_err(|e| iox_err("update connections", &self.name, e))
    }
}

/// A subscriber port with its service: what [`ImageSubscriber`](super::ImageSubscriber)
/// and [`TopicSubscriber`](super::TopicSubscriber) both are, whose methods they
/// offer through `Deref` (each adds only how it reads a sample).
pub struct SubscriberPort<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> {
    pub(super) name: String,
    pub(super) factory: PubSubFactory<ipc::Service, P, H>,
    pub(super) subscriber: Subscriber<ipc::Service, P, H>,
}

impl<P: Debug + IceoryxSend + ?Sized + 'static, H: Debug + ZeroCopySend> SubscriberPort<P, H> {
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
}
