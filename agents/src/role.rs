//! The `agent` role: one controlled UAV as a process (or a thread). It acts on its own
//! observations in lockstep with the world, keeps its own episode memory, and runs its half
//! of every update the BS asks for: its forward pass out, the BS's gradients in, its own
//! backward pass and optimizer step.

use std::path::{Path, PathBuf};
use std::time::Duration;

use armarl_nn::checkpoint::{CheckpointError, epoch_dir};
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::RunConfig;
use armarl_protocol::ids::{EpisodeKind, RunId};
use armarl_protocol::join::{JoinError, Membership};
use armarl_protocol::transport::{
    Inbox, Outbox, Sample, Transport, TransportError, Wire, attach, wait_for,
};
use armarl_protocol::wire::agent_to_bs::{Tensors, tensors_len};
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest, gradients_len};
use armarl_protocol::wire::membership::{Control, Status, command, kind, status};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::{
    Sender, Stamp, WireError, check_payload, episode_from_code, expect_field, names,
};
use armarl_sim_world::Vec3;
use armarl_sim_world::motion::ActionSpace;

use crate::agent::{Agent, AgentConfig, AgentError};
use crate::network::NetKind;
use crate::policy::HeuristicPolicy;

/// What an agent process is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentKind {
    Gru,
    Mlp,
    Heuristic,
}

impl AgentKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "gru" => Some(Self::Gru),
            "mlp" => Some(Self::Mlp),
            "heuristic" => Some(Self::Heuristic),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        kind::name(self.code())
    }

    pub fn code(self) -> u32 {
        match self {
            Self::Gru => kind::GRU,
            Self::Mlp => kind::MLP,
            Self::Heuristic => kind::HEURISTIC,
        }
    }

    /// The kind a scheme's agents are: `heuristic` flies the formation, `no_rnn` is an MLP,
    /// every other scheme a GRU.
    pub fn for_algo(algo: armarl_protocol::config::Algo) -> Self {
        use armarl_protocol::config::Algo;
        match algo {
            Algo::Heuristic => Self::Heuristic,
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
}

impl AgentRoleOptions {
    pub fn new(index: usize, kind: AgentKind) -> Self {
        Self {
            index,
            kind,
            checkpoint_dir: None,
            hello_version: PROTOCOL_VERSION,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AgentRoleError {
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
    #[error("saving the checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("agent {index} is {kind} and cannot {what}")]
    Kind {
        index: usize,
        kind: &'static str,
        what: &'static str,
    },
    #[error("the BS sent command {0}, which an agent does not know")]
    Command(u32),
}

/// The file agent `k`'s checkpoint of epoch `epoch` lives in.
pub fn checkpoint_path(dir: &Path, epoch: u64, k: usize) -> PathBuf {
    epoch_dir(dir, epoch).join(format!("agent-{k}.safetensors"))
}

enum Brain {
    Learner(Box<Agent<f32>>),
    Heuristic(Box<HeuristicPolicy>),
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
    Control(Control),
    Obs(Sample<S, [f32], Observation>),
    Update(Sample<S, [u64], UpdateRequest>),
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
    let run = wire.run();
    let role = names::agent_role(index);
    let mut config = AgentConfig::from_run(c, index);
    let mut brain = match options.kind {
        AgentKind::Heuristic => Brain::Heuristic(Box::new(HeuristicPolicy::new(c, index))),
        AgentKind::Gru | AgentKind::Mlp => {
            config.kind = if options.kind == AgentKind::Gru {
                NetKind::Gru
            } else {
                NetKind::Mlp
            };
            Brain::Learner(Box::new(Agent::new(config.clone())))
        }
    };
    let (b_max, t, h) = (c.learning.batch_episodes, config.slots, config.hidden);
    let ports = Ports {
        membership: Membership::open(wire, &role, Sender::Agent(index as u32))?,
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
        estimate: match options.kind {
            AgentKind::Heuristic => Some(wire.inbox(&names::estimate(run, count))?),
            _ => None,
        },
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
    let chi = match options.kind {
        AgentKind::Heuristic => 0,
        _ => h as u32,
    };
    ports.membership.hello(
        run,
        Status {
            stamp: Stamp::new(run, Sender::Agent(index as u32)).with_version(options.hello_version),
            what: status::HELLO,
            kind: options.kind.code(),
            actions,
            chi,
            obs_len: config.obs_dim as u32,
            ..Status::default()
        },
        &waitset,
        wire.shutdown(),
        hello_timeout,
    )?;
    tracing::info!(agent = index, kind = options.kind.name(), "agent joined");

    let stamp = Stamp::new(run, Sender::Agent(index as u32));
    let mut running: Option<Running> = None;
    // Time in this epoch's update halves, reported with the checkpoint.
    let (mut forward_s, mut backward_s) = (0.0, 0.0);
    let mut estimate = Vec3::zeros();
    loop {
        let next = wait_for(
            &waitset,
            &listeners,
            wire.shutdown(),
            timeout,
            || format!("agent {index}'s next message"),
            || poll(&ports, run, config.obs_dim),
        )?;
        match next {
            Next::Control(ctl) => match ctl.command {
                command::STOP => {
                    tracing::info!(agent = index, "stopping on the BS's command");
                    return Ok(());
                }
                command::CHECKPOINT => {
                    let (steps, epsilon) = match &brain {
                        Brain::Learner(a) => {
                            if let Some(dir) = &options.checkpoint_dir {
                                let path = checkpoint_path(dir, ctl.epoch, index);
                                a.save(&path)?;
                            }
                            (a.steps, a.epsilon())
                        }
                        Brain::Heuristic(_) => (0, 0.0),
                    };
                    ports.membership.send_status(
                        Status {
                            what: status::SAVED,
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
                let action = match &mut brain {
                    Brain::Learner(a) => a.act(values)?,
                    Brain::Heuristic(p) => {
                        let after = slot.checked_sub(1).unwrap_or(u32::MAX);
                        if let Some(inbox) = &ports.estimate {
                            estimate = wait_for(
                                &waitset,
                                &listeners,
                                wire.shutdown(),
                                timeout,
                                || format!("the BS's estimate after slot {after}"),
                                || -> Result<_, AgentRoleError> {
                                    let Some(s) = inbox.try_recv()? else {
                                        return Ok(None);
                                    };
                                    let e = *s.user_header();
                                    e.stamp
                                        .check(inbox.name(), run, Sender::Bs)
                                        .and_then(|_| {
                                            expect_field(
                                                inbox.name(),
                                                "episode",
                                                e.episode,
                                                o.episode,
                                            )
                                        })
                                        .and_then(|_| {
                                            expect_field(inbox.name(), "slot", e.slot, after)
                                        })?;
                                    Ok(Some(Vec3::from(e.position)))
                                },
                            )?;
                        }
                        p.act(values, estimate)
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
                let ids: Vec<_> = codes.iter().map(|&c| episode_from_code(c)).collect();
                let b = ids.len();
                let t0 = std::time::Instant::now();
                let out = agent.update_forward(&ids)?;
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
                    &[&out.q_taken, &out.chi, &out.q_target, &out.chi_target],
                )?;
                let (sync, grads_sample) = wait_for(
                    &waitset,
                    &listeners,
                    wire.shutdown(),
                    timeout,
                    || format!("the BS's gradients of update {}", req.update),
                    || -> Result<_, AgentRoleError> {
                        let Some(s) = ports.grads.try_recv()? else {
                            return Ok(None);
                        };
                        let g = *s.user_header();
                        let name = ports.grads.name();
                        g.stamp
                            .check(name, run, Sender::Bs)
                            .and_then(|_| expect_field(name, "update", g.update, req.update))
                            .and_then(|_| expect_field(name, "batch", g.batch as usize, b))
                            .and_then(|_| {
                                check_payload(name, s.payload(), gradients_len(b, t, h))
                            })?;
                        Ok(Some((g.sync_targets == 1, s)))
                    },
                )?;
                let (dq, dchi) = grads_sample.payload().split_at(b * t);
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
) -> Result<Option<Next<S>>, AgentRoleError> {
    if let Some(c) = ports.membership.poll(run)? {
        return Ok(Some(Next::Control(c)));
    }
    if let Some(s) = ports.update.try_recv()? {
        let u = *s.user_header();
        let name = ports.update.name();
        u.stamp.check(name, run, Sender::Bs)?;
        expect_field(name, "payload length", s.payload().len(), u.batch as usize)?;
        return Ok(Some(Next::Update(s)));
    }
    if let Some(s) = ports.obs.try_recv()? {
        let o = *s.user_header();
        let name = ports.obs.name();
        o.stamp.check(name, run, Sender::World)?;
        check_payload(name, s.payload(), obs_len)?;
        return Ok(Some(Next::Obs(s)));
    }
    Ok(None)
}
