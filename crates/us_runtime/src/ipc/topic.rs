//! The fixed-size message topics: one service per [`TopicMessage`] type,
//! each message written into a loaned sample and copied out on receipt.

use core::ops::Deref;

use super::error::iox_err;
use super::port::{PublisherPort, SubscriberPort};
use super::{IpcError, TopicMessage};

/// Publishes a fixed-size message type on its topic.
pub struct TopicPublisher<T: TopicMessage> {
    pub(super) port: PublisherPort<T, ()>,
}

/// The port's own methods (name, subscribers, connections) are the topic publisher's.
impl<T: TopicMessage> Deref for TopicPublisher<T> {
    type Target = PublisherPort<T, ()>;

    fn deref(&self) -> &Self::Target {
        &self.port
    }
}

impl<T: TopicMessage> TopicPublisher<T> {
    /// Writes `msg` into a loaned sample and sends it; returns the number of receivers.
    pub fn publish(&self, msg: T) -> Result<usize, IpcError> {
        let sample = self
            .port
            .publisher
            .loan_uninit()
            .map_err(|e| iox_err("loan", &self.port.name, e))?;
        sample
            .write_payload(msg)
            .send()
            .map_err(|e| iox_err("send", &self.port.name, e))
    }
}

/// Receives a fixed-size message type from its topic.
pub struct TopicSubscriber<T: TopicMessage> {
    pub(super) port: SubscriberPort<T, ()>,
}

/// The port's own methods (name, publishers, waiting for them) are the topic subscriber's.
impl<T: TopicMessage> Deref for TopicSubscriber<T> {
    type Target = SubscriberPort<T, ()>;

    fn deref(&self) -> &Self::Target {
        &self.port
    }
}

impl<T: TopicMessage> TopicSubscriber<T> {
    /// The oldest queued message, copied out (they are a few dozen bytes); never blocks.
    pub fn receive(&self) -> Result<Option<T>, IpcError> {
        Ok(self
            .port
            .subscriber
            .receive()
            .map_err(|e| iox_err("receive", &self.port.name, e))?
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
