//! Removal of what dead iceoryx2 peers left behind.

use iceoryx2::prelude::*;

/// Removes the resources of every dead node under `node`'s configuration (a SIGKILLed client or an
/// earlier service instance) and returns how many were cleaned.
pub fn remove_dead_nodes(node: &Node<ipc::Service>) -> u64 {
    let state = node.try_cleanup_dead_nodes();
    if state.cleanups > 0 {
        tracing::info!(cleaned = state.cleanups, "removed stale iceoryx2 resources of dead nodes");
    }
    if state.failed_cleanups > 0 {
        tracing::warn!(failed = state.failed_cleanups, "could not clean up some dead iceoryx2 nodes");
    }
    state.cleanups
}
