//! The transport under every role: iceoryx2 publish-subscribe services with slice payloads
//! written in place into loaned shared memory, each paired with an event service; waiting
//! in a WaitSet with a deadline; a count of every message and byte sent, per service.
//!
//! Generic over the iceoryx2 service type: `ipc::Service` between processes,
//! `local::Service` between the threads of one process — the roles do not know which.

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

/// Messages and bytes sent on one service.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommRow {
    pub service: String,
    pub from: String,
    pub to: String,
    pub messages: u64,
    pub header_bytes: u64,
    pub payload_bytes: u64,
}

/// Everything one role sent, keyed by service name.
#[derive(Debug, Clone, Default)]
pub struct CommLog(Rc<RefCell<BTreeMap<String, CommRow>>>);

impl CommLog {
    fn add(&self, service: &str, from: &str, to: &str, header: usize, payload: usize) {
        let mut map = self.0.borrow_mut();
        // Looked up by reference: the key is allocated once, not on every send.
        if !map.contains_key(service) {
            let row = CommRow {
                service: service.into(),
                from: from.into(),
                to: to.into(),
                ..CommRow::default()
            };
            map.insert(service.to_string(), row);
        }
        let Some(row) = map.get_mut(service) else {
            return;
        };
        row.messages += 1;
        row.header_bytes += header as u64;
        row.payload_bytes += payload as u64;
    }

    pub fn rows(&self) -> Vec<CommRow> {
        self.0.borrow().values().cloned().collect()
    }
}

/// The iceoryx2 config of a run: every file under the run's prefix.
fn run_config(run: RunId) -> Result<Config, TransportError> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(run.shm_prefix().as_bytes()).map_err(setup_error(run, "the prefix"))?;
    // Dead nodes are removed only by an explicit census (the BS's watch, the launcher's
    // sweep), never as a side effect of a node being created or dropped or a service being
    // opened. Otherwise the first peer to exit after a SIGKILL removes the dead node, and
    // the peers still watching for it never see it die.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    Ok(config)
}

/// The nodes of a run, by name (`?pid` for unnamed ones).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Census {
    pub alive: Vec<String>,
    /// Dead nodes found, whose stale resources were removed.
    pub dead: Vec<String>,
}

/// Lists the nodes of run `run` and cleans up the dead ones.
pub fn census<S: Service>(run: RunId) -> Result<Census, TransportError> {
    census_of::<S>(run, true)
}

/// Lists the nodes of run `run`; with `clean`, removes the dead ones' stale resources (then
/// the next census no longer lists them).
fn census_of<S: Service>(run: RunId, clean: bool) -> Result<Census, TransportError> {
    let config = run_config(run)?;
    let mut out = Census::default();
    let label = |d: &Option<iceoryx2::node::NodeDetails>| match d {
        Some(d) if !d.name().as_str().is_empty() => {
            format!("{} (pid {})", d.name().as_str(), d.process_id().value())
        }
        Some(d) => format!("pid {}", d.process_id().value()),
        None => "a node".to_string(),
    };
    Node::<S>::list(&config, |state| {
        match state {
            NodeState::Alive(v) => out.alive.push(label(v.details())),
            NodeState::Dead(v) => {
                let name = label(v.details());
                if clean {
                    let _ = v.try_remove_stale_resources();
                }
                out.dead.push(name);
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(setup_error(run, "listing nodes"))?;
    Ok(out)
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

/// One role's connection to the run: its iceoryx2 node, the run id and its send counts.
pub struct Wire<S: Service> {
    node: Node<S>,
    run: RunId,
    comm: CommLog,
    shutdown: Shutdown,
    watch: RefCell<Watch>,
    last_census: Cell<Instant>,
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
        })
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
        if self.last_census.get().elapsed() < CENSUS_EVERY {
            return Ok(());
        }
        self.last_census.set(Instant::now());
        let dead: Vec<String> = census_of::<S>(self.run, clean)
            .map(|c| c.dead)
            .unwrap_or_default()
            .into_iter()
            .filter(|d| {
                names.is_none_or(|ns| ns.iter().any(|n| d.starts_with(&format!("{n} (pid "))))
            })
            .collect();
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
        P: Debug + Copy + Default + ZeroCopySend + 'static,
        H: Debug + Copy + Default + ZeroCopySend,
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
    /// `to` label its rows in the communication counts.
    pub fn outbox<P, H>(
        &self,
        endpoint: &Endpoint,
        max_len: usize,
        from: &str,
        to: &str,
    ) -> Result<Outbox<S, P, H>, TransportError>
    where
        P: Debug + Copy + Default + ZeroCopySend + 'static,
        H: Debug + Copy + Default + ZeroCopySend,
    {
        let name = endpoint.name.as_str();
        let factory = self.pubsub::<P, H>(name, endpoint.shape)?;
        let publisher = factory
            .publisher_builder()
            // One fixed segment: a receiver maps it when it connects, so a message stays
            // readable after its sender has gone (a growing segment is mapped lazily and a
            // sender that exits right after sending loses the message).
            .initial_max_slice_len(max_len.max(1))
            .allocation_strategy(AllocationStrategy::Static)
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
        })
    }

    /// A receiver on `name`.
    pub fn inbox<P, H>(&self, endpoint: &Endpoint) -> Result<Inbox<S, P, H>, TransportError>
    where
        P: Debug + Copy + Default + ZeroCopySend + 'static,
        H: Debug + Copy + Default + ZeroCopySend,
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
        Ok(Inbox {
            name: name.into(),
            subscriber,
            listener,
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

/// Sends on one service and notifies its event.
pub struct Outbox<S: Service, P, H>
where
    P: Debug + Copy + Default + ZeroCopySend + 'static,
    H: Debug + Copy + Default + ZeroCopySend,
{
    name: String,
    from: String,
    to: String,
    factory: PubSubFactory<S, [P], H>,
    publisher: Publisher<S, [P], H>,
    notifier: Notifier<S>,
    comm: CommLog,
}

impl<S: Service, P, H> Outbox<S, P, H>
where
    P: Debug + Copy + Default + ZeroCopySend + 'static,
    H: Debug + Copy + Default + ZeroCopySend,
{
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Sends `header` with the concatenation of `parts` as payload, written straight into
    /// the loaned shared memory.
    pub fn send(&self, header: H, parts: &[&[P]]) -> Result<(), TransportError> {
        let len: usize = parts.iter().map(|p| p.len()).sum();
        let mut sample = self
            .publisher
            .loan_slice(len)
            .map_err(|e| service_error(&self.name, e))?;
        *sample.user_header_mut() = header;
        let payload = sample.payload_mut();
        let mut at = 0;
        for part in parts {
            payload[at..at + part.len()].copy_from_slice(part);
            at += part.len();
        }
        sample.send().map_err(|e| service_error(&self.name, e))?;
        self.notifier
            .notify()
            .map_err(|e| service_error(&self.name, e))?;
        self.comm.add(
            &self.name,
            &self.from,
            &self.to,
            std::mem::size_of::<H>(),
            len * std::mem::size_of::<P>(),
        );
        Ok(())
    }

    /// Subscribers connected to this service now.
    pub fn subscribers(&self) -> usize {
        self.factory.dynamic_config().number_of_subscribers()
    }
}

/// Receives from one service; its listener is what a WaitSet waits on.
pub struct Inbox<S: Service, P, H>
where
    P: Debug + Copy + Default + ZeroCopySend + 'static,
    H: Debug + Copy + Default + ZeroCopySend,
{
    name: String,
    subscriber: Subscriber<S, [P], H>,
    listener: Listener<S>,
}

impl<S: Service, P, H> Inbox<S, P, H>
where
    P: Debug + Copy + Default + ZeroCopySend + 'static,
    H: Debug + Copy + Default + ZeroCopySend,
{
    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn listener(&self) -> &Listener<S> {
        &self.listener
    }

    /// Connects to the service's current publishers now (mapping their memory), so that a
    /// message they send is readable even if they exit before it is read.
    pub fn connect(&self) -> Result<(), TransportError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.subscriber
            .update_connections()
            .map_err(|e| service_error(&self.name, e))
    }

    /// The oldest unread message, if any.
    pub fn try_recv(&self) -> Result<Option<Sample<S, [P], H>>, TransportError> {
        self.subscriber
            .receive()
            .map_err(|e| service_error(&self.name, e))
    }
}

/// What a role waits with: its waitset and attached listeners, its wire (for the
/// shutdown flag and the census) and how long a peer may be silent.
pub struct Waiter<'w, S: Service> {
    pub waitset: &'w WaitSet<S>,
    pub listeners: &'w [&'w Listener<S>],
    pub wire: &'w Wire<S>,
    pub timeout: Duration,
}

// By hand: a derive would ask `S: Copy`, but only references are copied.
impl<S: Service> Clone for Waiter<'_, S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S: Service> Copy for Waiter<'_, S> {}

impl<S: Service> Waiter<'_, S> {
    /// [`wait_for`] with this waiter's waitset, listeners, wire and timeout.
    pub fn wait<T, E: From<TransportError>>(
        &self,
        what: impl Fn() -> String,
        poll: impl FnMut() -> Result<Option<T>, E>,
    ) -> Result<T, E> {
        wait_for(
            self.waitset,
            self.listeners,
            self.wire,
            self.timeout,
            what,
            poll,
        )
    }
}

/// Waits in `waitset` (with `listeners` attached) until `poll` yields something, the
/// deadline passes, or a stop is requested. `poll` runs first and after every wake-up; every
/// listener is drained on each wake-up, so a message sent while `poll` ran wakes the next
/// wait at once. The stop request and the peers watched are `wire`'s ([`Wire::watch`]).
/// `poll` fails with the caller's own error type; the wait's own failures (timeout, stop, a
/// dead watched peer, the WaitSet) become that type too.
pub fn wait_for<S: Service, T, E: From<TransportError>>(
    waitset: &WaitSet<S>,
    listeners: &[&Listener<S>],
    wire: &Wire<S>,
    timeout: Duration,
    what: impl Fn() -> String,
    mut poll: impl FnMut() -> Result<Option<T>, E>,
) -> Result<T, E> {
    let start = Instant::now();
    let shutdown = wire.shutdown();
    loop {
        if let Some(v) = poll()? {
            return Ok(v);
        }
        wire.check_peers()?;
        if shutdown.requested() {
            return Err(TransportError::Stopped.into());
        }
        let waited = start.elapsed();
        if waited >= timeout {
            return Err(TransportError::Timeout {
                what: what(),
                waited,
            }
            .into());
        }
        let slice = (timeout - waited).min(WAIT_SLICE);
        let result = waitset
            .wait_and_process_once_with_timeout(
                |_| {
                    for l in listeners {
                        // Drain: the data is in the subscribers, the events only wake us.
                        let _ = l.try_wait(|_| {});
                    }
                    CallbackProgression::Stop
                },
                slice,
            )
            .map_err(|e| {
                E::from(service_error(
                    &format!("waitset, waiting for {}", what()),
                    e,
                ))
            })?;
        match result {
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => {
                shutdown.request();
                return Err(TransportError::Stopped.into());
            }
            WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => {}
        }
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

/// Attaches every listener to the waitset; keep the guards alive while waiting.
pub fn attach<'w, 'a, S: Transport>(
    waitset: &'w WaitSet<S>,
    listeners: &[&'a Listener<S>],
) -> Result<Vec<WaitSetGuard<'w, 'a, S>>, TransportError> {
    listeners
        .iter()
        .map(|l| S::attach_one(waitset, l).map_err(|e| service_error("waitset, attaching", e)))
        .collect()
}

pub use iceoryx2::service::{ipc::Service as Ipc, local::Service as Local};
pub use iceoryx2::waitset::WaitSetRunResult;

/// Waits (checking every few milliseconds; only while a cluster starts) until `outbox` has a
/// subscriber, so that a hello is not sent into the void.
pub fn await_subscriber<S: Service, P, H>(
    outbox: &Outbox<S, P, H>,
    shutdown: &Shutdown,
    timeout: Duration,
) -> Result<(), TransportError>
where
    P: Debug + Copy + Default + ZeroCopySend + 'static,
    H: Debug + Copy + Default + ZeroCopySend,
{
    let start = Instant::now();
    while outbox.subscribers() == 0 {
        if shutdown.requested() {
            return Err(TransportError::Stopped);
        }
        if start.elapsed() >= timeout {
            return Err(TransportError::Timeout {
                what: format!("a subscriber on `{}`", outbox.name()),
                waited: start.elapsed(),
            });
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}
