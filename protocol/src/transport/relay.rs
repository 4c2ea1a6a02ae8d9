//! The relay: a role's services carried to the roles of other hosts over Zenoh.
//!
//! A role process started with `--listen` or `--connect` runs its library code over the
//! in-process transport of its own process (`Local`, as `--in-process` does), and its
//! [`Wire`] holds a [`Relay`]:
//! - what the role sends ([`Outbox::send`]) goes out as one Zenoh `put` on the service's
//!   name (`armarl/<run>/…`, already a Zenoh key), reliable and blocking when the link is
//!   congested, so that nothing is dropped: the bytes are the header's and the payload's,
//!   behind a 24-byte envelope that says how they are laid out ([`super::envelope`]);
//! - what the role receives ([`Wire::inbox`]) comes in through a Zenoh subscriber on the
//!   same key, whose callback hands the bytes to the relay's thread; that thread checks the
//!   envelope and publishes header and payload into the role's own inbox, whose event wakes
//!   the role's WaitSet. Nothing polls: the thread blocks on its channel, the role on its
//!   WaitSet. The role then checks what it read as on one host (`wire::validate`);
//! - liveness: every wire declares a Zenoh liveliness token
//!   `armarl/<run>/alive/<node>/<host>/<pid>` and watches the run's others. A token that
//!   goes without its owner first declaring `armarl/<run>/closing/…` (a clean end does)
//!   is a peer that died — its process killed, or its link cut past the Zenoh lease — and
//!   [`Wire::check_peers`] reports it as it reports a dead node on one host.
//!
//! One process of the cluster listens ([`Link::Listen`]: a Zenoh router — the launcher
//! with a hosts file, or whichever role a user starts with `--listen`); every other
//! connects to it ([`Link::Connect`]: a Zenoh client). With credentials, the router
//! admits only clients that prove a user and password of its dictionary (Zenoh's
//! user/password authentication); a client without them is refused at the handshake and
//! never sees a message.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::sync::atomic::{AtomicU64, AtomicUsize};
use std::sync::{Condvar, Mutex, mpsc};

use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use super::envelope::{self, Plain};
pub use super::link::{CONNECT_TIMEOUT, Link, RelaySpec};
use super::*;

/// How long a wire that ends cleanly waits to see its `closing` token go out.
const CLOSING_ECHO: Duration = Duration::from_secs(2);

/// A user and password from a credentials file.
#[derive(Clone, PartialEq, Eq)]
struct Credentials {
    user: String,
    password: String,
}

impl std::fmt::Debug for Credentials {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Credentials {{ user: {:?}, password: (hidden) }}",
            self.user
        )
    }
}

fn relay_error(
    what: impl Into<String>,
) -> impl FnOnce(Box<dyn std::error::Error + Send + Sync>) -> TransportError {
    let what = what.into();
    move |source| TransportError::Relay { what, source }
}

/// The first `user:password` line of `path` (blank lines and `#` comments skipped).
fn credentials(path: &Path) -> Result<Credentials, TransportError> {
    let bad = |why: String| TransportError::RelaySetup {
        what: format!("credentials file {}: {why}", path.display()),
    };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let (n, line) = text
        .lines()
        .enumerate()
        .map(|(n, l)| (n + 1, l.trim()))
        .find(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .ok_or_else(|| bad("no `user:password` line".into()))?;
    match line.split_once(':') {
        Some((user, password)) if !user.is_empty() && !password.is_empty() => Ok(Credentials {
            user: user.into(),
            password: password.into(),
        }),
        _ => Err(bad(format!(
            "line {n} is not `user:password` with both parts non-empty"
        ))),
    }
}

/// The Zenoh config of `spec`: no scouting (the endpoints are given), a router or a client.
fn zenoh_config(spec: &RelaySpec) -> Result<zenoh::Config, TransportError> {
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| TransportError::RelaySetup {
                what: format!("Zenoh config `{key}` = {value}: {e}"),
            })
    };
    let json = |s: &str| serde_json::to_string(s).expect("a string serialises");
    set("scouting/multicast/enabled", "false".into())?;
    match &spec.link {
        Link::Listen(e) => {
            set("mode", json("router"))?;
            set("listen/endpoints", format!("[{}]", json(e)))?;
        }
        Link::Connect(e) => {
            set("mode", json("client"))?;
            set("connect/endpoints", format!("[{}]", json(e)))?;
            set(
                "connect/timeout_ms",
                spec.connect_timeout.as_millis().to_string(),
            )?;
        }
    }
    if let Some(path) = &spec.credentials {
        let creds = credentials(path)?;
        match &spec.link {
            Link::Listen(_) => set(
                "transport/auth/usrpwd/dictionary_file",
                json(&path.display().to_string()),
            )?,
            Link::Connect(_) => {
                set("transport/auth/usrpwd/user", json(&creds.user))?;
                set("transport/auth/usrpwd/password", json(&creds.password))?;
            }
        }
    }
    Ok(c)
}

/// Opens, in the relay's thread, the local sender into one inbox.
type MakeDelivery =
    Box<dyn FnOnce(&Wire<Local>) -> Result<Box<dyn Deliver>, TransportError> + Send>;

/// What the relay's thread is asked to do.
enum Command {
    /// Open a local sender into the inbox `slot` stands for, in run `run`.
    Open {
        slot: usize,
        run: RunId,
        make: MakeDelivery,
    },
    /// Bytes received for `slot`.
    Data {
        slot: usize,
        bytes: Vec<u8>,
    },
    /// The inbox of `slot` was dropped.
    Close {
        slot: usize,
    },
    Stop,
}

/// Publishes a received message's header and payload into one local inbox.
trait Deliver {
    fn deliver(&self, bytes: &[u8]) -> Result<(), TransportError>;
}

struct Delivery<P: Plain + Debug + ZeroCopySend, H: Plain + Debug + ZeroCopySend> {
    outbox: Outbox<Local, P, H>,
}

impl<P: Plain + Debug + ZeroCopySend, H: Plain + Debug + ZeroCopySend> Deliver for Delivery<P, H> {
    fn deliver(&self, bytes: &[u8]) -> Result<(), TransportError> {
        let (header, payload) = envelope::decode::<P, H>(self.outbox.name(), bytes)
            .map_err(|e| service_error(self.outbox.name(), e))?;
        self.outbox.send(header, &[&payload])
    }
}

/// Counts of what crossed the link, for the benchmark and the logs.
#[derive(Debug, Default)]
pub struct RelayCounts {
    pub sent_messages: AtomicU64,
    /// Bytes handed to Zenoh: envelopes, headers and payloads.
    pub sent_bytes: AtomicU64,
    pub received_messages: AtomicU64,
    pub received_bytes: AtomicU64,
    /// Messages whose envelope was refused (logged each).
    pub refused: AtomicU64,
}

/// One process's Zenoh session and the thread that feeds its inboxes.
pub struct Relay {
    session: zenoh::Session,
    commands: mpsc::Sender<Command>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
    next_slot: AtomicUsize,
    host: String,
    counts: Arc<RelayCounts>,
}

impl std::fmt::Debug for Relay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Relay {{ zid: {}, host: {} }}",
            self.session.zid(),
            self.host
        )
    }
}

/// This machine's name as a key chunk (characters Zenoh keys reserve become `_`).
fn host_name() -> String {
    let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    let name: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if name.is_empty() { "host".into() } else { name }
}

impl Relay {
    /// Opens the Zenoh session of `spec` (a router listening, or a client that connects
    /// within `spec.connect_timeout`) and starts the thread that feeds the inboxes.
    pub fn open(spec: &RelaySpec) -> Result<Arc<Self>, TransportError> {
        let config = zenoh_config(spec)?;
        let session = zenoh::open(config)
            .wait()
            .map_err(relay_error(match &spec.link {
                Link::Listen(e) => format!("listening on {e}"),
                Link::Connect(e) => format!(
                    "connecting to {e} within {:?} (an unreachable listener and refused \
                 credentials both end this way)",
                    spec.connect_timeout
                ),
            }))?;
        let (commands, rx) = mpsc::channel();
        let counts = Arc::new(RelayCounts::default());
        let thread = {
            let counts = counts.clone();
            std::thread::Builder::new()
                .name("relay".into())
                .spawn(move || serve(rx, &counts))
                .map_err(|e| relay_error("starting the relay thread")(Box::new(e)))?
        };
        Ok(Arc::new(Self {
            session,
            commands,
            thread: Mutex::new(Some(thread)),
            next_slot: AtomicUsize::new(0),
            host: host_name(),
            counts,
        }))
    }

    pub fn counts(&self) -> &RelayCounts {
        &self.counts
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = self.commands.send(Command::Stop);
        if let Some(t) = self.thread.lock().ok().and_then(|mut t| t.take()) {
            let _ = t.join();
        }
        // Closing flushes what is still queued for the link.
        if let Err(e) = self.session.close().wait() {
            tracing::warn!("closing the Zenoh session: {e}");
        }
    }
}

/// The relay thread: opens local senders when asked and publishes what arrives for them.
fn serve(rx: mpsc::Receiver<Command>, counts: &RelayCounts) {
    let mut wires: HashMap<RunId, Wire<Local>> = HashMap::new();
    let mut slots: HashMap<usize, Box<dyn Deliver>> = HashMap::new();
    while let Ok(command) = rx.recv() {
        match command {
            Command::Open { slot, run, make } => {
                let wire = match wires.entry(run) {
                    std::collections::hash_map::Entry::Occupied(o) => o.into_mut(),
                    std::collections::hash_map::Entry::Vacant(v) => {
                        match Wire::<Local>::open_as(run, "relay", Shutdown::new()) {
                            Ok(w) => v.insert(w),
                            Err(e) => {
                                tracing::error!("relay: {e}");
                                continue;
                            }
                        }
                    }
                };
                match make(wire) {
                    Ok(d) => {
                        slots.insert(slot, d);
                    }
                    Err(e) => tracing::error!("relay: {e}"),
                }
            }
            Command::Data { slot, bytes } => {
                let Some(d) = slots.get(&slot) else { continue };
                counts.received_messages.fetch_add(1, Ordering::Relaxed);
                counts
                    .received_bytes
                    .fetch_add(bytes.len() as u64, Ordering::Relaxed);
                if let Err(e) = d.deliver(&bytes) {
                    counts.refused.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!("relay: refused a message: {e}");
                }
            }
            Command::Close { slot } => {
                slots.remove(&slot);
            }
            Command::Stop => break,
        }
    }
}

/// An outbox's Zenoh publisher.
pub(super) struct Sender {
    publisher: Publisher<'static>,
    counts: Arc<RelayCounts>,
}

impl Sender {
    pub(super) fn send<P: Plain, H: Plain>(
        &self,
        service: &str,
        header: &H,
        parts: &[&[P]],
    ) -> Result<(), TransportError> {
        let bytes = envelope::encode(header, parts);
        let n = bytes.len() as u64;
        self.publisher
            .put(bytes)
            .wait()
            .map_err(|e| TransportError::Relay {
                what: format!("sending on `{service}`"),
                source: e,
            })?;
        self.counts.sent_messages.fetch_add(1, Ordering::Relaxed);
        self.counts.sent_bytes.fetch_add(n, Ordering::Relaxed);
        Ok(())
    }

    /// Whether a subscriber anywhere on the link matches this service.
    pub(super) fn matched(&self) -> bool {
        self.publisher
            .matching_status()
            .wait()
            .map(|m| m.matching())
            .unwrap_or(false)
    }
}

/// An inbox's Zenoh subscriber; dropping it closes the relay's local sender.
pub(super) struct Receiver {
    _subscriber: Subscriber<()>,
    slot: usize,
    commands: mpsc::Sender<Command>,
}

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.commands.send(Command::Close { slot: self.slot });
    }
}

/// Peers seen on the link by one wire.
#[derive(Debug, Default)]
struct Peers {
    /// Tokens whose owners said they are ending cleanly.
    closing: BTreeSet<String>,
    /// Peers whose token went without a clean end, not yet reported.
    dead: Vec<String>,
}

/// A wire's presence on the link: its liveliness token and its watch of the others.
pub(super) struct Remote {
    relay: Arc<Relay>,
    run: RunId,
    /// `<node>/<host>/<pid>`: this wire's token under `alive/` (and `closing/`).
    me: String,
    token: Option<LivelinessToken>,
    _watch: Subscriber<()>,
    peers: Arc<(Mutex<Peers>, Condvar)>,
}

/// `name (pid N on HOST)` for the token tail `name/host/pid`.
fn peer_label(tail: &str) -> String {
    let mut parts = tail.rsplitn(3, '/');
    match (parts.next(), parts.next(), parts.next()) {
        (Some(pid), Some(host), Some(name)) => format!("{name} (pid {pid} on {host})"),
        _ => tail.to_string(),
    }
}

impl Remote {
    /// Declares `name`'s token in run `run` and starts watching the run's others.
    pub(super) fn join(relay: &Arc<Relay>, run: RunId, name: &str) -> Result<Self, TransportError> {
        let node = if name.is_empty() { "node" } else { name };
        let me = format!("{node}/{}/{}", relay.host, std::process::id());
        let peers = Arc::new((Mutex::new(Peers::default()), Condvar::new()));
        let alive = format!("armarl/{run}/alive/");
        let closing = format!("armarl/{run}/closing/");
        let watch = {
            let peers = peers.clone();
            let me = me.clone();
            relay
                .session
                .liveliness()
                .declare_subscriber(format!("armarl/{run}/*/**"))
                .history(true)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let (lock, seen) = &*peers;
                    let Ok(mut p) = lock.lock() else { return };
                    match sample.kind() {
                        SampleKind::Put => {
                            if let Some(tail) = key.strip_prefix(&closing) {
                                p.closing.insert(tail.to_string());
                                seen.notify_all();
                            }
                        }
                        SampleKind::Delete => {
                            if let Some(tail) = key.strip_prefix(&alive)
                                && tail != me
                                && !p.closing.contains(tail)
                            {
                                p.dead.push(peer_label(tail));
                            }
                        }
                    }
                })
                .wait()
                .map_err(relay_error(format!("watching the peers of run {run}")))?
        };
        let token = relay
            .session
            .liveliness()
            .declare_token(format!("armarl/{run}/alive/{me}"))
            .wait()
            .map_err(relay_error(format!("declaring {name}'s presence")))?;
        Ok(Self {
            relay: relay.clone(),
            run,
            me,
            token: Some(token),
            _watch: watch,
            peers,
        })
    }

    /// The dead peers not yet reported that `keep` selects; they are reported once.
    pub(super) fn take_dead(&self, keep: impl Fn(&str) -> bool) -> Vec<String> {
        let Ok(mut p) = self.peers.0.lock() else {
            return Vec::new();
        };
        let (taken, left): (Vec<String>, Vec<String>) = std::mem::take(&mut p.dead)
            .into_iter()
            .partition(|d| keep(d));
        p.dead = left;
        taken
    }

    /// A publisher for the service `name`.
    pub(super) fn sender(&self, name: &str) -> Result<Sender, TransportError> {
        let publisher = self
            .relay
            .session
            .declare_publisher(name.to_string())
            // Reliable is Zenoh's default; blocking keeps a full link from dropping.
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(relay_error(format!("declaring a publisher on `{name}`")))?;
        Ok(Sender {
            publisher,
            counts: self.relay.counts.clone(),
        })
    }

    /// A subscriber for the inbox `endpoint`: what it receives is published locally into
    /// that inbox by the relay's thread.
    pub(super) fn receiver<P, H>(&self, endpoint: &Endpoint) -> Result<Receiver, TransportError>
    where
        P: Plain + Debug + ZeroCopySend,
        H: Plain + Debug + ZeroCopySend,
    {
        let slot = self.relay.next_slot.fetch_add(1, Ordering::Relaxed);
        let commands = self.relay.commands.clone();
        let owned = endpoint.clone();
        let make = move |wire: &Wire<Local>| -> Result<Box<dyn Deliver>, TransportError> {
            let outbox = wire.outbox_growing::<P, H>(&owned, "relay", "role")?;
            Ok(Box::new(Delivery { outbox }))
        };
        let stopped = |_| TransportError::Relay {
            what: "the relay thread has stopped".into(),
            source: "channel closed".into(),
        };
        // The sender exists before the subscriber, so nothing received can find it missing.
        commands
            .send(Command::Open {
                slot,
                run: self.run,
                make: Box::new(make),
            })
            .map_err(stopped)?;
        let tx = commands.clone();
        let subscriber = self
            .relay
            .session
            .declare_subscriber(endpoint.name.clone())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes().into_owned();
                let _ = tx.send(Command::Data { slot, bytes });
            })
            .wait()
            .map_err(relay_error(format!("subscribing to `{}`", endpoint.name)))?;
        Ok(Receiver {
            _subscriber: subscriber,
            slot,
            commands,
        })
    }
}

impl Drop for Remote {
    /// A clean end: say so before the token goes, so that no peer takes it for a death.
    fn drop(&mut self) {
        let closing = self
            .relay
            .session
            .liveliness()
            .declare_token(format!("armarl/{}/closing/{}", self.run, self.me))
            .wait();
        if closing.is_ok() {
            // Our own watch sees the closing token once the link has it.
            let (lock, seen) = &*self.peers;
            if let Ok(p) = lock.lock() {
                let _ = seen.wait_timeout_while(p, CLOSING_ECHO, |p| !p.closing.contains(&self.me));
            }
        }
        drop(self.token.take());
        drop(closing);
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::wire::{Shape, Stamp};

    fn free_port() -> u16 {
        std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free port")
    }

    fn pair() -> (Arc<Relay>, Arc<Relay>, PathBuf) {
        let dir = std::env::temp_dir().join(format!("armarl-relay-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let creds = dir.join(format!("c-{}", free_port()));
        std::fs::write(&creds, "armarl:test-password\n").unwrap();
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let spec = |link| RelaySpec {
            link,
            credentials: Some(creds.clone()),
            connect_timeout: Duration::from_secs(10),
        };
        let router = Relay::open(&spec(Link::Listen(endpoint.clone()))).unwrap();
        let client = Relay::open(&spec(Link::Connect(endpoint))).unwrap();
        (router, client, creds)
    }

    fn endpoint(run: RunId) -> Endpoint {
        Endpoint {
            name: format!("armarl/{run}/test/relay"),
            shape: Shape {
                subscribers: 2,
                depth: 4,
            },
        }
    }

    #[test]
    fn a_message_crosses_the_link_whole_and_bytes_of_another_layout_are_refused() {
        let (router, client, _) = pair();
        let run = RunId::fresh();
        let sender = Wire::<Local>::open_relayed(run, "a", Shutdown::new(), Some(&router)).unwrap();
        let receiver =
            Wire::<Local>::open_relayed(run, "b", Shutdown::new(), Some(&client)).unwrap();
        let inbox = receiver.inbox::<f32, Stamp>(&endpoint(run)).unwrap();
        let outbox = sender
            .outbox::<f32, Stamp>(&endpoint(run), 8, "a", "b")
            .unwrap();
        let waitset = receiver.waitset().unwrap();
        let _guards = attach(&waitset, &[inbox.listener()]).unwrap();
        let wait = |what: &str| {
            wait_for(
                &waitset,
                &[inbox.listener()],
                &receiver,
                Duration::from_secs(10),
                || what.to_string(),
                || -> Result<_, TransportError> {
                    Ok(inbox
                        .try_recv()?
                        .map(|s| (*s.user_header(), s.payload().to_vec())))
                },
            )
        };
        await_subscriber(&outbox, &Shutdown::new(), Duration::from_secs(10)).unwrap();
        let stamp = Stamp::new(run, crate::wire::Sender::Bs);
        outbox.send(stamp, &[&[1.5, -2.0], &[3.25]]).unwrap();
        let (h, p) = wait("the message").unwrap();
        assert_eq!((h, p), (stamp, vec![1.5, -2.0, 3.25]));
        // The protocol's bytes are counted as on one host; the link's are the relay's.
        assert_eq!(sender.comm().rows()[0].payload_bytes, 12);
        assert_eq!(
            router.counts().sent_bytes.load(Ordering::Relaxed),
            (envelope::ENVELOPE_BYTES + 16 + 12) as u64
        );

        // A message whose header is another build's size is refused, and never read.
        router
            .session
            .put(
                endpoint(run).name,
                envelope::encode::<f32, u64>(&7, &[&[1.0]]),
            )
            .wait()
            .unwrap();
        let refused = &client.counts().refused;
        let start = Instant::now();
        while refused.load(Ordering::Relaxed) == 0 {
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "nothing was refused"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(inbox.try_recv().unwrap().is_none());
    }

    #[test]
    fn a_peer_that_ends_cleanly_is_not_taken_for_dead_and_one_that_vanishes_is() {
        let (router, client, _) = pair();
        let run = RunId::fresh();
        let watcher =
            Wire::<Local>::open_relayed(run, "bs", Shutdown::new(), Some(&router)).unwrap();
        watcher.watch(Watch::Everyone);
        let peer =
            Wire::<Local>::open_relayed(run, "agent-1", Shutdown::new(), Some(&client)).unwrap();
        drop(peer);
        std::thread::sleep(Duration::from_millis(300));
        watcher.check_peers().unwrap();

        // One whose session goes without a clean end (as a killed process's does) is dead.
        let doomed =
            Wire::<Local>::open_relayed(run, "agent-2", Shutdown::new(), Some(&client)).unwrap();
        std::mem::forget(doomed);
        client.session.close().wait().unwrap();
        let start = Instant::now();
        let dead = loop {
            match watcher.check_peers() {
                Err(TransportError::PeerDied { peers }) => break peers,
                other => other.unwrap(),
            }
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "the death was not seen"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        let pid = std::process::id();
        assert!(
            dead.starts_with(&format!("agent-2 (pid {pid} on ")),
            "{dead}"
        );
        // Reported once.
        watcher.check_peers().unwrap();
    }

    #[test]
    fn a_credentials_file_without_a_user_and_password_is_refused_by_line() {
        let dir = std::env::temp_dir().join(format!("armarl-relay-creds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bad");
        std::fs::write(&file, "# the cluster's\n\nonly-a-user\n").unwrap();
        let e = credentials(&file).unwrap_err().to_string();
        assert!(e.contains("line 3 is not `user:password`"), "{e}");
        let spec = RelaySpec {
            link: Link::Connect("tcp/127.0.0.1:1".into()),
            credentials: Some(dir.join("missing")),
            connect_timeout: Duration::from_secs(1),
        };
        let e = Relay::open(&spec).unwrap_err();
        assert!(matches!(e, TransportError::RelaySetup { .. }), "{e}");
        assert!(e.to_string().contains("missing"), "{e}");
        let c = credentials(&{
            std::fs::write(&file, "u:p:with:colons\n").unwrap();
            file
        })
        .unwrap();
        assert_eq!(
            (c.user.as_str(), c.password.as_str()),
            ("u", "p:with:colons")
        );
    }
}
