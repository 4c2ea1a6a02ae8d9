//! The `agent` role: one controlled UAV as a process (or a thread). It acts on its own
//! observations in lockstep with the world, keeps its own episode memory, and runs its half
//! of every update the BS asks for: its forward pass out, the BS's gradients in, its own
//! backward pass and optimizer step.

use std::path::{Path, PathBuf};
use std::time::Duration;

use armarl_nn::checkpoint::{Checkpoint, CheckpointError, TensorSet, epoch_dir};
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::RunConfig;
use armarl_protocol::codes::{Command, Kind, StatusWhat};
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::{EpisodeKind, RunId};
use armarl_protocol::join::{JoinError, Membership};
use armarl_protocol::transport::{
    Inbox, Outbox, Sample, Transport, TransportError, Watch, Wire, attach, wait_for,
};
use armarl_protocol::wire::agent_to_bs::{TensorParts, Tensors, tensors_len};
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::bs_to_agent::{
    Estimate, Gradients, UpdateRequest, gradients_len, split_gradients,
};
use armarl_protocol::wire::membership::{Control, Status};
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::{Sender, Stamp, WireError, episode_from_code, expect_field, names};
use armarl_sim_world::Vec3;
use armarl_sim_world::motion::ActionSpace;
use armarl_sim_world::observe::ObservationLayout;

use crate::agent::{Agent, AgentConfig, AgentError};
use crate::network::NetKind;
use crate::policy::{HeuristicPolicy, StraightPolicy};

/// What an agent process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentKind {
    Gru,
    Mlp,
    Heuristic,
    Straight,
    Oracle,
}

impl AgentKind {
    /// Every agent kind.
    pub const ALL: [Self; 5] = [
        Self::Gru,
        Self::Mlp,
        Self::Heuristic,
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

enum Brain {
    Learner(Box<Agent<f32>>),
    Heuristic(Box<HeuristicPolicy>),
    Straight(Box<StraightPolicy>),
    /// Plays the oracle advice the world sends with each observation.
    Oracle,
}

struct Ports<S: Transport> {
    membership: Membership<S>,
    obs: Inbox<S, f32, Observation>,
    action: Outbox<S, u8, Action>,
    update: Inbox<S, u64, UpdateRequest>,
    tensors: Outbox<S, f32, Tensors>,
    grads: Inbox<S, f32, Gradients>,
    estimate: Option<Inbox<S, u8, Estimate>>,
}

/// One episode in progress.
struct Running {
    episode: u64,
    next_slot: u32,
}

/// The next message, checked; bulk payloads stay in the shared memory they arrived in.
enum Next<S: Transport> {
    Control(Command, Control),
    Obs(Sample<S, [f32], Observation>),
    Update(Sample<S, [u64], UpdateRequest>),
    /// A replacement dropped messages meant for the running agent.
    Dropped,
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
    let role = names::agent_role(index);
    let mut config = AgentConfig::from_run(c, index);
    let mut brain = match options.kind {
        AgentKind::Heuristic => Brain::Heuristic(Box::new(HeuristicPolicy::new(c, index))),
        AgentKind::Straight => Brain::Straight(Box::new(StraightPolicy::new(c, index))),
        AgentKind::Oracle => Brain::Oracle,
        AgentKind::Gru | AgentKind::Mlp => {
            config.kind = if options.kind == AgentKind::Gru {
                NetKind::Gru
            } else {
                NetKind::Mlp
            };
            Brain::Learner(Box::new(Agent::new(config.clone())))
        }
    };
    let own_checkpoint = |epoch: u64| -> Result<PathBuf, AgentRoleError> {
        options
            .checkpoint_dir
            .as_deref()
            .map(|d| checkpoint_path(d, epoch, index))
            .ok_or(AgentRoleError::NoCheckpointDir {
                index,
                what: "resuming",
            })
    };
    if let Brain::Learner(a) = &mut brain {
        if let Some(epoch) = options.resume_epoch {
            a.load(&own_checkpoint(epoch)?)?;
            tracing::info!(agent = index, epoch, steps = a.steps, "resumed");
        }
        if let Some(file) = &options.networks {
            a.load_networks(file)?;
            tracing::info!(agent = index, file = %file.display(), "networks loaded");
        }
    }
    let (b_max, t, h) = (c.learning.batch_episodes, config.slots, config.hidden);
    let ports = Ports {
        membership: Membership::open(wire, &role, Sender::Agent(index as u32), options.instance)?,
        obs: wire.inbox(&names::obs(run, index))?,
        action: wire.outbox(&names::action(run, index), 0, &role, "world")?,
        update: wire.inbox(&names::update(run, count))?,
        tensors: wire.outbox(
            &names::tensors(run, index),
            tensors_len(b_max, t, h),
            &role,
            "bs",
        )?,
        grads: wire.inbox(&names::grads(run, index))?,
        // The heuristic steers by the BS's estimate; a learner sees it with
        // `learning.observe_estimate`.
        estimate: (options.kind == AgentKind::Heuristic
            || (options.kind.learns() && c.learning.observe_estimate))
            .then(|| wire.inbox(&names::estimate(run, count)))
            .transpose()?,
    };
    let waitset = wire.waitset()?;
    let mut listeners = vec![
        ports.membership.control.listener(),
        ports.obs.listener(),
        ports.update.listener(),
        ports.grads.listener(),
    ];
    if let Some(e) = &ports.estimate {
        listeners.push(e.listener());
    }
    let _guards = attach(&waitset, &listeners)?;
    let hello_timeout = Duration::from_secs_f64(c.cluster.hello_timeout_s);
    let timeout = Duration::from_secs_f64(c.cluster.peer_timeout_s);
    let actions = ActionSpace::new(&c.motion, c.fas.ports).count(index) as u64;
    let chi = if options.kind.learns() { h as u32 } else { 0 };
    ports.membership.hello(
        run,
        Status {
            stamp: Stamp::new(run, Sender::Agent(index as u32)).with_version(options.hello_version),
            what: if options.replace {
                StatusWhat::Join
            } else {
                StatusWhat::Hello
            }
            .code(),
            kind: options.kind.code(),
            actions,
            chi,
            obs_len: config.obs_dim as u32,
            ..Status::default()
        },
        &waitset,
        wire,
        hello_timeout,
    )?;
    tracing::info!(
        agent = index,
        kind = options.kind.name(),
        instance = options.instance,
        replacing = options.replace,
        "agent joined"
    );
    // A replacement stays passive, dropping what the running agent is sent, until the BS
    // activates it at an epoch boundary.
    let mut active = !options.replace;

    let stamp = Stamp::new(run, Sender::Agent(index as u32));
    let mut running: Option<Running> = None;
    // Time in this epoch's update halves, reported with the checkpoint.
    let (mut forward_s, mut backward_s) = (0.0, 0.0);
    let mut estimate = Vec3::zeros();
    let layout = ObservationLayout::new(c);
    let box_min = Vec3::from(c.geometry.box_min);
    let box_size = Vec3::from(c.geometry.box_max) - box_min;
    loop {
        let next = wait_for(
            &waitset,
            &listeners,
            wire,
            timeout,
            || format!("agent {index}'s next message"),
            || poll(&ports, run, config.obs_dim, b_max, active),
        )?;
        match next {
            Next::Dropped => continue,
            Next::Control(command, ctl) => match command {
                Command::Stop => {
                    tracing::info!(agent = index, "stopping on the BS's command");
                    return Ok(());
                }
                Command::Activate if !active => {
                    // Take over the UAV's experience from the agent being replaced, then
                    // be this epoch's checkpoint of the index.
                    let path = own_checkpoint(ctl.epoch)?;
                    if let Brain::Learner(a) = &mut brain {
                        a.load_state(&path)?;
                    }
                    save(&brain, &path, index)?;
                    drain(&ports)?;
                    active = true;
                    let (steps, epsilon) = brain.progress();
                    ports.membership.send_status(
                        Status {
                            what: StatusWhat::Active.code(),
                            kind: options.kind.code(),
                            epoch: ctl.epoch,
                            steps,
                            epsilon,
                            ..Status::default()
                        },
                        run,
                    )?;
                    tracing::info!(agent = index, epoch = ctl.epoch, steps, "took over");
                }
                Command::Checkpoint if active => {
                    if let Some(dir) = &options.checkpoint_dir {
                        save(&brain, &checkpoint_path(dir, ctl.epoch, index), index)?;
                    }
                    let (steps, epsilon) = brain.progress();
                    ports.membership.send_status(
                        Status {
                            what: StatusWhat::Saved.code(),
                            kind: options.kind.code(),
                            epoch: ctl.epoch,
                            steps,
                            epsilon,
                            forward_s,
                            backward_s,
                            ..Status::default()
                        },
                        run,
                    )?;
                    (forward_s, backward_s) = (0.0, 0.0);
                }
                other => return Err(AgentRoleError::Command(other)),
            },
            Next::Obs(sample) => {
                let (o, values) = (*sample.user_header(), sample.payload());
                let slot = o.slot;
                match &running {
                    None => {
                        expect_field(ports.obs.name(), "slot", slot, 0)?;
                        let id = episode_from_code(o.episode);
                        if let Brain::Learner(a) = &mut brain {
                            a.begin_episode(id, id.kind == EpisodeKind::Train);
                        }
                        running = Some(Running {
                            episode: o.episode,
                            next_slot: 0,
                        });
                    }
                    Some(r) => {
                        expect_field(ports.obs.name(), "episode", o.episode, r.episode)?;
                        expect_field(ports.obs.name(), "slot", slot, r.next_slot)?;
                    }
                }
                // The BS's estimate after the previous slot (its starting guess at slot 0).
                if let Some(inbox) = &ports.estimate {
                    let after = slot.checked_sub(1).unwrap_or(u32::MAX);
                    estimate = wait_for(
                        &waitset,
                        &listeners,
                        wire,
                        timeout,
                        || format!("the BS's estimate after slot {after}"),
                        || -> Result<_, AgentRoleError> {
                            let Some(s) = inbox.try_recv()? else {
                                return Ok(None);
                            };
                            let e = *s.user_header();
                            validate::estimate(inbox.name(), &e, run, (o.episode, after))?;
                            Ok(Some(Vec3::from(e.position)))
                        },
                    )?;
                }
                let action = match &mut brain {
                    Brain::Learner(a) if layout.estimate => {
                        // The copy with the estimate is what the episode memory keeps.
                        let mut seen = values.to_vec();
                        layout.write_estimate(&mut seen, estimate, box_min, box_size);
                        a.act(&seen)?
                    }
                    Brain::Learner(a) => a.act(values)?,
                    Brain::Heuristic(p) => p.act(values, estimate),
                    Brain::Straight(p) => p.act(values),
                    Brain::Oracle => {
                        if o.advice >= actions {
                            return Err(AgentRoleError::NoAdvice {
                                index,
                                advice: o.advice,
                                actions,
                            });
                        }
                        o.advice
                    }
                };
                ports.action.send(
                    Action {
                        stamp,
                        episode: o.episode,
                        slot,
                        _pad: 0,
                        action,
                    },
                    &[],
                )?;
                if o.last == 1 {
                    if let Brain::Learner(a) = &mut brain {
                        a.end_episode()?;
                    }
                    running = None;
                } else if let Some(r) = &mut running {
                    r.next_slot = slot + 1;
                }
            }
            Next::Update(sample) => {
                let (req, codes) = (*sample.user_header(), sample.payload());
                let Brain::Learner(agent) = &mut brain else {
                    return Err(AgentRoleError::Kind {
                        index,
                        kind: options.kind.name(),
                        what: "take part in an update",
                    });
                };
                if options.panic_update == Some(req.update) {
                    // Deliberate, behind a hidden test flag: what a bug would do here.
                    panic!(
                        "fault injection: agent {index} panics at update {}",
                        req.update
                    );
                }
                let ids: Vec<_> = codes.iter().map(|&c| episode_from_code(c)).collect();
                let b = ids.len();
                let t0 = std::time::Instant::now();
                let mut out = agent.update_forward(&ids)?;
                if options.poison_update == Some(req.update) {
                    tracing::warn!(update = req.update, "fault injection: a NaN in Q");
                    out.q_taken[0] = f32::NAN;
                }
                forward_s += t0.elapsed().as_secs_f64();
                ports.tensors.send(
                    Tensors {
                        stamp,
                        update: req.update,
                        batch: b as u32,
                        slots: t as u32,
                        chi: h as u32,
                        _pad: 0,
                    },
                    &TensorParts {
                        q_taken: &out.q_taken,
                        chi: &out.chi,
                        q_target: &out.q_target,
                        chi_target: &out.chi_target,
                    }
                    .parts(),
                )?;
                let want = UpdateShape {
                    update: req.update,
                    batch: b,
                    slots: t,
                    chi: h,
                };
                let grads_sample = wait_for(
                    &waitset,
                    &listeners,
                    wire,
                    timeout,
                    || format!("the BS's gradients of update {}", req.update),
                    || -> Result<_, AgentRoleError> {
                        let Some(s) = ports.grads.try_recv()? else {
                            return Ok(None);
                        };
                        validate::gradients(
                            ports.grads.name(),
                            s.user_header(),
                            s.payload(),
                            run,
                            want,
                        )?;
                        Ok(Some(s))
                    },
                )?;
                let g = *grads_sample.user_header();
                if g.skipped == 1 {
                    tracing::warn!(
                        agent = index,
                        update = req.update,
                        "the BS skipped this update (a value was not finite)"
                    );
                    agent.discard_update();
                    continue;
                }
                let sync = g.sync_targets == 1;
                let payload = grads_sample.payload();
                let (dq, dchi) =
                    split_gradients(payload, b, t, h).ok_or_else(|| WireError::PayloadLength {
                        service: ports.grads.name().into(),
                        got: payload.len(),
                        expected: gradients_len(b, t, h),
                    })?;
                let t1 = std::time::Instant::now();
                agent.update_backward(dq, dchi)?;
                backward_s += t1.elapsed().as_secs_f64();
                if sync {
                    agent.sync_target();
                }
            }
        }
    }
}

fn poll<S: Transport>(
    ports: &Ports<S>,
    run: RunId,
    obs_len: usize,
    batch_max: usize,
    active: bool,
) -> Result<Option<Next<S>>, AgentRoleError> {
    if let Some((command, c)) = ports.membership.poll(run)? {
        return Ok(Some(Next::Control(command, c)));
    }
    if !active {
        // A replacement waiting for its turn: what the running agent is sent is not for it.
        return Ok(drain(ports)?.then_some(Next::Dropped));
    }
    if let Some(s) = ports.update.try_recv()? {
        validate::update_request(
            ports.update.name(),
            s.user_header(),
            s.payload(),
            run,
            batch_max,
        )?;
        return Ok(Some(Next::Update(s)));
    }
    if let Some(s) = ports.obs.try_recv()? {
        validate::observation(ports.obs.name(), s.user_header(), s.payload(), run, obs_len)?;
        return Ok(Some(Next::Obs(s)));
    }
    Ok(None)
}

/// Drops every unread data message; says whether there was any.
fn drain<S: Transport>(ports: &Ports<S>) -> Result<bool, TransportError> {
    let mut any = false;
    while ports.obs.try_recv()?.is_some() {
        any = true;
    }
    while ports.update.try_recv()?.is_some() {
        any = true;
    }
    while ports.grads.try_recv()?.is_some() {
        any = true;
    }
    if let Some(e) = &ports.estimate {
        while e.try_recv()?.is_some() {
            any = true;
        }
    }
    Ok(any)
}

/// Saves what the agent carries over an epoch boundary; a reference policy has no networks
/// and writes its kind only (so that a resumed run restarts the same kind).
fn save(brain: &Brain, path: &Path, index: usize) -> Result<(), CheckpointError> {
    let reference = match brain {
        Brain::Learner(a) => return a.save(path),
        Brain::Heuristic(_) => AgentKind::Heuristic,
        Brain::Straight(_) => AgentKind::Straight,
        Brain::Oracle => AgentKind::Oracle,
    };
    let mut set = TensorSet::new();
    set.add_metadata("kind", reference.name());
    set.add_metadata("agent_index", &index.to_string());
    set.save(path)
}

impl Brain {
    /// Training steps acted and ε after them.
    fn progress(&self) -> (u64, f64) {
        match self {
            Brain::Learner(a) => (a.steps, a.epsilon()),
            Brain::Heuristic(_) | Brain::Straight(_) | Brain::Oracle => (0, 0.0),
        }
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
