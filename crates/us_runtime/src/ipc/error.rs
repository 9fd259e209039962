//! What can fail in the IPC layer, in words that name the service concerned.

use core::time::Duration;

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

/// An iceoryx2 failure of `operation` on `target` (a service or node name).
pub(super) fn iox_err(operation: &'static str, target: &str, e: impl core::fmt::Debug) -> IpcError {
    IpcError::Iceoryx {
        operation,
        target: target.to_string(),
        detail: format!("{e:?}"),
    }
}

/// Failure of [`ImagePublisher::publish_with`](super::ImagePublisher::publish_with): the renderer's or the IPC's.
#[derive(Debug, thiserror::Error)]
pub enum PublishError<E> {
    /// The render callback failed; nothing was sent.
    #[error("render into the loaned image failed: {0}")]
    Render(E),
    /// Loan or send failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}
