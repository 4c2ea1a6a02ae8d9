//! The `bs` role: the cluster's clock. It admits the world and the agents (checking each
//! hello), then runs the schedule of MODEL.md — per epoch, the training episodes with one
//! update after each once the replay holds a batch, then the greedy evaluation episodes —
//! positioning the target every slot, and writes the run's metrics and checkpoints.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use armarl_nn::checkpoint::{CheckpointError, epoch_dir};
use armarl_protocol::PROTOCOL_VERSION;
use armarl_protocol::RunConfig;
use armarl_protocol::config::Algo;
use armarl_protocol::ids::{EpisodeId, RunId};
use armarl_protocol::transport::{
    Inbox, Outbox, Transport, TransportError, Wire, attach, wait_for,
};
use armarl_protocol::wire::agent_to_bs::{Tensors, tensors_len};
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest};
use armarl_protocol::wire::bs_to_launcher::{self, Progress};
use armarl_protocol::wire::membership::{Control, Status, command, kind, refusal, status};
use armarl_protocol::wire::world_to_bs::{REPORT_VALUES, SlotReports, what};
use armarl_protocol::wire::{
    Sender, Stamp, WireError, check_payload, episode_code, expect_field, names,
};
use armarl_sim_world::Vec3;
use armarl_sim_world::motion::ActionSpace;
use armarl_sim_world::observe::ObservationLayout;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::WaitSet;

use crate::episode::{EpisodeScore, Totals};
use crate::learner::{AgentBatch, BsConfig, BsError, BsLearner};

#[derive(Debug, thiserror::Error)]
pub enum BsRoleError {
    #[error("the BS refused {role}: {what} {got} where the BS expects {expected}")]
    Refused {
        role: String,
        what: &'static str,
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
    #[error("{role} said status {what} where a hello was expected")]
    NotHello { role: String, what: u32 },
}

/// Where the BS writes the run's results.
#[derive(Debug, Clone, Default)]
pub struct BsRoleOptions {
    /// The run folder: `metrics.csv`, `timing.csv`, `checkpoints/`. None: nothing written.
    pub run_dir: Option<PathBuf>,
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
}

pub const METRICS_HEADER: &str = "epoch,train_episodes,updates,mean_error_m,mse_m2,rmse_m,mean_reward,loss,epsilon,deadline_miss_rate,violations_per_episode,train_mean_error_m";

impl EpochMetrics {
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}",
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
            self.train_mean_error_m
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

struct Ctx<'a, S: Transport> {
    c: &'a RunConfig,
    wire: &'a Wire<S>,
    run: RunId,
    stamp: Stamp,
    ports: &'a Ports<S>,
    waitset: &'a WaitSet<S>,
    listeners: &'a [&'a Listener<S>],
    timeout: Duration,
    broadcast_estimate: bool,
}

impl<S: Transport> Ctx<'_, S> {
    fn wait<T>(
        &self,
        what: impl Fn() -> String,
        poll: impl FnMut() -> Result<Option<T>, BsRoleError>,
    ) -> Result<T, BsRoleError> {
        wait_for(
            self.waitset,
            self.listeners,
            self.wire.shutdown(),
            self.timeout,
            what,
            poll,
        )
    }

    fn control(&self, command: u32) -> Control {
        Control {
            stamp: self.stamp,
            command,
            ..Control::default()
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
        let stop = self.control(command::STOP);
        let _ = self.ports.world_control.send(stop, &[]);
        for a in &self.ports.agents {
            let _ = a.control.send(stop, &[]);
        }
    }
}

/// Runs the whole schedule, then tells every role to stop.
pub fn run<S: Transport>(
    c: &RunConfig,
    wire: &Wire<S>,
    options: &BsRoleOptions,
) -> Result<RunSummary, BsRoleError> {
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
        wire,
        run,
        stamp: Stamp::new(run, Sender::Bs),
        ports: &ports,
        waitset: &waitset,
        listeners: &listeners,
        timeout: Duration::from_secs_f64(c.cluster.hello_timeout_s),
        broadcast_estimate: false,
    };
    let result = admit(&mut ctx).and_then(|()| {
        ctx.timeout = Duration::from_secs_f64(c.cluster.peer_timeout_s);
        schedule(&ctx, options)
    });
    ctx.stop_all();
    result
}

/// Waits for every hello and answers each; fails on the first refusal.
fn admit<S: Transport>(ctx: &mut Ctx<'_, S>) -> Result<(), BsRoleError> {
    let c = ctx.c;
    let k = c.uav_count();
    let space = ActionSpace::new(&c.motion, c.fas.ports);
    let layout = ObservationLayout {
        csi: c.fas.csi,
        paths: c.report.paths,
        ports: c.fas.ports,
    };
    let expect_kind = match c.learning.algo {
        Algo::Heuristic => Some(kind::HEURISTIC),
        _ => None,
    };
    let mut joined = vec![false; k + 1];
    let mut kinds = vec![0; k];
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
        if hello.what != status::HELLO {
            return Err(BsRoleError::NotHello {
                role,
                what: hello.what,
            });
        }
        let mut checks: Vec<(u32, u64, u64)> = vec![(
            refusal::VERSION,
            u64::from(PROTOCOL_VERSION),
            u64::from(hello.stamp.version),
        )];
        if slot < k {
            let learned = hello.kind != kind::HEURISTIC;
            let kind_ok = match expect_kind {
                Some(want) => hello.kind == want,
                None => hello.kind == kind::GRU || hello.kind == kind::MLP,
            };
            if !kind_ok {
                checks.push((
                    refusal::KIND,
                    u64::from(expect_kind.unwrap_or(kind::GRU)),
                    u64::from(hello.kind),
                ));
            }
            checks.push((refusal::ACTIONS, space.count(slot) as u64, hello.actions));
            if learned {
                checks.push((refusal::CHI, c.learning.hidden as u64, u64::from(hello.chi)));
            }
            checks.push((
                refusal::OBSERVATION,
                layout.len(slot) as u64,
                u64::from(hello.obs_len),
            ));
            kinds[slot] = hello.kind;
        }
        if let Some(&(reason, expected, got)) = checks.iter().find(|(_, e, g)| e != g) {
            let refuse = Control {
                reason,
                expected,
                got,
                ..ctx.control(command::REFUSE)
            };
            control.send(refuse, &[])?;
            let what = refusal::what(reason);
            let shown = |v: u64| {
                if reason == refusal::KIND {
                    kind::name(v as u32).to_string()
                } else {
                    v.to_string()
                }
            };
            tracing::error!(
                "refused {role}: {what} {} where {} is expected",
                shown(got),
                shown(expected)
            );
            return Err(BsRoleError::Refused {
                role,
                what,
                got,
                expected,
            });
        }
        control.send(ctx.control(command::ACCEPT), &[])?;
        tracing::info!("{role} joined ({})", kind::name(hello.kind));
        joined[slot] = true;
    }
    ctx.broadcast_estimate = kinds.contains(&kind::HEURISTIC);
    ctx.progress(Progress {
        what: bs_to_launcher::what::READY,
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
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> BsRoleError + '_ {
    move |source| BsRoleError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Files {
    fn create(dir: &Path) -> Result<Self, BsRoleError> {
        let metrics_path = dir.join("metrics.csv");
        let timing_path = dir.join("timing.csv");
        let mut metrics =
            BufWriter::new(File::create(&metrics_path).map_err(io_err(&metrics_path))?);
        let mut timing = BufWriter::new(File::create(&timing_path).map_err(io_err(&timing_path))?);
        writeln!(metrics, "{METRICS_HEADER}").map_err(io_err(&metrics_path))?;
        writeln!(timing, "{TIMING_HEADER}").map_err(io_err(&timing_path))?;
        Ok(Self {
            metrics,
            timing,
            metrics_path,
            timing_path,
            checkpoints: dir.join("checkpoints"),
        })
    }

    fn row(&mut self, m: &EpochMetrics, timing: &str) -> Result<(), BsRoleError> {
        writeln!(self.metrics, "{}", m.csv_row()).map_err(io_err(&self.metrics_path))?;
        self.metrics.flush().map_err(io_err(&self.metrics_path))?;
        writeln!(self.timing, "{timing}").map_err(io_err(&self.timing_path))?;
        self.timing.flush().map_err(io_err(&self.timing_path))?;
        Ok(())
    }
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
    let learning = c.learning.algo != Algo::Heuristic;
    let mut learner = learning.then(|| BsLearner::<f32>::new(BsConfig::from_run(c)));
    let mut files = match &options.run_dir {
        Some(dir) => Some(Files::create(dir)?),
        None => None,
    };
    let mut summary = RunSummary { epochs: Vec::new() };
    let mut train_index = 0u64;
    let mut updates = 0u64;
    for epoch in 0..c.epochs.count as u64 {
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
                    let loss = update(ctx, learner, &ids, updates, &mut clock)?;
                    clock.update += t1.elapsed();
                    clock.updates += 1;
                    losses.push(loss);
                    updates += 1;
                }
            }
            ctx.progress(Progress {
                what: bs_to_launcher::what::EPISODE,
                epoch,
                episodes: train_index,
                updates,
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
        let epsilon = saved.first().map(|s| s.epsilon).unwrap_or(0.0);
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
        }
        tracing::info!(
            epoch,
            mean_error_m = metrics.mean_error_m,
            epsilon,
            updates,
            "epoch done"
        );
        ctx.progress(Progress {
            what: bs_to_launcher::what::EPOCH,
            epoch,
            episodes: train_index,
            updates,
            mean_error: metrics.mean_error_m,
            epsilon,
            ..Progress::default()
        })?;
        summary.epochs.push(metrics);
    }
    ctx.progress(Progress {
        what: bs_to_launcher::what::DONE,
        epoch: c.epochs.count as u64,
        episodes: train_index,
        updates,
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
            ..ctx.control(command::RUN_EPISODE)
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
                r.stamp
                    .check(name, ctx.run, Sender::World)
                    .and_then(|_| expect_field(name, "episode", r.episode, code))
                    .map_err(BsRoleError::from)?;
                if r.what == what::BEGIN {
                    expect_field(name, "slot", next_slot, 0).map_err(BsRoleError::from)?;
                    return Ok(Some((r, false)));
                }
                expect_field(name, "slot", r.slot, next_slot)
                    .and_then(|_| {
                        check_payload(name, s.payload(), r.delivered as usize * REPORT_VALUES)
                    })
                    .map_err(BsRoleError::from)?;
                delivered.clear();
                for v in s.payload().chunks_exact(REPORT_VALUES) {
                    delivered.push((Vec3::new(v[2], v[3], v[4]), v[1]));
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
                s.slot(
                    Vec3::from(header.active),
                    delivered.iter().copied(),
                    Vec3::from(header.truth),
                    passive,
                    u64::from(header.missed),
                    header.violations,
                )
            }
        };
        if ctx.broadcast_estimate && !done {
            ctx.ports.estimate.send(
                Estimate {
                    stamp: ctx.stamp,
                    episode: code,
                    slot: if header.what == what::BEGIN {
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
fn update<S: Transport>(
    ctx: &Ctx<'_, S>,
    learner: &mut BsLearner<f32>,
    ids: &[EpisodeId],
    update_no: u64,
    clock: &mut Clock,
) -> Result<f64, BsRoleError> {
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
    let mut samples: Vec<Option<_>> = ctx.ports.agents.iter().map(|_| None).collect();
    ctx.wait(
        || format!("the agents' tensors of update {update_no}"),
        || {
            for (i, a) in ctx.ports.agents.iter().enumerate() {
                if samples[i].is_some() {
                    continue;
                }
                if let Some(s) = a.tensors.try_recv()? {
                    let x = *s.user_header();
                    let name = a.tensors.name();
                    x.stamp
                        .check(name, ctx.run, Sender::Agent(i as u32))
                        .and_then(|_| expect_field(name, "update", x.update, update_no))
                        .and_then(|_| expect_field(name, "batch", x.batch as usize, b))
                        .and_then(|_| expect_field(name, "slots", x.slots as usize, t))
                        .and_then(|_| expect_field(name, "chi", x.chi as usize, h))
                        .and_then(|_| check_payload(name, s.payload(), tensors_len(b, t, h)))
                        .map_err(BsRoleError::from)?;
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
    let upd = learner.update(ids, &batches)?;
    drop(batches);
    drop(samples);
    clock.bs_compute += t1.elapsed();
    for (i, a) in ctx.ports.agents.iter().enumerate() {
        a.grads.send(
            Gradients {
                stamp: ctx.stamp,
                update: update_no,
                batch: b as u32,
                slots: t as u32,
                chi: h as u32,
                sync_targets: u32::from(upd.sync_targets),
            },
            &[&upd.output.dq[i], &upd.output.dchi[i]],
        )?;
    }
    Ok(upd.output.loss)
}

/// The file the BS's checkpoint of `epoch` goes in.
pub fn checkpoint_path(dir: &Path, epoch: u64) -> PathBuf {
    epoch_dir(dir, epoch).join("bs.safetensors")
}

/// Every learner saves its networks for `epoch`; returns the agents' acknowledgements (with
/// their ε: all agents act the same number of training steps).
fn checkpoint<S: Transport>(
    ctx: &Ctx<'_, S>,
    learner: Option<&BsLearner<f32>>,
    files: Option<&Files>,
    epoch: u64,
) -> Result<Vec<Status>, BsRoleError> {
    for a in &ctx.ports.agents {
        a.control.send(
            Control {
                epoch,
                ..ctx.control(command::CHECKPOINT)
            },
            &[],
        )?;
    }
    if let (Some(learner), Some(files)) = (learner, files) {
        learner.save(&checkpoint_path(&files.checkpoints, epoch))?;
    }
    let mut saved: Vec<Option<Status>> = vec![None; ctx.ports.agents.len()];
    ctx.wait(
        || format!("the agents' checkpoints of epoch {epoch}"),
        || {
            for (i, a) in ctx.ports.agents.iter().enumerate() {
                if saved[i].is_some() {
                    continue;
                }
                if let Some(s) = a.status.try_recv()? {
                    let st = *s.user_header();
                    let name = a.status.name();
                    st.stamp
                        .check(name, ctx.run, Sender::Agent(i as u32))
                        .and_then(|_| expect_field(name, "status", st.what, status::SAVED))
                        .and_then(|_| expect_field(name, "epoch", st.epoch, epoch))
                        .map_err(BsRoleError::from)?;
                    saved[i] = Some(st);
                }
            }
            Ok(saved.iter().all(Option::is_some).then_some(()))
        },
    )?;
    if let Some(files) = files {
        std::fs::create_dir_all(&files.checkpoints).map_err(io_err(&files.checkpoints))?;
        let latest = files.checkpoints.join("latest");
        std::fs::write(&latest, format!("{epoch}\n")).map_err(io_err(&latest))?;
        if epoch >= 2 {
            let old = epoch_dir(&files.checkpoints, epoch - 2);
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(io_err(&old))?;
            }
        }
    }
    Ok(saved.into_iter().flatten().collect())
}
