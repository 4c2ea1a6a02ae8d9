//! The `bs` role: the cluster's clock. It admits the world and the agents (checking each
//! hello), then runs the schedule of MODEL.md — per epoch, the training episodes with one
//! update after each once the replay holds a batch, then the greedy evaluation episodes —
//! positioning the target every slot, and writes the run's metrics and checkpoints.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use armarl_nn::checkpoint::{CheckpointError, epoch_dir, write_atomic};
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::RunConfig;
use armarl_protocol::codes::{Command, Kind, ProgressWhat, Refusal, ReportsWhat, StatusWhat};
use armarl_protocol::config::Algo;
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::{EpisodeId, RunId};
use armarl_protocol::run_dir::{self, RunDir};
use armarl_protocol::transport::{
    Inbox, Outbox, Transport, TransportError, Waiter, Watch, Wire, attach,
};
use armarl_protocol::wire::agent_to_bs::{Tensors, tensors_len};
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest};
use armarl_protocol::wire::bs_to_launcher::Progress;
use armarl_protocol::wire::membership::{Control, Status};
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::world_to_bs::{REPORT_VALUES, SlotReports};
use armarl_protocol::wire::{Sender, Stamp, WireError, episode_code, expect_field, names};
use armarl_sim_world::motion::ActionSpace;
use armarl_sim_world::observe::ObservationLayout;
use armarl_sim_world::{SlotGeometry, Vec3};
use iceoryx2::port::listener::Listener;

use crate::episode::{Diagnostics, EpisodeScore, FinalEvaluation, SlotFacts, Totals};
use crate::learner::{AgentBatch, BsConfig, BsError, BsLearner};
use crate::positioning::RangeReport;

#[derive(Debug, thiserror::Error)]
pub enum BsRoleError {
    #[error(
        "the BS refused {role}: {what} {} where the BS expects {}",
        what.show(*got),
        what.show(*expected)
    )]
    Refused {
        role: String,
        what: Refusal,
        got: u64,
        expected: u64,
    },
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

/// One epoch's row of `metrics.csv`: only values the seed determines.
#[derive(Debug, Clone, PartialEq)]
pub struct EpochMetrics {
    pub epoch: u64,
    pub train_episodes: u64,
    pub updates: u64,
    pub mean_error_m: f64,
    pub mse_m2: f64,
    pub rmse_m: f64,
    pub mean_reward: f64,
    /// Mean loss of the epoch's updates (NaN if there was none).
    pub loss: f64,
    pub epsilon: f64,
    /// Share of the evaluation's reports that missed the deadline.
    pub deadline_miss_rate: f64,
    /// Constraint violations per evaluation episode.
    pub violations_per_episode: f64,
    /// Mean error over the epoch's training episodes (exploring).
    pub train_mean_error_m: f64,
    /// Update rounds skipped so far because a value was not finite (nobody stepped).
    pub skipped_updates: u64,
    /// Where the evaluation's error came from.
    pub diagnostics: Diagnostics,
}

/// `metrics.csv`'s header: the run's figures, then [`Diagnostics::HEADER`].
pub fn metrics_header() -> String {
    format!(
        "epoch,train_episodes,updates,mean_error_m,mse_m2,rmse_m,mean_reward,loss,epsilon,deadline_miss_rate,violations_per_episode,train_mean_error_m,skipped_updates,{}",
        Diagnostics::HEADER
    )
}

impl EpochMetrics {
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.epoch,
            self.train_episodes,
            self.updates,
            self.mean_error_m,
            self.mse_m2,
            self.rmse_m,
            self.mean_reward,
            self.loss,
            self.epsilon,
            self.deadline_miss_rate,
            self.violations_per_episode,
            self.train_mean_error_m,
            self.skipped_updates,
            self.diagnostics.csv()
        )
    }
}

/// `timing.csv`: wall-clock figures (not determined by the seed). `update_s` is the BS's
/// whole round of the epoch's updates; within it `wait_agents_s` (the agents' forward
/// halves and the wire) and `bs_compute_s`; the agents' backward halves overlap the next
/// episode. `agent_*_s` are the slowest agent's.
pub const TIMING_HEADER: &str = "epoch,elapsed_s,acting_s,update_s,bs_compute_s,wait_agents_s,agent_forward_s,agent_backward_s,updates,slots,updates_per_s,slots_per_s";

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
    tensors: Inbox<S, f32, Tensors>,
    grads: Outbox<S, f32, Gradients>,
}

struct Ports<S: Transport> {
    world_status: Inbox<S, u8, Status>,
    world_control: Outbox<S, u8, Control>,
    agents: Vec<AgentPorts<S>>,
    reports: Inbox<S, f64, SlotReports>,
    estimate: Outbox<S, u8, Estimate>,
    update: Outbox<S, u64, UpdateRequest>,
    progress: Outbox<S, u8, Progress>,
}

/// A process that asked to replace agent `k` (`armarl swap`) and was accepted; it takes
/// over at the next epoch boundary.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    instance: u32,
    kind: Kind,
}

/// Who is who among the agents.
struct Members {
    /// The running process of each index (its hello's instance).
    current: Vec<u32>,
    /// Each index's kind, once its hello is accepted.
    kinds: Vec<Option<Kind>>,
    candidates: Vec<Option<Candidate>>,
    /// Statuses read (while routing replacements' hellos) but not yet consumed.
    stash: Vec<VecDeque<Status>>,
}

struct Ctx<'a, S: Transport> {
    c: &'a RunConfig,
    run: RunId,
    stamp: Stamp,
    ports: &'a Ports<S>,
    waiter: Waiter<'a, S>,
    broadcast_estimate: Cell<bool>,
    members: RefCell<Members>,
    /// Off while the first hellos are read: then the status inboxes are admission's.
    routing: Cell<bool>,
}

impl<S: Transport> Ctx<'_, S> {
    /// Waits for `poll`; meanwhile a replacement's hello is answered at once.
    fn wait<T>(
        &self,
        what: impl Fn() -> String,
        mut poll: impl FnMut() -> Result<Option<T>, BsRoleError>,
    ) -> Result<T, BsRoleError> {
        self.waiter.wait(what, || {
            self.route_statuses()?;
            poll()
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
            instance: self.members.borrow().current[k],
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

    fn stop_all(&self) {
        let stop = self.control(Command::Stop);
        let _ = self.ports.world_control.send(stop, &[]);
        let m = self.members.borrow();
        for (i, a) in self.ports.agents.iter().enumerate() {
            let _ = a.control.send(
                Control {
                    instance: m.current[i],
                    ..stop
                },
                &[],
            );
            if let Some(c) = m.candidates[i] {
                let _ = a.control.send(
                    Control {
                        instance: c.instance,
                        ..stop
                    },
                    &[],
                );
            }
        }
    }

    /// Why the hello of agent `k` (or the world, `k` = agent count) does not fit: the
    /// refusal code, the value expected and the value sent.
    fn misfit(&self, k: usize, hello: &Status) -> Option<(Refusal, u64, u64)> {
        let c = self.c;
        let mut checks: Vec<(Refusal, u64, u64)> = vec![(
            Refusal::Version,
            u64::from(PROTOCOL_VERSION),
            u64::from(hello.stamp.version),
        )];
        if k < c.uav_count() {
            let space = ActionSpace::new(&c.motion, c.fas.ports);
            let layout = ObservationLayout::new(c);
            let expect_kind = match c.learning.algo {
                Algo::Heuristic => Some(Kind::Heuristic),
                Algo::Straight => Some(Kind::Straight),
                // Only a world that plans sends advice: an oracle agent elsewhere is refused.
                Algo::Oracle | Algo::OracleIndependent => Some(Kind::Oracle),
                _ => None,
            };
            // An unknown kind code is refused like a wrong one, naming the code.
            let kind_ok = match (expect_kind, Kind::try_from(hello.kind)) {
                (_, Err(_)) => false,
                (Some(want), Ok(got)) => got == want,
                (None, Ok(got)) => matches!(got, Kind::Gru | Kind::Mlp),
            };
            if !kind_ok {
                checks.push((
                    Refusal::Kind,
                    u64::from(expect_kind.unwrap_or(Kind::Gru).code()),
                    u64::from(hello.kind),
                ));
            }
            checks.push((Refusal::Actions, space.count(k) as u64, hello.actions));
            if expect_kind.is_none() {
                checks.push((Refusal::Chi, c.learning.hidden as u64, u64::from(hello.chi)));
            }
            checks.push((
                Refusal::Observation,
                layout.len(k) as u64,
                u64::from(hello.obs_len),
            ));
        }
        checks.into_iter().find(|(_, e, g)| e != g)
    }

    /// Reads every agent's status inbox: a replacement's hello is answered, statuses of
    /// the running processes and accepted replacements are kept for whoever waits for
    /// them, anything else is logged and dropped.
    fn route_statuses(&self) -> Result<(), BsRoleError> {
        if !self.routing.get() {
            return Ok(());
        }
        for (i, a) in self.ports.agents.iter().enumerate() {
            while let Some(sample) = a.status.try_recv()? {
                let st = *sample.user_header();
                let name = a.status.name();
                let what = match validate::status(name, &st, self.run, Sender::Agent(i as u32)) {
                    Ok(w) => w,
                    Err(e) => {
                        tracing::warn!("dropped a status: {e}");
                        continue;
                    }
                };
                if what == StatusWhat::Join {
                    self.consider_join(i, &st)?;
                    continue;
                }
                let mut m = self.members.borrow_mut();
                let known = st.instance == m.current[i]
                    || m.candidates[i].is_some_and(|c| c.instance == st.instance);
                if known && st.stamp.version == PROTOCOL_VERSION {
                    m.stash[i].push_back(st);
                } else {
                    tracing::warn!(
                        "{name}: dropped status {} of instance {} (running: {})",
                        st.what,
                        st.instance,
                        m.current[i]
                    );
                }
            }
        }
        Ok(())
    }

    /// Answers a replacement's hello: refused (the running agent goes on) or accepted to
    /// take over at the next epoch boundary.
    fn consider_join(&self, k: usize, hello: &Status) -> Result<(), BsRoleError> {
        let role = names::agent_role(k);
        let control = &self.ports.agents[k].control;
        let addressed = |c: Control| Control {
            instance: hello.instance,
            ..c
        };
        let pending = {
            let m = self.members.borrow();
            (hello.instance == m.current[k] || m.candidates[k].is_some()).then_some((
                Refusal::Pending,
                0,
                1,
            ))
        };
        if let Some((reason, expected, got)) = pending.or_else(|| self.misfit(k, hello)) {
            control.send(
                addressed(Control {
                    reason: reason.code(),
                    expected,
                    got,
                    ..self.control(Command::Refuse)
                }),
                &[],
            )?;
            tracing::warn!(
                "refused a replacement of {role}: {reason} {} where {} is expected; {role} goes on",
                reason.show(got),
                reason.show(expected)
            );
            self.progress(Progress {
                what: ProgressWhat::SwapRefused.code(),
                agent: k as u32,
                reason: reason.code(),
                expected,
                got,
                ..Progress::default()
            })?;
            return Ok(());
        }
        control.send(addressed(self.control(Command::Accept)), &[])?;
        tracing::info!(
            "{role}: a {} replacement (instance {}) takes over at the next epoch boundary",
            Kind::describe(u64::from(hello.kind)),
            hello.instance
        );
        self.members.borrow_mut().candidates[k] = Some(Candidate {
            instance: hello.instance,
            // The hello fitted: its kind is an agent's.
            kind: Kind::try_from(hello.kind).unwrap_or(Kind::Gru),
        });
        Ok(())
    }

    /// A kept status of agent `k`'s process `instance` saying `what`, if one arrived.
    fn take_status(&self, k: usize, instance: u32, what: StatusWhat) -> Option<Status> {
        let mut m = self.members.borrow_mut();
        let q = &mut m.stash[k];
        let at = q
            .iter()
            .position(|s| s.instance == instance && s.what == what.code())?;
        q.remove(at)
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
    let (b, t, h) = (
        c.learning.batch_episodes,
        c.motion.episode_slots,
        c.learning.hidden,
    );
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
                        tensors_len(b, t, h) / 2,
                        "bs",
                        &role,
                    )?,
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
        broadcast_estimate: Cell::new(false),
        members: RefCell::new(Members {
            current: vec![0; k],
            kinds: vec![None; k],
            candidates: vec![None; k],
            stash: vec![VecDeque::new(); k],
        }),
        routing: Cell::new(false),
    };
    let result = admit(&mut ctx).and_then(|()| {
        ctx.waiter.timeout = Duration::from_secs_f64(c.cluster.peer_timeout_s);
        ctx.routing.set(true);
        schedule(&ctx, options)
    });
    ctx.stop_all();
    result
}

/// Waits for every hello and answers each; fails on the first refusal.
fn admit<S: Transport>(ctx: &mut Ctx<'_, S>) -> Result<(), BsRoleError> {
    let k = ctx.c.uav_count();
    let mut joined = vec![false; k + 1];
    while joined.iter().any(|j| !j) {
        let (slot, hello) = ctx.wait(
            || {
                let missing: Vec<String> = joined
                    .iter()
                    .enumerate()
                    .filter(|(_, j)| !**j)
                    .map(|(i, _)| {
                        if i == k {
                            "the world".to_string()
                        } else {
                            format!("agent {i}")
                        }
                    })
                    .collect();
                format!("hellos from {}", missing.join(", "))
            },
            || {
                for (i, inbox) in ctx
                    .ports
                    .agents
                    .iter()
                    .map(|a| &a.status)
                    .chain(std::iter::once(&ctx.ports.world_status))
                    .enumerate()
                {
                    if joined[i] {
                        continue;
                    }
                    if let Some(s) = inbox.try_recv()? {
                        return Ok(Some((i, *s.user_header())));
                    }
                }
                Ok(None)
            },
        )?;
        let (role, sender, control) = if slot == k {
            (
                names::WORLD_ROLE.to_string(),
                Sender::World,
                &ctx.ports.world_control,
            )
        } else {
            (
                names::agent_role(slot),
                Sender::Agent(slot as u32),
                &ctx.ports.agents[slot].control,
            )
        };
        if let Err(e) = hello.stamp.check_origin(&role, ctx.run, sender) {
            tracing::warn!("ignored a hello: {e}");
            continue;
        }
        if hello.what != StatusWhat::Hello.code() {
            return Err(BsRoleError::NotHello {
                role,
                what: hello.what,
            });
        }
        let addressed = |c: Control| Control {
            instance: hello.instance,
            ..c
        };
        if let Some((reason, expected, got)) = ctx.misfit(slot, &hello) {
            let refuse = Control {
                reason: reason.code(),
                expected,
                got,
                ..ctx.control(Command::Refuse)
            };
            control.send(addressed(refuse), &[])?;
            tracing::error!(
                "refused {role}: {reason} {} where {} is expected",
                reason.show(got),
                reason.show(expected)
            );
            return Err(BsRoleError::Refused {
                role,
                what: reason,
                got,
                expected,
            });
        }
        control.send(addressed(ctx.control(Command::Accept)), &[])?;
        tracing::info!("{role} joined ({})", Kind::describe(u64::from(hello.kind)));
        joined[slot] = true;
        if slot < k {
            let mut m = ctx.members.borrow_mut();
            m.current[slot] = hello.instance;
            m.kinds[slot] = Kind::try_from(hello.kind).ok();
        }
    }
    ctx.broadcast_estimate.set(broadcasts_estimate(ctx));
    ctx.progress(Progress {
        what: ProgressWhat::Ready.code(),
        ..Progress::default()
    })?;
    Ok(())
}

struct Files {
    metrics: BufWriter<File>,
    timing: BufWriter<File>,
    metrics_path: PathBuf,
    timing_path: PathBuf,
    checkpoints: PathBuf,
    dir: PathBuf,
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> BsRoleError + '_ {
    move |source| BsRoleError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Files {
    /// Fresh files, or (resuming after `epoch`) the existing ones cut back to the rows of
    /// epochs up to `epoch`: rows of an epoch that is to run again go.
    fn open(dir: &Path, resume: Option<u64>) -> Result<Self, BsRoleError> {
        let metrics_path = dir.join(run_dir::METRICS);
        let timing_path = dir.join(run_dir::TIMING);
        let metrics = table(&metrics_path, &metrics_header(), resume)?;
        let timing = table(&timing_path, TIMING_HEADER, resume)?;
        Ok(Self {
            metrics,
            timing,
            metrics_path,
            timing_path,
            checkpoints: dir.join(run_dir::CHECKPOINTS),
            dir: dir.to_path_buf(),
        })
    }

    fn row(&mut self, m: &EpochMetrics, timing: &str) -> Result<(), BsRoleError> {
        writeln!(self.metrics, "{}", m.csv_row()).map_err(io_err(&self.metrics_path))?;
        self.metrics.flush().map_err(io_err(&self.metrics_path))?;
        // On disk before the epoch counts as done (`checkpoints/latest`).
        self.metrics
            .get_ref()
            .sync_data()
            .map_err(io_err(&self.metrics_path))?;
        writeln!(self.timing, "{timing}").map_err(io_err(&self.timing_path))?;
        self.timing.flush().map_err(io_err(&self.timing_path))?;
        Ok(())
    }
}

/// Opens a CSV table for appending: created with `header`, or, resuming after `epoch`,
/// rewritten (atomically) with the rows whose first field is at most `epoch`.
fn table(path: &Path, header: &str, resume: Option<u64>) -> Result<BufWriter<File>, BsRoleError> {
    let mut text = format!("{header}\n");
    if let Some(epoch) = resume {
        let old = std::fs::read_to_string(path).map_err(io_err(path))?;
        let mut lines = old.lines();
        if lines.next() != Some(header) {
            return Err(BsRoleError::Resume {
                path: path.display().to_string(),
                why: format!("its header is not `{header}`"),
            });
        }
        for line in lines {
            let e = line.split(',').next().and_then(|f| f.parse::<u64>().ok());
            match e {
                Some(e) if e <= epoch => {
                    text.push_str(line);
                    text.push('\n');
                }
                Some(_) => {}
                None => {
                    return Err(BsRoleError::Resume {
                        path: path.display().to_string(),
                        why: format!("line `{line}` does not start with an epoch"),
                    });
                }
            }
        }
    }
    write_atomic(path, text.as_bytes()).map_err(io_err(path))?;
    let f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io_err(path))?;
    Ok(BufWriter::new(f))
}

/// Wall-clock time of an epoch's parts.
#[derive(Debug, Default)]
struct Clock {
    acting: Duration,
    update: Duration,
    bs_compute: Duration,
    wait_agents: Duration,
    slots: u64,
    updates: u64,
}

fn schedule<S: Transport>(
    ctx: &Ctx<'_, S>,
    options: &BsRoleOptions,
) -> Result<RunSummary, BsRoleError> {
    let c = ctx.c;
    let learning = c.learning.algo.learns();
    let mut learner = learning.then(|| BsLearner::<f32>::new(BsConfig::from_run(c)));
    let mut files = match &options.run_dir {
        Some(dir) => Some(Files::open(dir, options.resume_epoch)?),
        None => None,
    };
    let mut summary = RunSummary {
        epochs: Vec::new(),
        final_eval: Totals::default(),
    };
    let first = match options.resume_epoch {
        None => 0,
        Some(done) => {
            if let (Some(learner), Some(files)) = (learner.as_mut(), files.as_ref()) {
                let path = checkpoint_path(&files.checkpoints, done);
                let saved = learner.load(&path)?;
                if saved != done {
                    return Err(BsRoleError::Resume {
                        path: path.display().to_string(),
                        why: format!("it holds epoch {saved}, not {done}"),
                    });
                }
            }
            tracing::info!(after_epoch = done, "resuming");
            done + 1
        }
    };
    let mut train_index = first * c.epochs.train_episodes as u64;
    // Update rounds so far (applied and skipped): the number the next round goes out with.
    let mut rounds = learner.as_ref().map_or(0, |l| l.updates + l.skipped);
    for epoch in first..c.epochs.count as u64 {
        let started = Instant::now();
        let mut clock = Clock::default();
        let mut train = Totals::default();
        let mut losses = Vec::new();
        for _ in 0..c.epochs.train_episodes {
            let id = EpisodeId::train(train_index);
            train_index += 1;
            let t0 = Instant::now();
            let score = run_episode(ctx, id)?;
            clock.acting += t0.elapsed();
            clock.slots += score.totals.slots;
            train.add(&score.totals);
            if let Some(learner) = learner.as_mut() {
                learner.store_episode(id, score.rewards);
                if let Some(ids) = learner.sample_batch() {
                    let t1 = Instant::now();
                    let loss = update(ctx, learner, &ids, rounds, &mut clock)?;
                    clock.update += t1.elapsed();
                    clock.updates += 1;
                    losses.extend(loss);
                    rounds += 1;
                }
            }
            ctx.progress(Progress {
                what: ProgressWhat::Episode.code(),
                epoch,
                episodes: train_index,
                updates: rounds,
                ..Progress::default()
            })?;
        }
        let mut eval = Totals::default();
        for e in 0..c.epochs.eval_episodes as u64 {
            let t0 = Instant::now();
            let score = run_episode(ctx, EpisodeId::eval(e))?;
            clock.acting += t0.elapsed();
            clock.slots += score.totals.slots;
            eval.add(&score.totals);
        }
        let saved = checkpoint(ctx, learner.as_ref(), files.as_ref(), epoch)?;
        swap_in(ctx, epoch)?;
        let epsilon = saved.first().map(|s| s.epsilon).unwrap_or(0.0);
        let (updates, skipped_updates) =
            learner.as_ref().map_or((0, 0), |l| (l.updates, l.skipped));
        let slowest = |f: fn(&Status) -> f64| saved.iter().map(f).fold(0.0, f64::max);
        let mse = eval.mse_m2();
        let metrics = EpochMetrics {
            epoch,
            train_episodes: train_index,
            updates,
            mean_error_m: eval.mean_error_m(),
            mse_m2: mse,
            rmse_m: mse.sqrt(),
            mean_reward: eval.mean_reward(),
            loss: if losses.is_empty() {
                f64::NAN
            } else {
                losses.iter().sum::<f64>() / losses.len() as f64
            },
            epsilon,
            deadline_miss_rate: eval.miss_rate(),
            violations_per_episode: eval.violations_per_episode(),
            train_mean_error_m: train.mean_error_m(),
            skipped_updates,
            diagnostics: Diagnostics::of(&eval),
        };
        let elapsed = started.elapsed().as_secs_f64();
        let timing = format!(
            "{epoch},{elapsed:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{:.3},{:.1}",
            clock.acting.as_secs_f64(),
            clock.update.as_secs_f64(),
            clock.bs_compute.as_secs_f64(),
            clock.wait_agents.as_secs_f64(),
            slowest(|s| s.forward_s),
            slowest(|s| s.backward_s),
            clock.updates,
            clock.slots,
            clock.updates as f64 / clock.update.as_secs_f64().max(1e-9),
            clock.slots as f64 / clock.acting.as_secs_f64().max(1e-9),
        );
        if let Some(f) = files.as_mut() {
            f.row(&metrics, &timing)?;
            finish_epoch(&f.checkpoints, epoch)?;
        }
        tracing::info!(
            epoch,
            mean_error_m = metrics.mean_error_m,
            epsilon,
            updates,
            "epoch done"
        );
        ctx.progress(Progress {
            what: ProgressWhat::Epoch.code(),
            epoch,
            episodes: train_index,
            updates,
            mean_error: metrics.mean_error_m,
            epsilon,
            skipped: skipped_updates,
            ..Progress::default()
        })?;
        summary.epochs.push(metrics);
    }
    // The final evaluation: the greedy policy on the run's own fixed stream of episodes.
    // A cluster restarted during it starts again after the last epoch and plays it anew.
    let mut final_eval = Totals::default();
    for id in crate::episode::final_ids(c) {
        final_eval.add(&run_episode(ctx, id)?.totals);
    }
    if let Some(f) = files.as_ref() {
        let path = f.dir.join(run_dir::FINAL_EVAL);
        write_atomic(&path, FinalEvaluation::of(&final_eval).csv().as_bytes())
            .map_err(io_err(&path))?;
    }
    tracing::info!(
        episodes = final_eval.episodes,
        mse_m2 = final_eval.mse_m2(),
        "final evaluation done"
    );
    summary.final_eval = final_eval;
    ctx.progress(Progress {
        what: ProgressWhat::Done.code(),
        epoch: c.epochs.count as u64,
        episodes: train_index,
        updates: rounds,
        ..Progress::default()
    })?;
    Ok(summary)
}

/// Runs one episode through the world and the agents; returns its score.
fn run_episode<S: Transport>(ctx: &Ctx<'_, S>, id: EpisodeId) -> Result<EpisodeScore, BsRoleError> {
    let code = episode_code(id);
    ctx.ports.world_control.send(
        Control {
            episode: code,
            ..ctx.control(Command::RunEpisode)
        },
        &[],
    )?;
    let reports = &ctx.ports.reports;
    let mut score: Option<EpisodeScore> = None;
    let mut next_slot = 0u32;
    let mut delivered = Vec::new();
    loop {
        let (header, done) = ctx.wait(
            || format!("the world's reports of slot {next_slot}"),
            || {
                let Some(s) = reports.try_recv()? else {
                    return Ok(None);
                };
                let r = *s.user_header();
                let name = reports.name();
                let what = validate::reports(
                    name,
                    &r,
                    s.payload(),
                    ctx.run,
                    (code, next_slot),
                    ctx.c.uav_count(),
                )?;
                let begun = score.is_some();
                if (what == ReportsWhat::Begin) == begun {
                    return Err(WireError::Field {
                        service: name.into(),
                        field: "what",
                        got: r.what.to_string(),
                        expected: if begun { "a slot" } else { "the begin" }.into(),
                    }
                    .into());
                }
                if what == ReportsWhat::Begin {
                    return Ok(Some((r, false)));
                }
                delivered.clear();
                for v in s.payload().chunks_exact(REPORT_VALUES) {
                    delivered.push(RangeReport {
                        position: Vec3::new(v[2], v[3], v[4]),
                        range_m: v[1],
                        sigma_m: v[5],
                    });
                }
                Ok(Some((r, r.done == 1)))
            },
        )?;
        let passive = ctx.c.geometry.passive_start.len() as u64;
        let position = match score.as_mut() {
            None => {
                let s = EpisodeScore::new(ctx.c, Vec3::from(header.active));
                let p = s.estimate();
                score = Some(s);
                p
            }
            Some(s) => {
                next_slot += 1;
                s.slot(&SlotFacts {
                    active: Vec3::from(header.active),
                    delivered: &delivered,
                    truth: Vec3::from(header.truth),
                    sent: passive,
                    missed: u64::from(header.missed),
                    violations: header.violations,
                    geometry: SlotGeometry {
                        predicted_mse_m2: (header.predicted_mse_m2 >= 0.0)
                            .then_some(header.predicted_mse_m2),
                        active_to_target_m: header.active_to_target_m,
                        passive_to_target_m: header.passive_to_target_m,
                        passive_to_bs_m: header.passive_to_bs_m,
                    },
                })
            }
        };
        if ctx.broadcast_estimate.get() && !done {
            ctx.ports.estimate.send(
                Estimate {
                    stamp: ctx.stamp,
                    episode: code,
                    slot: if header.what == ReportsWhat::Begin.code() {
                        u32::MAX
                    } else {
                        header.slot
                    },
                    _pad: 0,
                    position: position.into(),
                },
                &[],
            )?;
        }
        if done {
            break;
        }
    }
    Ok(score.expect("the episode began"))
}

/// One update: the batch out, every agent's tensors in, the BS's step, the gradients out.
/// Returns the loss, or None when a value was not finite: then nobody steps (the agents are
/// told so instead of getting gradients) and the round is counted as skipped.
fn update<S: Transport>(
    ctx: &Ctx<'_, S>,
    learner: &mut BsLearner<f32>,
    ids: &[EpisodeId],
    update_no: u64,
    clock: &mut Clock,
) -> Result<Option<f64>, BsRoleError> {
    let (t, h) = (ctx.c.motion.episode_slots, ctx.c.learning.hidden);
    let b = ids.len();
    let codes: Vec<u64> = ids.iter().map(|&id| episode_code(id)).collect();
    ctx.ports.update.send(
        UpdateRequest {
            stamp: ctx.stamp,
            update: update_no,
            batch: b as u32,
            _pad: 0,
        },
        &[&codes],
    )?;
    let t0 = Instant::now();
    let want = UpdateShape {
        update: update_no,
        batch: b,
        slots: t,
        chi: h,
    };
    let mut samples: Vec<Option<_>> = ctx.ports.agents.iter().map(|_| None).collect();
    let mut finite = true;
    ctx.wait(
        || format!("the agents' tensors of update {update_no}"),
        || {
            for (i, a) in ctx.ports.agents.iter().enumerate() {
                if samples[i].is_some() {
                    continue;
                }
                if let Some(s) = a.tensors.try_recv()? {
                    let ok = validate::tensors(
                        a.tensors.name(),
                        s.user_header(),
                        s.payload(),
                        ctx.run,
                        i,
                        want,
                    )?;
                    if !ok {
                        tracing::warn!(
                            update = update_no,
                            "{}: a value is not finite; the update is skipped",
                            a.tensors.name()
                        );
                    }
                    finite &= ok;
                    samples[i] = Some(s);
                }
            }
            Ok(samples.iter().all(Option::is_some).then_some(()))
        },
    )?;
    clock.wait_agents += t0.elapsed();
    let t1 = Instant::now();
    let (bt, bth) = (b * t, b * t * h);
    let batches: Vec<AgentBatch<'_, f32>> = samples
        .iter()
        .flatten()
        .map(|s| {
            let p = s.payload();
            AgentBatch {
                q_taken: &p[..bt],
                chi: &p[bt..bt + bth],
                q_target: &p[bt + bth..2 * bt + bth],
                chi_target: &p[2 * bt + bth..],
            }
        })
        .collect();
    let upd = match learner.update(ids, &batches) {
        Ok(u) => Some(u),
        Err(e) if e.is_non_finite() => {
            if finite {
                tracing::warn!(update = update_no, "{e}; the update is skipped");
            }
            None
        }
        Err(e) => return Err(e.into()),
    };
    drop(batches);
    drop(samples);
    clock.bs_compute += t1.elapsed();
    let header = Gradients {
        stamp: ctx.stamp,
        update: update_no,
        batch: b as u32,
        slots: t as u32,
        chi: h as u32,
        ..Gradients::default()
    };
    for (i, a) in ctx.ports.agents.iter().enumerate() {
        match &upd {
            Some(u) => a.grads.send(
                Gradients {
                    sync_targets: u32::from(u.sync_targets),
                    ..header
                },
                &[&u.output.dq[i], &u.output.dchi[i]],
            )?,
            None => a.grads.send(
                Gradients {
                    skipped: 1,
                    ..header
                },
                &[],
            )?,
        }
    }
    Ok(upd.map(|u| u.output.loss))
}

/// The file the BS's checkpoint of `epoch` goes in.
pub fn checkpoint_path(dir: &Path, epoch: u64) -> PathBuf {
    epoch_dir(dir, epoch).join("bs.safetensors")
}

/// Every learner saves what it carries into the next epoch; returns the agents'
/// acknowledgements (with their ε: all agents act the same number of training steps).
/// The epoch counts as done only once [`finish_epoch`] has run.
fn checkpoint<S: Transport>(
    ctx: &Ctx<'_, S>,
    learner: Option<&BsLearner<f32>>,
    files: Option<&Files>,
    epoch: u64,
) -> Result<Vec<Status>, BsRoleError> {
    let k = ctx.ports.agents.len();
    for (i, a) in ctx.ports.agents.iter().enumerate() {
        a.control.send(
            Control {
                epoch,
                ..ctx.agent_control(i, Command::Checkpoint)
            },
            &[],
        )?;
    }
    if let (Some(learner), Some(files)) = (learner, files) {
        learner.save(&checkpoint_path(&files.checkpoints, epoch), epoch)?;
    }
    let mut saved: Vec<Option<Status>> = vec![None; k];
    ctx.wait(
        || format!("the agents' checkpoints of epoch {epoch}"),
        || {
            for i in 0..k {
                if saved[i].is_some() {
                    continue;
                }
                let current = ctx.members.borrow().current[i];
                if let Some(st) = ctx.take_status(i, current, StatusWhat::Saved) {
                    let name = ctx.ports.agents[i].status.name();
                    expect_field(name, "epoch", st.epoch, epoch)?;
                    saved[i] = Some(st);
                }
            }
            Ok(saved.iter().all(Option::is_some).then_some(()))
        },
    )?;
    Ok(saved.into_iter().flatten().collect())
}

/// The agents accepted as replacements take over: each loads the UAV's state of `epoch`
/// (just saved by the agent it replaces) and saves itself as that epoch's checkpoint; then
/// the replaced agent is stopped.
fn swap_in<S: Transport>(ctx: &Ctx<'_, S>, epoch: u64) -> Result<(), BsRoleError> {
    ctx.route_statuses()?;
    for i in 0..ctx.ports.agents.len() {
        let Some(cand) = ctx.members.borrow_mut().candidates[i].take() else {
            continue;
        };
        let control = &ctx.ports.agents[i].control;
        control.send(
            Control {
                epoch,
                instance: cand.instance,
                ..ctx.control(Command::Activate)
            },
            &[],
        )?;
        // Until it says ACTIVE its statuses are still kept as a candidate's.
        ctx.members.borrow_mut().candidates[i] = Some(cand);
        let st = ctx.wait(
            || format!("agent {i}'s replacement taking over at epoch {epoch}"),
            || Ok(ctx.take_status(i, cand.instance, StatusWhat::Active)),
        )?;
        expect_field(ctx.ports.agents[i].status.name(), "epoch", st.epoch, epoch)?;
        control.send(ctx.agent_control(i, Command::Stop), &[])?;
        {
            let mut m = ctx.members.borrow_mut();
            m.candidates[i] = None;
            m.current[i] = cand.instance;
            m.kinds[i] = Some(cand.kind);
        }
        tracing::info!(
            "agent {i} is now a {} (instance {}) from epoch {}",
            cand.kind,
            cand.instance,
            epoch + 1
        );
        ctx.progress(Progress {
            what: ProgressWhat::Swapped.code(),
            agent: i as u32,
            epoch,
            got: u64::from(cand.kind.code()),
            ..Progress::default()
        })?;
    }
    ctx.broadcast_estimate.set(broadcasts_estimate(ctx));
    Ok(())
}

/// Whether the agents are sent the BS's estimate after each slot: a heuristic agent steers
/// by it, and with `learning.observe_estimate` every learner sees it.
fn broadcasts_estimate<S: Transport>(ctx: &Ctx<'_, S>) -> bool {
    ctx.c.learning.observe_estimate || ctx.members.borrow().kinds.contains(&Some(Kind::Heuristic))
}

/// Marks `epoch` done: `checkpoints/latest` names it (written atomically), and the
/// checkpoints of two epochs back are removed.
fn finish_epoch(checkpoints: &Path, epoch: u64) -> Result<(), BsRoleError> {
    std::fs::create_dir_all(checkpoints).map_err(io_err(checkpoints))?;
    let latest = checkpoints.join(run_dir::LATEST);
    write_atomic(&latest, format!("{epoch}\n").as_bytes()).map_err(io_err(&latest))?;
    if epoch >= 2 {
        let old = epoch_dir(checkpoints, epoch - 2);
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
        }
    }
    Ok(())
}

/// The last finished epoch of a run folder's checkpoints (`checkpoints/latest`), if any.
pub fn latest_epoch(run_dir: &Path) -> Result<Option<u64>, BsRoleError> {
    let path = RunDir::new(run_dir).latest();
    match std::fs::read_to_string(&path) {
        Ok(text) => text
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| BsRoleError::Resume {
                path: path.display().to_string(),
                why: format!("`{}` is not an epoch number", text.trim()),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(BsRoleError::Io {
            path: path.display().to_string(),
            source,
        }),
    }
}
