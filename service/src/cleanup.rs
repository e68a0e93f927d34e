//! Removal of what dead iceoryx2 peers left behind.

use iceoryx2::node::{DeadNodeView, NodeState};
use iceoryx2::prelude::*;
use std::time::Duration;

/// Removes the resources of every dead node under `node`'s configuration (a SIGKILLed client or an
/// earlier service instance) and returns how many were cleaned.
pub fn remove_dead_nodes(node: &Node<ipc::Service>) -> u64 {
    DeadNodes::find(node.config()).remove()
}

/// The nodes found dead at one moment, to be cleaned later. A node found dead has sent every request it
/// ever will, so a server that takes in what is queued between [`DeadNodes::find`] and
/// [`DeadNodes::remove`] serves a request a client sent just before it died (the cleanup would discard it
/// with the client's connection).
pub struct DeadNodes(Vec<DeadNodeView<ipc::Service>>);

impl DeadNodes {
    /// The nodes under `config` (a node's iceoryx2 configuration) that are dead now.
    pub fn find(config: &iceoryx2::config::Config) -> Self {
        let mut dead = Vec::new();
        let listed = Node::<ipc::Service>::list(config, |state| {
            if let NodeState::Dead(view) = state {
                dead.push(view);
            }
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            tracing::debug!(error = ?e, "could not list the iceoryx2 nodes");
        }
        Self(dead)
    }

    /// Whether none was found.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Removes their resources; returns how many were cleaned.
    pub fn remove(self) -> u64 {
        let (mut cleaned, mut failed) = (0u64, 0u64);
        for view in self.0 {
            match view.blocking_remove_stale_resources(Duration::ZERO) {
                Ok(()) => cleaned += 1,
                Err(_) => failed += 1,
            }
        }
        if cleaned > 0 {
            tracing::info!(cleaned, "removed stale iceoryx2 resources of dead nodes");
        }
        if failed > 0 {
            tracing::warn!(failed, "could not clean up some dead iceoryx2 nodes");
        }
        cleaned
    }
}
