//! The `world` role: runs the episodes the BS asks for, slot by slot in lockstep — each
//! agent's own observation out, every agent's action in, one step, the slot's delivered
//! reports (and, for training and metrics, the truth) to the BS.

use std::time::Duration;

use armarl_protocol::RunConfig;
use armarl_protocol::codes::{Command, Kind, ReportsWhat, StatusWhat};
use armarl_protocol::disposition::Disposition;
use armarl_protocol::ids::RunId;
use armarl_protocol::join::{JoinError, Membership};
use armarl_protocol::transport::{
    Inbox, Outbox, Transport, TransportError, Waiter, Watch, Wire, attach, wait_for,
};
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::membership::Status;
use armarl_protocol::wire::world_to_agent::{NO_ADVICE, Observation};
use armarl_protocol::wire::world_to_bs::{Report, SlotReports};
use armarl_protocol::wire::{Sender, Stamp, WireError, episode_from_code, names, validate};

use crate::{SlotOutcome, World, WorldParams};

#[derive(Debug, thiserror::Error)]
pub enum WorldRoleError {
    #[error("the config does not make a world: {0}")]
    Config(#[from] crate::world::WorldConfigError),
    #[error(transparent)]
    Join(#[from] JoinError),
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("the actions for slot {slot}")]
    Step {
        slot: usize,
        source: crate::StepError,
    },
    #[error("the BS sent the command {0}, which the world does not take")]
    Command(Command),
}

impl WorldRoleError {
    /// Whether the launcher starts the world again ([`Disposition`]).
    pub fn disposition(&self) -> Disposition {
        match self {
            WorldRoleError::Config(_) => Disposition::Fatal,
            WorldRoleError::Join(e) => e.disposition(),
            WorldRoleError::Wire(e) => e.disposition(),
            WorldRoleError::Transport(e) => e.disposition(),
            WorldRoleError::Step { .. } | WorldRoleError::Command(_) => Disposition::Restart,
        }
    }
}

struct Ports<S: Transport> {
    membership: Membership<S>,
    obs: Vec<Outbox<S, f32, Observation>>,
    actions: Vec<Inbox<S, u8, Action>>,
    reports: Outbox<S, Report, SlotReports>,
}

/// Runs the world until the BS says stop.
pub fn run<S: Transport>(c: &RunConfig, wire: &Wire<S>) -> Result<(), WorldRoleError> {
    // A killed BS is noticed within a second, also without a launcher.
    wire.watch(Watch::Named(vec![names::BS_NODE.into()]));
    let params = WorldParams::new(c)?;
    let run = wire.run();
    let k = params.uav_count();
    let ports = Ports::open(wire, &params)?;
    let waitset = wire.waitset()?;
    let mut listeners = vec![ports.membership.control.listener()];
    listeners.extend(ports.actions.iter().map(|a| a.listener()));
    let _guards = attach(&waitset, &listeners)?;
    let hello_timeout = Duration::from_secs_f64(c.cluster.hello_timeout_s);
    let peer_timeout = Duration::from_secs_f64(c.cluster.peer_timeout_s);

    ports.membership.hello(
        run,
        Status {
            what: StatusWhat::Hello.code(),
            kind: Kind::World.code(),
            ..Status::default()
        },
        &waitset,
        wire,
        hello_timeout,
    )?;
    tracing::info!(run = %run, uavs = k, "world joined");

    let mut obs_buf = Vec::new();
    // Only the world knows the truth the oracles plan from: it sends each agent its part of
    // the plan with the observation.
    let mut planner = crate::planner::for_run(c, &params);
    loop {
        let (command, control) = wait_for(
            &waitset,
            &listeners,
            wire,
            peer_timeout,
            || "the BS's next command to the world".into(),
            || ports.membership.poll(run).map_err(WorldRoleError::from),
        )?;
        match command {
            Command::Stop => {
                tracing::info!("world stopping on the BS's command");
                return Ok(());
            }
            Command::RunEpisode => {
                let id = episode_from_code(control.episode);
                let mut world = World::for_episode(params.clone(), &c.seeds, id);
                let waiter = Waiter {
                    waitset: &waitset,
                    listeners: &listeners,
                    wire,
                    timeout: peer_timeout,
                };
                run_episode(
                    &ports,
                    &mut world,
                    planner.as_mut(),
                    (run, control.episode),
                    &waiter,
                    &mut obs_buf,
                )?;
            }
            other => return Err(WorldRoleError::Command(other)),
        }
    }
}

impl<S: Transport> Ports<S> {
    /// The world's services: its membership, an observation outbox and an action inbox per
    /// agent, the reports to the BS.
    fn open(wire: &Wire<S>, params: &WorldParams) -> Result<Self, WorldRoleError> {
        let run = wire.run();
        let k = params.uav_count();
        Ok(Self {
            membership: Membership::open(wire, names::WORLD_ROLE, Sender::World, 0)?,
            obs: (0..k)
                .map(|i| {
                    wire.outbox(
                        &names::obs(run, i),
                        params.layout.len(i),
                        "world",
                        &names::agent_role(i),
                    )
                })
                .collect::<Result<_, _>>()?,
            actions: (0..k)
                .map(|i| wire.inbox(&names::action(run, i)))
                .collect::<Result<_, _>>()?,
            reports: wire.outbox(
                &names::reports(run, params.episode_slots),
                params.passive_count(),
                "world",
                "bs",
            )?,
        })
    }
}

/// Plays episode `episode` (its code) of run `run` in lockstep: observations out, every
/// agent's action in, the slot's reports to the BS.
fn run_episode<S: Transport>(
    ports: &Ports<S>,
    world: &mut World,
    mut planner: Option<&mut crate::planner::Planner>,
    (run, episode): (RunId, u64),
    waiter: &Waiter<'_, S>,
    obs_buf: &mut Vec<f32>,
) -> Result<(), WorldRoleError> {
    let stamp = Stamp::new(run, Sender::World);
    let centroid = world.passive_centroid();
    ports.reports.send(
        SlotReports {
            stamp,
            episode,
            what: ReportsWhat::Begin.code(),
            active: centroid.into(),
            ..SlotReports::default()
        },
        &[],
    )?;
    let mut payload = Vec::new();
    while !world.is_done() {
        let slot = world.slot();
        let plan = planner.as_mut().map(|p| p.plan(world));
        send_observations(ports, world, plan.as_deref(), (stamp, episode), obs_buf)?;
        let chosen = collect_actions(ports, world, waiter, (run, episode))?;
        let out = world
            .step(&chosen)
            .map_err(|source| WorldRoleError::Step { slot, source })?;
        send_slot(ports, (stamp, episode), slot, &out, &mut payload)?;
    }
    tracing::debug!(episode = ?episode_from_code(episode), "episode done");
    Ok(())
}

/// Each agent's observation of the current slot, with the oracle's advice when it plans.
fn send_observations<S: Transport>(
    ports: &Ports<S>,
    world: &World,
    plan: Option<&[u64]>,
    (stamp, episode): (Stamp, u64),
    obs_buf: &mut Vec<f32>,
) -> Result<(), WorldRoleError> {
    let slot = world.slot();
    let last = u32::from(slot + 1 == world.params().episode_slots);
    for (i, out) in ports.obs.iter().enumerate() {
        obs_buf.resize(world.observation_len(i), 0.0);
        world.observe(i, obs_buf);
        out.send(
            Observation {
                stamp,
                episode,
                slot: slot as u32,
                last,
                advice: plan.map_or(NO_ADVICE, |p| p[i]),
            },
            &[obs_buf],
        )?;
    }
    Ok(())
}

/// Every agent's action for the current slot, each checked; a bad one is dropped and
/// waited for again.
fn collect_actions<S: Transport>(
    ports: &Ports<S>,
    world: &World,
    waiter: &Waiter<'_, S>,
    (run, episode): (RunId, u64),
) -> Result<Vec<u64>, WorldRoleError> {
    let slot = world.slot();
    let mut actions = vec![None; ports.actions.len()];
    waiter.wait(
        || format!("the agents' actions for slot {slot}"),
        || {
            for (i, inbox) in ports.actions.iter().enumerate() {
                if actions[i].is_some() {
                    continue;
                }
                if let Some(sample) = inbox.try_recv()? {
                    let a = *sample.user_header();
                    let checked = validate::action(
                        inbox.name(),
                        &a,
                        run,
                        i,
                        (episode, slot as u32),
                        world.params().actions.count(i) as u64,
                    );
                    match checked {
                        Ok(()) => actions[i] = Some(a.action),
                        Err(e) => tracing::warn!("dropped an action: {e}"),
                    }
                }
            }
            Ok::<_, TransportError>(actions.iter().all(Option::is_some).then_some(()))
        },
    )?;
    Ok(actions.iter().map(|a| a.unwrap_or_default()).collect())
}

/// The slot's delivered reports and what the BS learns from the world about it.
fn send_slot<S: Transport>(
    ports: &Ports<S>,
    (stamp, episode): (Stamp, u64),
    slot: usize,
    out: &SlotOutcome,
    payload: &mut Vec<Report>,
) -> Result<(), WorldRoleError> {
    payload.clear();
    payload.extend(out.delivered().map(|r| Report {
        agent: r.agent as u32,
        _pad: 0,
        range_m: r.estimate_m,
        position: r.position.into(),
        sigma_m: r.sigma_m,
    }));
    ports.reports.send(
        SlotReports {
            stamp,
            episode,
            slot: slot as u32,
            what: ReportsWhat::Slot.code(),
            delivered: payload.len() as u32,
            missed: out.violations.deadline,
            violations: out.violations.total(),
            done: u32::from(out.done),
            active: out.active_position.into(),
            truth: out.truth.into(),
            predicted_mse_m2: out.geometry.predicted_mse_m2.unwrap_or(-1.0),
            active_to_target_m: out.geometry.active_to_target_m,
            passive_to_target_m: out.geometry.passive_to_target_m,
            passive_to_bs_m: out.geometry.passive_to_bs_m,
            shannon_bps_hz: out.geometry.shannon_bps_hz,
            cellular_bps_hz: out.geometry.cellular_bps_hz,
            floor_mse_m2: out.geometry.floor_mse_m2,
        },
        &[payload],
    )?;
    Ok(())
}
