//! The transport under every role: iceoryx2 publish-subscribe services with slice payloads
//! written in place into loaned shared memory, each paired with an event service; waiting
//! in a WaitSet with a deadline; a count of every message and byte sent, per service.
//!
//! Generic over the iceoryx2 service type: `ipc::Service` between processes,
//! `local::Service` between the threads of one process — the roles do not know which.
//!
//! Here: the errors, the stop flag, a role's [`Wire`] (its node, the services it opens);
//! `mailbox`: the [`Outbox`] and [`Inbox`] of one service; `wait`: waiting in a WaitSet
//! with a deadline; `census`: the run's nodes, alive and dead; `comm`: the send counts;
//! `relay` (the `zenoh` feature): a role's services carried to other hosts, each message
//! as the bytes of `envelope`.

mod census;
mod comm;
pub mod envelope;
mod link;
mod mailbox;
#[cfg(feature = "zenoh")]
pub mod relay;
#[cfg(not(feature = "zenoh"))]
#[path = "relay_off.rs"]
pub mod relay;
mod wait;

pub use census::{Census, census, nodes};
use census::{census_of, run_config};
pub use comm::{CommLog, CommRow};
pub use envelope::Plain;
pub use mailbox::{Inbox, Outbox};
pub use relay::{Link, Relay, RelaySpec};
pub use wait::{Waiter, attach, await_subscriber, wait_for};

pub use iceoryx2::service::{ipc::Service as Ipc, local::Service as Local};
pub use iceoryx2::waitset::WaitSetRunResult;

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::fmt::Debug;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
pub use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
pub use iceoryx2::sample::Sample;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::waitset::WaitSetAttachmentError;
use serde::{Deserialize, Serialize};

use crate::ids::RunId;
use crate::wire::{Endpoint, Shape};

/// Capacities every service is created and opened with, so that whichever side comes first
/// creates it with the same settings.
const MAX_PUBLISHERS: usize = 4;
const MAX_NODES: usize = 64;
const MAX_NOTIFIERS: usize = 8;
const MAX_LISTENERS: usize = 8;
/// Longest single wait inside a deadline: a stop request is noticed within this.
const WAIT_SLICE: Duration = Duration::from_millis(200);
/// How often a wait looks at the run's nodes for dead peers ([`Watch`]).
const CENSUS_EVERY: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// Setting up iceoryx2 (`what`: the prefix, the node, a waitset …) failed; `source` is
    /// iceoryx2's own typed error.
    #[error("cannot set up iceoryx2 for run {run}: {what}: {source}")]
    Setup {
        run: RunId,
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An iceoryx2 operation on a service failed; `source` is iceoryx2's own typed error.
    #[error("service `{service}`: {source}")]
    Service {
        service: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("waited {waited:?} for {what} and nothing came")]
    Timeout { what: String, waited: Duration },
    #[error("stopped by request")]
    Stopped,
    #[error("peers died without closing their connection: {peers}")]
    PeerDied { peers: String },
    /// The cross-host link cannot be set up as asked (an endpoint, a credentials file, a
    /// build without it): starting again would fail again.
    #[error("cross-host link: {what}")]
    RelaySetup { what: String },
    /// The cross-host link failed (`what`: opening it, a send …); `source` is Zenoh's error
    /// (shown by the error's chain).
    #[error("cross-host link: {what}")]
    Relay {
        what: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

fn setup_error<E: std::error::Error + Send + Sync + 'static>(
    run: RunId,
    what: impl Into<String>,
) -> impl FnOnce(E) -> TransportError {
    let what = what.into();
    move |e| TransportError::Setup {
        run,
        what,
        source: Box::new(e),
    }
}

fn service_error(
    service: &str,
    e: impl std::error::Error + Send + Sync + 'static,
) -> TransportError {
    TransportError::Service {
        service: service.into(),
        source: Box::new(e),
    }
}

/// A stop request shared by the roles of one process (Ctrl-C, or the in-process launcher).
#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<AtomicBool>);

impl Shutdown {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Which of the run's peers every wait of a [`Wire`] watches for death (a SIGKILL or a
/// crash leaves its node behind, dead). A dead watched peer fails the wait with
/// [`TransportError::PeerDied`] within about a second, instead of after the wait's timeout.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Watch {
    /// None (the launcher, which supervises its children itself).
    #[default]
    Nothing,
    /// Every node of the run; the dead ones' stale resources are removed. The role that
    /// holds the cluster together (the BS) watches this way.
    Everyone,
    /// The nodes of these names, left as they are for the role that cleans up.
    Named(Vec<String>),
}

/// One role's connection to the run: its iceoryx2 node, the run id and its send counts;
/// with a relay, its presence on the cross-host link.
pub struct Wire<S: Service> {
    node: Node<S>,
    run: RunId,
    comm: CommLog,
    shutdown: Shutdown,
    watch: RefCell<Watch>,
    last_census: Cell<Instant>,
    remote: Option<relay::Remote>,
}

impl<S: Service> Wire<S> {
    /// Opens a node whose shared-memory files all start with the run's prefix.
    pub fn open(run: RunId, shutdown: Shutdown) -> Result<Self, TransportError> {
        Self::open_as(run, "", shutdown)
    }

    /// Opens a node named `name` (its role: what a peer's [`Self::check_peers`] reports).
    pub fn open_as(run: RunId, name: &str, shutdown: Shutdown) -> Result<Self, TransportError> {
        let config = run_config(run)?;
        let name = NodeName::new(name).map_err(setup_error(run, format!("node name {name}")))?;
        let node = NodeBuilder::new()
            .config(&config)
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<S>()
            .map_err(setup_error(run, "the node"))?;
        Ok(Self {
            node,
            run,
            comm: CommLog::default(),
            shutdown,
            watch: RefCell::new(Watch::Nothing),
            last_census: Cell::new(Instant::now()),
            remote: None,
        })
    }

    /// Opens a node named `name` ([`Self::open_as`]); with a `relay`, its services cross
    /// hosts: what it sends goes out over the link, what it receives comes in from it, and
    /// its waits watch the run's peers on the link ([`relay`]). A relayed wire is meant for
    /// the in-process service type (`Local`), so that the process's own services are its
    /// role's alone.
    pub fn open_relayed(
        run: RunId,
        name: &str,
        shutdown: Shutdown,
        relay: Option<&Arc<Relay>>,
    ) -> Result<Self, TransportError> {
        let mut wire = Self::open_as(run, name, shutdown)?;
        if let Some(relay) = relay {
            wire.remote = Some(relay::Remote::join(relay, run, name)?);
        }
        Ok(wire)
    }

    /// Sets which peers this wire's waits watch for death.
    pub fn watch(&self, watch: Watch) {
        *self.watch.borrow_mut() = watch;
    }

    /// Fails, naming them, if watched peers died; looks at most once per second. A dead node
    /// is listed as `name (pid N)`; with [`Watch::Everyone`] its stale resources are removed,
    /// so that each is reported once.
    pub fn check_peers(&self) -> Result<(), TransportError> {
        let watch = self.watch.borrow();
        let (clean, names) = match &*watch {
            Watch::Nothing => return Ok(()),
            Watch::Everyone => (true, None),
            Watch::Named(names) => (false, Some(names)),
        };
        let watched = |d: &str| {
            names.is_none_or(|ns| ns.iter().any(|n| d.starts_with(&format!("{n} (pid "))))
        };
        let dead: Vec<String> = if let Some(remote) = &self.remote {
            // The link's watch is pushed, not listed: nothing to rate-limit.
            remote.take_dead(watched)
        } else {
            if self.last_census.get().elapsed() < CENSUS_EVERY {
                return Ok(());
            }
            self.last_census.set(Instant::now());
            census_of::<S>(self.run, clean)
                .map(|c| c.dead)
                .unwrap_or_default()
                .into_iter()
                .filter(|d| watched(d))
                .collect()
        };
        if dead.is_empty() {
            Ok(())
        } else {
            Err(TransportError::PeerDied {
                peers: dead.join(", "),
            })
        }
    }

    pub fn run(&self) -> RunId {
        self.run
    }

    pub fn comm(&self) -> &CommLog {
        &self.comm
    }

    pub fn shutdown(&self) -> &Shutdown {
        &self.shutdown
    }

    fn pubsub<P, H>(
        &self,
        name: &str,
        shape: Shape,
    ) -> Result<PubSubFactory<S, [P], H>, TransportError>
    where
        P: Debug + Plain + ZeroCopySend,
        H: Debug + Plain + ZeroCopySend,
    {
        let service_name: ServiceName = name.try_into().map_err(|e| service_error(name, e))?;
        self.node
            .service_builder(&service_name)
            .publish_subscribe::<[P]>()
            .user_header::<H>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(shape.subscribers)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(shape.depth)
            .history_size(0)
            .open_or_create()
            .map_err(|e| service_error(name, e))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<S>, TransportError> {
        let event_name = crate::wire::names::event(name);
        let service_name: ServiceName = event_name
            .as_str()
            .try_into()
            .map_err(|e| service_error(&event_name, e))?;
        self.node
            .service_builder(&service_name)
            .event()
            .max_notifiers(MAX_NOTIFIERS)
            .max_listeners(MAX_LISTENERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| service_error(&event_name, e))
    }

    /// A sender on `name` whose messages carry up to `max_len` payload values; `from` and
    /// `to` label its rows in the communication counts. With a relay, it sends over the
    /// cross-host link.
    pub fn outbox<P, H>(
        &self,
        endpoint: &Endpoint,
        max_len: usize,
        from: &str,
        to: &str,
    ) -> Result<Outbox<S, P, H>, TransportError>
    where
        P: Debug + Plain + ZeroCopySend,
        H: Debug + Plain + ZeroCopySend,
    {
        // One fixed segment: a receiver maps it when it connects, so a message stays
        // readable after its sender has gone (a growing segment is mapped lazily and a
        // sender that exits right after sending loses the message).
        let mut outbox =
            self.outbox_with(endpoint, max_len, AllocationStrategy::Static, from, to)?;
        if let Some(remote) = &self.remote {
            outbox.remote = Some(remote.sender(&endpoint.name)?);
        }
        Ok(outbox)
    }

    /// A local sender on `name` whose segment grows with its messages: the relay's, which
    /// lives as long as its process, into the inbox of a role of that process.
    #[cfg_attr(not(feature = "zenoh"), allow(dead_code))]
    pub(crate) fn outbox_growing<P, H>(
        &self,
        endpoint: &Endpoint,
        from: &str,
        to: &str,
    ) -> Result<Outbox<S, P, H>, TransportError>
    where
        P: Debug + Plain + ZeroCopySend,
        H: Debug + Plain + ZeroCopySend,
    {
        self.outbox_with(endpoint, 1, AllocationStrategy::PowerOfTwo, from, to)
    }

    fn outbox_with<P, H>(
        &self,
        endpoint: &Endpoint,
        max_len: usize,
        strategy: AllocationStrategy,
        from: &str,
        to: &str,
    ) -> Result<Outbox<S, P, H>, TransportError>
    where
        P: Debug + Plain + ZeroCopySend,
        H: Debug + Plain + ZeroCopySend,
    {
        let name = endpoint.name.as_str();
        let factory = self.pubsub::<P, H>(name, endpoint.shape)?;
        let publisher = factory
            .publisher_builder()
            .initial_max_slice_len(max_len.max(1))
            .allocation_strategy(strategy)
            .create()
            .map_err(|e| service_error(name, e))?;
        let notifier = self
            .event(name)?
            .notifier_builder()
            .create()
            .map_err(|e| service_error(name, e))?;
        Ok(Outbox {
            name: name.into(),
            from: from.into(),
            to: to.into(),
            factory,
            publisher,
            notifier,
            comm: self.comm.clone(),
            remote: None,
        })
    }

    /// A receiver on `name`. With a relay, what arrives for it over the cross-host link.
    pub fn inbox<P, H>(&self, endpoint: &Endpoint) -> Result<Inbox<S, P, H>, TransportError>
    where
        P: Debug + Plain + ZeroCopySend,
        H: Debug + Plain + ZeroCopySend,
    {
        let name = endpoint.name.as_str();
        let factory = self.pubsub::<P, H>(name, endpoint.shape)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(endpoint.shape.depth)
            .create()
            .map_err(|e| service_error(name, e))?;
        let listener = self
            .event(name)?
            .listener_builder()
            .create()
            .map_err(|e| service_error(name, e))?;
        // The local subscriber exists before the relay's sender into it.
        let remote = match &self.remote {
            Some(r) => Some(r.receiver::<P, H>(endpoint)?),
            None => None,
        };
        Ok(Inbox {
            name: name.into(),
            subscriber,
            listener,
            _remote: remote,
        })
    }

    /// A WaitSet for this role's inboxes.
    pub fn waitset(&self) -> Result<WaitSet<S>, TransportError> {
        WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<S>()
            .map_err(setup_error(self.run, "a waitset"))
    }
}

/// The iceoryx2 service types a cluster runs over: both can wake a WaitSet.
pub trait Transport: Service + 'static {
    fn attach_one<'w, 'a>(
        waitset: &'w WaitSet<Self>,
        listener: &'a Listener<Self>,
    ) -> Result<WaitSetGuard<'w, 'a, Self>, WaitSetAttachmentError>;
}

macro_rules! transport {
    ($t:ty) => {
        impl Transport for $t {
            fn attach_one<'w, 'a>(
                waitset: &'w WaitSet<Self>,
                listener: &'a Listener<Self>,
            ) -> Result<WaitSetGuard<'w, 'a, Self>, WaitSetAttachmentError> {
                waitset.attach_notification(listener)
            }
        }
    };
}
transport!(iceoryx2::service::ipc::Service);
transport!(iceoryx2::service::local::Service);
