//! A thread that looks for dead iceoryx2 nodes, so that the server thread does not. Listing the nodes
//! opens and locks files of every node under the iceoryx2 root (a millisecond or more with a few hundred
//! nodes on the machine), and a server thread doing that answers nobody meanwhile. The watch only reports
//! that a dead node exists; the server thread then finds, takes in what is queued and cleans in that
//! order ([`DeadNodes`]), as before.

use crate::cleanup::DeadNodes;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// How often the watch lists the nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// Not at all: nobody is connected, nobody can die.
    Off,
    /// Every interval: requests are coming or in flight.
    Often,
    /// Every [`SELDOM`] intervals: clients are connected but quiet, and a dead one holds nothing but
    /// its slot.
    Seldom,
}

/// Intervals between two listings at [`Pace::Seldom`].
pub const SELDOM: u32 = 10;

impl Pace {
    /// Intervals between two listings; 0: none.
    fn intervals(self) -> u32 {
        match self {
            Pace::Off => 0,
            Pace::Often => 1,
            Pace::Seldom => SELDOM,
        }
    }
}

/// What the server thread and the watch thread share.
#[derive(Default)]
struct Flags {
    /// [`Pace::intervals`] of the pace set.
    every: AtomicU32,
    /// A dead node was seen since the server last asked.
    dead_seen: AtomicBool,
    stop: AtomicBool,
}

/// The watch thread: lists the nodes every `interval` or more seldom, at the [`Pace`] the server sets.
/// Stopped and joined on drop.
///
/// ```
/// use cofinet_daemon::{DeadNodeWatch, Pace};
/// use std::time::Duration;
/// let config = iceoryx2::config::Config::default();
/// let watch = DeadNodeWatch::start(config, Duration::from_millis(10))?;
/// watch.set_pace(Pace::Often);
/// let _any_dead = watch.take_dead_seen();
/// # Ok::<(), std::io::Error>(())
/// ```
pub struct DeadNodeWatch {
    flags: Arc<Flags>,
    thread: Option<JoinHandle<()>>,
}

impl DeadNodeWatch {
    /// Starts the thread on the nodes of `config` (the service's iceoryx2 configuration), at [`Pace::Off`].
    pub fn start(config: iceoryx2::config::Config, interval: Duration) -> std::io::Result<Self> {
        let flags = Arc::new(Flags::default());
        let shared = flags.clone();
        let thread = std::thread::Builder::new().name("dead-node-watch".into()).spawn(move || {
            lower_priority();
            let mut since = 0u32;
            loop {
                std::thread::park_timeout(interval);
                if shared.stop.load(Ordering::Acquire) {
                    return;
                }
                since = since.saturating_add(1);
                let every = shared.every.load(Ordering::Acquire);
                if every > 0 && since >= every {
                    since = 0;
                    if !DeadNodes::find(&config).is_empty() {
                        shared.dead_seen.store(true, Ordering::Release);
                    }
                }
            }
        })?;
        Ok(Self { flags, thread: Some(thread) })
    }

    /// How often the thread lists the nodes from now on.
    pub fn set_pace(&self, pace: Pace) {
        self.flags.every.store(pace.intervals(), Ordering::Release);
    }

    /// Whether a dead node was seen since the last call.
    pub fn take_dead_seen(&self) -> bool {
        self.flags.dead_seen.swap(false, Ordering::AcqRel)
    }
}

impl Drop for DeadNodeWatch {
    fn drop(&mut self) {
        self.flags.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

/// Housekeeping yields to the request path: this thread's nice value goes up by 10 (Linux; an
/// unprivileged thread may always lower its own priority).
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: plain system calls on this thread's own id.
    unsafe {
        let tid = libc::gettid();
        let now = libc::getpriority(libc::PRIO_PROCESS, tid as libc::id_t);
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, (now + 10).min(19));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::run_as_child;
    use iceoryx2::prelude::*;
    use std::time::Instant;

    const CHILD: &str = "COFINET_DEAD_NODE_WATCH_CHILD";

    fn seen_within(watch: &DeadNodeWatch, limit: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < limit {
            if watch.take_dead_seen() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        false
    }

    /// The test binary runs this test once more as a child (the environment names the prefix), which
    /// creates a node and aborts: its node is left behind dead.
    #[test]
    fn a_dead_node_is_seen_at_the_pace_set() {
        if let Ok(prefix) = std::env::var(CHILD) {
            let config = cofinet_protocol::iox_config(Some(&prefix)).expect("a valid prefix");
            let node = NodeBuilder::new().config(&config).create::<ipc::Service>().expect("a node");
            std::mem::forget(node);
            std::process::abort();
        }
        let prefix = format!("cdw{}x", std::process::id());
        let config = cofinet_protocol::iox_config(Some(&prefix)).expect("a valid prefix");
        let watch = DeadNodeWatch::start(config.clone(), Duration::from_millis(5)).expect("the watch thread");
        let node = NodeBuilder::new().config(&config).create::<ipc::Service>().expect("a live node");
        watch.set_pace(Pace::Often);
        assert!(!seen_within(&watch, Duration::from_millis(100)), "a live node is not dead");

        // Off before the child dies: a listing at Often could otherwise see its node dead first. One that was
        // under way when the pace changed has finished after 50 ms and saw no dead node.
        watch.set_pace(Pace::Off);
        std::thread::sleep(Duration::from_millis(50));
        assert!(!watch.take_dead_seen(), "no dead node before the child");
        let status = run_as_child("dead_node_watch::tests::a_dead_node_is_seen_at_the_pace_set", CHILD, &prefix);
        assert!(!status.success(), "the child aborts");
        assert!(!seen_within(&watch, Duration::from_millis(100)), "at Pace::Off nothing is listed");
        watch.set_pace(Pace::Seldom);
        assert!(seen_within(&watch, Duration::from_secs(5)), "the child's node is dead");
        // The next listing comes SELDOM intervals after that one (half of them, for a loaded machine).
        let start = Instant::now();
        assert!(seen_within(&watch, Duration::from_secs(5)), "and still dead");
        assert!(start.elapsed() >= Duration::from_millis(5) * SELDOM / 2, "seldom: {:?}", start.elapsed());
        watch.set_pace(Pace::Often);
        assert_eq!(crate::remove_dead_nodes(&node), 1, "one dead node, the child's");
        // A listing that ran during the removal may still have seen it.
        std::thread::sleep(Duration::from_millis(100));
        watch.take_dead_seen();
        assert!(!seen_within(&watch, Duration::from_millis(100)), "none left after the cleanup");
    }
}
