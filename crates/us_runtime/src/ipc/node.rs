//! A process's (or thread's) node and the ports it opens on the session's services.

use core::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use super::error::iox_err;
use super::image::ImageFactory;
use super::port::{with_qos, PublisherPort, SubscriberPort};
use super::{
    cleanup_stale_nodes, CleanupReport, ImageHeader, ImagePublisher, ImageSubscriber, IpcConfig,
    IpcError, TopicMessage, TopicPublisher, TopicSubscriber, IMAGE_LEN, IMAGE_TOPIC,
    PUBLISHER_MAX_LOANED, SUBSCRIBER_BUFFER,
};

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

    /// Sleeps one `cycle` of a polling loop through iceoryx2's own
    /// [`Node::wait`], as its event loops do.
    ///
    /// A signal only cuts the wait short: the node leaves SIGINT and SIGTERM
    /// to the process (`SignalHandlingMode::Disabled`, see [`Self::open`]),
    /// so iceoryx2 never reports a termination request here, and every loop
    /// re-checks its stop flag and deadline on waking, as after a full cycle.
    pub fn wait(&self, cycle: Duration) {
        // Err(Interrupt): woken early by a signal, which the loop's own checks handle.
        let _ = self.node.wait(cycle);
    }

    /// The full name of `topic`, as text (for messages) and as iceoryx2 takes it.
    fn service_name(&self, topic: &str) -> Result<(String, ServiceName), IpcError> {
        let name = self.config.service_name(topic)?;
        let sn = ServiceName::new(&name).map_err(|e| iox_err("service name", &name, e))?;
        Ok((name, sn))
    }

    fn image_service(&self) -> Result<(String, ImageFactory), IpcError> {
        let (name, sn) = self.service_name(IMAGE_TOPIC)?;
        let builder = self
            .node
            .service_builder(&sn)
            .publish_subscribe::<[u8]>()
            .user_header::<ImageHeader>();
        let factory = with_qos(builder)
            .open_or_create()
            .map_err(|e| iox_err("service open", &name, e))?;
        Ok((name, factory))
    }

    fn typed_service<T: TopicMessage>(
        &self,
    ) -> Result<(String, PubSubFactory<ipc::Service, T, ()>), IpcError> {
        let (name, sn) = self.service_name(T::TOPIC)?;
        let builder = self.node.service_builder(&sn).publish_subscribe::<T>();
        let factory = with_qos(builder)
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
            port: PublisherPort {
                name,
                factory,
                publisher,
            },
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
            port: SubscriberPort {
                name,
                factory,
                subscriber,
            },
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
            port: PublisherPort {
                name,
                factory,
                publisher,
            },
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
            port: SubscriberPort {
                name,
                factory,
                subscriber,
            },
        })
    }
}
