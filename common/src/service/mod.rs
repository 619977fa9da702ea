//! The iceoryx2 channels of the design (tuples, weights, affordance maps, and the announcement of
//! the learner's shared replay slots), with the pitfalls of shared/docs/iceoryx2.md handled
//! here once:
//! - QoS (ports, nodes, buffers) is set in code from the actor count, never from a config file that
//!   is searched relative to the working directory;
//! - every service name carries the run's prefix, so parallel runs and tests never meet;
//! - a sender never drops a tuple: `send()` reaching no subscriber is retried (a new subscriber
//!   attaches only inside its `receive()`), a full subscriber queue is waited on, and a blocked send
//!   gives up periodically so dead nodes can be cleaned up;
//! - iceoryx2's node signal handler is off; [`crate::shutdown::Shutdown`] is the one stop flag;
//! - /dev/shm free space is checked before anything is mapped (running out is a SIGBUS later).

mod affordance;
mod shm;
mod slots;
mod tuples;
mod weights;

pub use affordance::{affordance_error, AffordanceClient, AffordanceRequest, AffordanceResponse, MapReply, MAX_FRAME_BYTES, MAX_MAP_BYTES};
pub use shm::{check_shm, shm_required_bytes};
pub use slots::{ArenaInfo, ArenaPublisher, ArenaSubscriber, SlotPool, RING, SLOT_BYTES};
pub use tuples::{idle, SendStats, TupleReceiver, TupleSender};
pub use weights::{WeightsHeader, WeightsPublisher, WeightsSubscriber};

use crate::config::TransportConfig;
use anyhow::Result;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

pub type Ipc = ipc::Service;

/// How often a long-lived process removes the resources of crashed peers (a dead subscriber can
/// otherwise block publishers for ever).
pub const CLEANUP_PERIOD: Duration = Duration::from_secs(1);

/// One process's handle on the run's services.
pub struct Services {
    node: Node<Ipc>,
    prefix: String,
    actors: usize,
    cfg: TransportConfig,
    last_cleanup: Instant,
}

impl Services {
    /// Open the node of one process. `actors` sizes the QoS of every service; all processes of a run
    /// must pass the same value (opening with other limits fails with a clear error).
    pub fn new(process: &str, prefix: &str, actors: usize, cfg: &TransportConfig) -> Result<Self> {
        check_shm(&cfg.shm_dir, shm_required_bytes(actors, cfg))?;
        let name = NodeName::new(process).map_err(|e| anyhow::anyhow!("bad node name {process:?}: {e:?}"))?;
        // An explicit config: iceoryx2 would otherwise search the working directory for a file
        // (and warn when there is none); every limit that matters is set per service below.
        let ice_cfg = iceoryx2::config::Config::default();
        let node = NodeBuilder::new()
            .name(&name)
            .config(&ice_cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| anyhow::anyhow!("cannot create the iceoryx2 node {process:?}: {e:?}"))?;
        let _ = node.try_cleanup_dead_nodes();
        Ok(Self { node, prefix: prefix.to_owned(), actors, cfg: cfg.clone(), last_cleanup: Instant::now() })
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn service_name(&self, channel: &str) -> Result<ServiceName> {
        let s = format!("lsi/{}/{channel}", self.prefix);
        ServiceName::new(&s).map_err(|e| anyhow::anyhow!("bad service name {s:?}: {e:?}"))
    }

    /// Ports a service must allow: dead actors keep their slot until cleanup, so 2N + spares.
    fn max_ports(&self) -> usize {
        2 * self.actors + 4
    }

    /// Nodes: N actors (twice, for restarts before cleanup), the learner, the annotator, tools.
    fn max_nodes(&self) -> usize {
        2 * self.actors + 8
    }

    /// Remove the resources of dead nodes, at most once per [`CLEANUP_PERIOD`].
    pub fn maybe_cleanup(&mut self) {
        if self.last_cleanup.elapsed() >= CLEANUP_PERIOD {
            let _ = self.node.try_cleanup_dead_nodes();
            self.last_cleanup = Instant::now();
        }
    }

    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }
}

pub(crate) fn ice<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("{what}: {e:?}")
}

/// Context helper for iceoryx2 results, whose errors are Debug-only.
pub(crate) trait IceResult<T> {
    fn ice(self, what: &str) -> Result<T>;
}
impl<T, E: std::fmt::Debug> IceResult<T> for std::result::Result<T, E> {
    fn ice(self, what: &str) -> Result<T> {
        self.map_err(ice(what))
    }
}

#[cfg(test)]
mod tests;
