//! The `bs` role: the cluster's clock. It admits the world and the agents (checking each
//! hello), then runs the schedule of MODEL.md — per epoch, the training episodes with one
//! update after each once the replay holds a batch, then the greedy evaluation episodes —
//! positioning the target every slot, and writes the run's metrics and checkpoints.

//!
//! Its parts, each a file: [`admission`] (hellos, replacements, the hand-over), the
//! [`schedule`] (epochs, evaluations, checkpoints, the final evaluation), [`acting`] (one
//! episode through the world), [`update`] (one update round with the agents) and [`files`]
//! (the tables and checkpoint folders in the run folder). They share one context, `Ctx`.

mod acting;
mod admission;
mod files;
mod schedule;
mod update;

use std::path::PathBuf;
use std::time::Duration;

use armarl_nn::checkpoint::CheckpointError;
use armarl_protocol::RunConfig;
use armarl_protocol::codes::{Command, Misfit};
use armarl_protocol::config::Split;
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{
    Inbox, Outbox, Transport, TransportError, Waiter, Watch, Wire, attach,
};
use armarl_protocol::wire::agent_to_bs::{ActingTensors, Tensors};
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest};
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::membership::{Control, Status};
use armarl_protocol::wire::validate::UpdateShape;
use armarl_protocol::wire::world_to_bs::{Report, SlotReports};
use armarl_protocol::wire::{Sender, Stamp, WireError, names};
use iceoryx2::port::listener::Listener;

use crate::episode::Totals;
use crate::learner::BsError;
use admission::Member;
pub use files::{EpochMetrics, TIMING_HEADER, checkpoint_path, latest_epoch, metrics_header};

#[derive(Debug, thiserror::Error)]
pub enum BsRoleError {
    #[error("the BS refused {role}: {misfit}")]
    Refused { role: String, misfit: Misfit },
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error(transparent)]
    Learner(#[from] BsError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("writing {path}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("resuming from {path}: {why}")]
    Resume { path: String, why: String },
    #[error("{role} said status {what} where a hello was expected")]
    NotHello { role: String, what: u32 },
}

impl BsRoleError {
    /// Whether the launcher starts the BS again ([`Disposition`]).
    pub fn disposition(&self) -> Disposition {
        match self {
            BsRoleError::Refused { .. }
            | BsRoleError::Resume { .. }
            | BsRoleError::Checkpoint(_) => Disposition::Fatal,
            BsRoleError::Wire(e) => e.disposition(),
            BsRoleError::Transport(e) => e.disposition(),
            BsRoleError::Learner(_) | BsRoleError::Io { .. } | BsRoleError::NotHello { .. } => {
                Disposition::Restart
            }
        }
    }
}

/// Where the BS writes the run's results.
#[derive(Debug, Clone, Default)]
pub struct BsRoleOptions {
    /// The run folder: `metrics.csv`, `timing.csv`, `checkpoints/`. None: nothing written.
    pub run_dir: Option<PathBuf>,
    /// Continue after this epoch, from its checkpoints (a restarted or resumed run):
    /// `metrics.csv` keeps its rows up to that epoch and the next epoch runs again.
    pub resume_epoch: Option<u64>,
}

/// What the BS reports when the run is done.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub epochs: Vec<EpochMetrics>,
    /// The final evaluation's tallies.
    pub final_eval: Totals,
}

struct AgentPorts<S: Transport> {
    status: Inbox<S, u8, Status>,
    control: Outbox<S, u8, Control>,
    /// Encoded at the run's `wire.precision` (`protocol::wire::precision`).
    tensors: Inbox<S, u8, Tensors>,
    grads: Outbox<S, u8, Gradients>,
    /// The agent's values of each training episode, with `learning.split = "acting"`.
    acting: Option<Inbox<S, u8, ActingTensors>>,
}

struct Ports<S: Transport> {
    world_status: Inbox<S, u8, Status>,
    world_control: Outbox<S, u8, Control>,
    agents: Vec<AgentPorts<S>>,
    reports: Inbox<S, Report, SlotReports>,
    estimate: Outbox<S, u8, Estimate>,
    update: Outbox<S, u64, UpdateRequest>,
    progress: Outbox<S, u8, Progress>,
}

/// What every part of the BS's loop works with. Only the BS's own thread touches it, and
/// each part takes it by `&mut` (a wait's poll is handed it too).
struct Ctx<'a, S: Transport> {
    c: &'a RunConfig,
    run: RunId,
    stamp: Stamp,
    ports: &'a Ports<S>,
    waiter: Waiter<'a, S>,
    broadcast_estimate: bool,
    members: Vec<Member>,
    /// Off while the first hellos are read: then the status inboxes are admission's.
    routing: bool,
}

impl<S: Transport> Ctx<'_, S> {
    /// Waits for `poll`; meanwhile a replacement's hello is answered at once.
    fn wait<T>(
        &mut self,
        what: impl Fn() -> String,
        mut poll: impl FnMut(&mut Self) -> Result<Option<T>, BsRoleError>,
    ) -> Result<T, BsRoleError> {
        let waiter = self.waiter;
        waiter.wait(what, || {
            self.route_statuses()?;
            poll(self)
        })
    }

    fn control(&self, command: Command) -> Control {
        Control {
            stamp: self.stamp,
            command: command.code(),
            ..Control::default()
        }
    }

    /// A command to the running process of agent `k`.
    fn agent_control(&self, k: usize, command: Command) -> Control {
        Control {
            instance: self.members[k].current,
            ..self.control(command)
        }
    }

    fn progress(&self, p: Progress) -> Result<(), TransportError> {
        self.ports.progress.send(
            Progress {
                stamp: self.stamp,
                ..p
            },
            &[],
        )
    }

    /// Tells every role to stop: the world, each agent, each accepted replacement.
    fn stop_all(&self) {
        let stop = self.control(Command::Stop);
        let _ = self.ports.world_control.send(stop, &[]);
        for (a, m) in self.ports.agents.iter().zip(&self.members) {
            let instances = std::iter::once(m.current).chain(m.candidate.map(|c| c.instance));
            for instance in instances {
                let _ = a.control.send(Control { instance, ..stop }, &[]);
            }
        }
    }
}

/// Runs the whole schedule, then tells every role to stop.
pub fn run<S: Transport>(
    c: &RunConfig,
    wire: &Wire<S>,
    options: &BsRoleOptions,
) -> Result<RunSummary, BsRoleError> {
    // A peer that dies without closing its node (SIGKILL, a crash) fails the BS within a
    // second, naming it, and its stale resources are removed.
    wire.watch(Watch::Everyone);
    let run = wire.run();
    let k = c.uav_count();
    let (b, t) = (c.learning.batch_episodes, c.motion.episode_slots);
    let ports = Ports {
        // Each role's control publisher exists before its status subscriber: a role that
        // sees the subscriber connects to the publisher before it says hello.
        world_control: wire.outbox(
            &names::control(run, names::WORLD_ROLE),
            0,
            "bs",
            names::WORLD_ROLE,
        )?,
        world_status: wire.inbox(&names::status(run, names::WORLD_ROLE))?,
        agents: (0..k)
            .map(|i| {
                let role = names::agent_role(i);
                Ok(AgentPorts {
                    control: wire.outbox(&names::control(run, &role), 0, "bs", &role)?,
                    status: wire.inbox(&names::status(run, &role))?,
                    tensors: wire.inbox(&names::tensors(run, i))?,
                    grads: wire.outbox(
                        &names::grads(run, i),
                        UpdateShape::new(c, 0, b).gradients_bytes(),
                        "bs",
                        &role,
                    )?,
                    acting: (c.learning.algo.learns() && c.learning.split == Split::Acting)
                        .then(|| wire.inbox(&names::acting(run, i)))
                        .transpose()?,
                })
            })
            .collect::<Result<_, TransportError>>()?,
        reports: wire.inbox(&names::reports(run, t))?,
        estimate: wire.outbox(&names::estimate(run, k), 0, "bs", "agents")?,
        update: wire.outbox(&names::update(run, k), b, "bs", "agents")?,
        progress: wire.outbox(&names::progress(run), 0, "bs", "launcher")?,
    };
    let waitset = wire.waitset()?;
    let mut listeners: Vec<&Listener<S>> =
        vec![ports.world_status.listener(), ports.reports.listener()];
    for a in &ports.agents {
        listeners.push(a.status.listener());
        listeners.push(a.tensors.listener());
        listeners.extend(a.acting.as_ref().map(|i| i.listener()));
    }
    let _guards = attach(&waitset, &listeners)?;
    let mut ctx = Ctx {
        c,
        run,
        stamp: Stamp::new(run, Sender::Bs),
        ports: &ports,
        waiter: Waiter {
            waitset: &waitset,
            listeners: &listeners,
            wire,
            timeout: Duration::from_secs_f64(c.cluster.hello_timeout_s),
        },
        broadcast_estimate: false,
        members: (0..k).map(|_| Member::default()).collect(),
        routing: false,
    };
    let result = ctx.admit().and_then(|()| {
        ctx.waiter.timeout = Duration::from_secs_f64(c.cluster.peer_timeout_s);
        ctx.routing = true;
        ctx.schedule(options)
    });
    ctx.stop_all();
    result
}
