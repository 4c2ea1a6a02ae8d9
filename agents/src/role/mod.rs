//! The `agent` role: one controlled UAV as a process (or a thread). It acts on its own
//! observations in lockstep with the world, keeps its own episode memory, and runs its half
//! of every update the BS asks for: its forward pass out, the BS's gradients in, its own
//! backward pass and optimizer step.

//!
//! Its parts: the `brain` (a learner's networks or a reference policy), its
//! `ports` (services and reading the next message), `acting` (one action per
//! observation), `update` (its half of an update) and the epoch `boundary` (checkpoint,
//! taking over as a replacement). One `Session` carries the state they share.

mod acting;
mod boundary;
mod brain;
pub use brain::agent_config;
mod ports;
mod update;

use std::path::{Path, PathBuf};
use std::time::Duration;

use armarl_nn::checkpoint::{Checkpoint, CheckpointError, epoch_dir};
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::RunConfig;
use armarl_protocol::codes::{Command, Kind, Precision, StatusWhat};
use armarl_protocol::contract::Vec3;
use armarl_protocol::contract::actions::ActionSpace;
use armarl_protocol::contract::observation::ObservationLayout;
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::join::JoinError;
use armarl_protocol::transport::{Transport, TransportError, Waiter, Watch, Wire, attach};
use armarl_protocol::wire::membership::Status;
use armarl_protocol::wire::{Sender, Stamp, WireError, names};

use crate::agent::AgentError;
use acting::Running;
use brain::Brain;
use ports::{Next, Ports, poll};

/// What an agent process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentKind {
    Gru,
    Mlp,
    Heuristic,
    HeuristicLevel,
    Straight,
    Oracle,
}

impl AgentKind {
    /// Every agent kind.
    pub const ALL: [Self; 6] = [
        Self::Gru,
        Self::Mlp,
        Self::Heuristic,
        Self::HeuristicLevel,
        Self::Straight,
        Self::Oracle,
    ];

    /// The kind named `s` (its wire name: `gru`, `mlp` …).
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    pub fn name(self) -> &'static str {
        self.wire().name()
    }

    /// The kind a hello says.
    pub fn wire(self) -> Kind {
        match self {
            Self::Gru => Kind::Gru,
            Self::Mlp => Kind::Mlp,
            Self::Heuristic => Kind::Heuristic,
            Self::HeuristicLevel => Kind::HeuristicLevel,
            Self::Straight => Kind::Straight,
            Self::Oracle => Kind::Oracle,
        }
    }

    pub fn code(self) -> u32 {
        self.wire().code()
    }

    /// The agent kind of a hello's kind, if it is an agent's (the world's is not).
    pub fn from_wire(kind: Kind) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.wire() == kind)
    }

    /// Whether this kind has networks that learn.
    pub fn learns(self) -> bool {
        matches!(self, Self::Gru | Self::Mlp)
    }

    /// The kind a scheme's agents are: a reference policy's own kind (both oracles play
    /// the world's advice), `no_rnn` an MLP, every other scheme a GRU.
    pub fn for_algo(algo: armarl_protocol::config::Algo) -> Self {
        use armarl_protocol::config::Algo;
        match algo {
            Algo::Heuristic => Self::Heuristic,
            Algo::HeuristicLevel => Self::HeuristicLevel,
            Algo::Straight => Self::Straight,
            Algo::Oracle | Algo::OracleIndependent => Self::Oracle,
            Algo::NoRnn => Self::Mlp,
            _ => Self::Gru,
        }
    }
}

/// How this agent process was started.
#[derive(Debug, Clone)]
pub struct AgentRoleOptions {
    pub index: usize,
    pub kind: AgentKind,
    /// Where epoch checkpoints go (`<dir>/epoch-NNNN/agent-K.safetensors`); none: not saved.
    pub checkpoint_dir: Option<PathBuf>,
    /// The protocol version said in the hello: [`PROTOCOL_VERSION`] except in tests of
    /// the BS's refusal.
    pub hello_version: u32,
    /// This process's number among the processes started for this index (see
    /// `Status::instance`).
    pub instance: u32,
    /// Continue from the checkpoint of this epoch (a restarted or resumed run).
    pub resume_epoch: Option<u64>,
    /// Join a running cluster to replace its agent of this index at the next epoch
    /// boundary (`armarl swap`).
    pub replace: bool,
    /// Start from the networks (and optimizer state) of this checkpoint file.
    pub networks: Option<PathBuf>,
    /// Fault injection for tests: the forward tensors of this update carry a NaN.
    pub poison_update: Option<u64>,
    /// Fault injection for tests: the role panics when asked for this update (a bug in a
    /// role, as the launcher of an in-process run sees one).
    pub panic_update: Option<u64>,
}

impl AgentRoleOptions {
    pub fn new(index: usize, kind: AgentKind) -> Self {
        Self {
            index,
            kind,
            checkpoint_dir: None,
            hello_version: PROTOCOL_VERSION,
            instance: 0,
            resume_epoch: None,
            replace: false,
            networks: None,
            poison_update: None,
            panic_update: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AgentRoleError {
    #[error(
        "agent {index} is an oracle, but the world sent advice {advice} (its action set is 0..{actions}): only a world whose learning.algo is oracle or oracle_independent plans from the truth"
    )]
    NoAdvice {
        index: usize,
        advice: u64,
        actions: u64,
    },
    #[error("agent index {index} is not a controlled UAV of this config (0..{count})")]
    Index { index: usize, count: usize },
    #[error(transparent)]
    Join(#[from] JoinError),
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Agent(#[from] AgentError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("agent {index}: {what} needs a checkpoint folder (--out)")]
    NoCheckpointDir { index: usize, what: &'static str },
    #[error("agent {index} is {kind} and cannot {what}")]
    Kind {
        index: usize,
        kind: &'static str,
        what: &'static str,
    },
    #[error("the BS sent the command {0}, which this agent does not take now")]
    Command(Command),
}

impl AgentRoleError {
    /// Whether the launcher starts this agent again ([`Disposition`]).
    pub fn disposition(&self) -> Disposition {
        match self {
            AgentRoleError::NoAdvice { .. }
            | AgentRoleError::Index { .. }
            | AgentRoleError::Checkpoint(_)
            | AgentRoleError::NoCheckpointDir { .. } => Disposition::Fatal,
            AgentRoleError::Join(e) => e.disposition(),
            AgentRoleError::Wire(e) => e.disposition(),
            AgentRoleError::Transport(e) => e.disposition(),
            AgentRoleError::Agent(_) | AgentRoleError::Kind { .. } | AgentRoleError::Command(_) => {
                Disposition::Restart
            }
        }
    }
}

/// The file agent `k`'s checkpoint of epoch `epoch` lives in.
pub fn checkpoint_path(dir: &Path, epoch: u64, k: usize) -> PathBuf {
    epoch_dir(dir, epoch).join(format!("agent-{k}.safetensors"))
}

/// What the agent's loop works with: its ports and waiter, its brain, and where it is in
/// the lockstep. Each kind of message the BS or the world sends is handled by one method
/// (`acting`, `update`, `boundary`).
struct Session<'a, S: Transport> {
    options: &'a AgentRoleOptions,
    index: usize,
    run: RunId,
    stamp: Stamp,
    ports: &'a Ports<S>,
    waiter: Waiter<'a, S>,
    brain: Brain,
    /// A replacement stays passive, dropping what the running agent is sent, until the BS
    /// activates it at an epoch boundary.
    active: bool,
    running: Option<Running>,
    /// Time in this epoch's update halves, reported with the checkpoint.
    forward_s: f64,
    backward_s: f64,
    /// The BS's last estimate (when this agent sees it).
    estimate: Vec3,
    layout: ObservationLayout,
    box_min: Vec3,
    box_size: Vec3,
    /// This UAV's number of actions.
    actions: u64,
    /// The run's config (an update's shape comes from it).
    config: &'a RunConfig,
}

/// Runs agent `options.index` until the BS says stop.
pub fn run<S: Transport>(
    c: &RunConfig,
    wire: &Wire<S>,
    options: &AgentRoleOptions,
) -> Result<(), AgentRoleError> {
    let index = options.index;
    let count = c.uav_count();
    if index >= count {
        return Err(AgentRoleError::Index { index, count });
    }
    // A killed BS is noticed within a second, also without a launcher.
    wire.watch(Watch::Named(vec![names::BS_NODE.into()]));
    let run = wire.run();
    let (brain, config) = Brain::new(c, options)?;
    let (b_max, t, h) = (c.learning.batch_episodes, config.slots, config.hidden);
    let ports = Ports::open(c, wire, options, t, h)?;
    let waitset = wire.waitset()?;
    let listeners = ports.listeners();
    let _guards = attach(&waitset, &listeners)?;
    let actions = ActionSpace::new(&c.motion, c.fas.ports).count(index) as u64;
    let hello = hello(options, run, actions, h, config.obs_dim, c.wire.precision);
    let timeout = Duration::from_secs_f64(c.cluster.hello_timeout_s);
    ports
        .membership
        .hello(run, hello, &waitset, wire, timeout)?;
    tracing::info!(
        agent = index,
        kind = options.kind.name(),
        instance = options.instance,
        replacing = options.replace,
        "agent joined"
    );
    let box_min = Vec3::from(c.geometry.box_min);
    let mut session = Session {
        options,
        index,
        run,
        stamp: Stamp::new(run, Sender::Agent(index as u32)),
        ports: &ports,
        waiter: Waiter {
            waitset: &waitset,
            listeners: &listeners,
            wire,
            timeout: Duration::from_secs_f64(c.cluster.peer_timeout_s),
        },
        brain,
        active: !options.replace,
        running: None,
        forward_s: 0.0,
        backward_s: 0.0,
        estimate: Vec3::zeros(),
        layout: ObservationLayout::new(c),
        box_min,
        box_size: Vec3::from(c.geometry.box_max) - box_min,
        actions,
        config: c,
    };
    loop {
        let active = session.active;
        let next = session.waiter.wait(
            || format!("agent {index}'s next message"),
            || poll(&ports, run, config.obs_dim, b_max, active),
        )?;
        match next {
            Next::Dropped => {}
            Next::Control(Command::Stop, _) => {
                tracing::info!(agent = index, "stopping on the BS's command");
                return Ok(());
            }
            Next::Control(command, ctl) => session.on_control(command, &ctl)?,
            Next::Obs(sample) => session.on_observation(*sample.user_header(), sample.payload())?,
            Next::Update(sample) => session.on_update(*sample.user_header(), sample.payload())?,
        }
    }
}

/// An agent's hello (a replacement's join): what the BS checks it against the run by —
/// its kind, its action count, its χ size (0 for a policy that does not learn) and its
/// observation length.
fn hello(
    options: &AgentRoleOptions,
    run: RunId,
    actions: u64,
    hidden: usize,
    obs_len: usize,
    precision: Precision,
) -> Status {
    Status {
        stamp: Stamp::new(run, Sender::Agent(options.index as u32))
            .with_version(options.hello_version),
        what: if options.replace {
            StatusWhat::Join
        } else {
            StatusWhat::Hello
        }
        .code(),
        kind: options.kind.code(),
        actions,
        chi: if options.kind.learns() {
            hidden as u32
        } else {
            0
        },
        obs_len: obs_len as u32,
        // Only a learner exchanges tensors; the BS checks they travel at the run's precision.
        precision: if options.kind.learns() {
            precision.code()
        } else {
            0
        },
        ..Status::default()
    }
}

/// The kind written in an agent checkpoint (`gru`, `mlp` or `heuristic`).
pub fn checkpoint_kind(path: &Path) -> Result<AgentKind, CheckpointError> {
    let ck = Checkpoint::open(path)?;
    let found = ck.metadata("kind");
    found
        .as_deref()
        .and_then(AgentKind::parse)
        .ok_or_else(|| CheckpointError::Metadata {
            path: path.display().to_string(),
            key: "kind".into(),
            found,
        })
}
