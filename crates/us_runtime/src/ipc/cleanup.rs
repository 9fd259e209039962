//! Removing what processes killed with SIGKILL left behind (nodes, ports,
//! shared memory), found by iceoryx2's node monitoring.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::error::iox_err;
use super::{IpcConfig, IpcError};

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
/// else holds). Called by [`IpcNode::open`](super::IpcNode::open) before it creates its own node.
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
