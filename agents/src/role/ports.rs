//! The agent's services, and reading the next message: a command from the BS, an
//! observation from the world or an update request, each checked once as it is read.

use armarl_protocol::RunConfig;
use armarl_protocol::codes::Command;
use armarl_protocol::config::Split;
use armarl_protocol::ids::RunId;
use armarl_protocol::join::Membership;
use armarl_protocol::transport::{
    Inbox, Listener, Outbox, Sample, Transport, TransportError, Wire,
};
use armarl_protocol::wire::Sender;
use armarl_protocol::wire::agent_to_bs::{ActingTensors, Tensors};
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest};
use armarl_protocol::wire::membership::Control;
use armarl_protocol::wire::names;
use armarl_protocol::wire::validate;
use armarl_protocol::wire::validate::UpdateShape;
use armarl_protocol::wire::world_to_agent::Observation;

use super::{AgentKind, AgentRoleError, AgentRoleOptions};

pub(super) struct Ports<S: Transport> {
    pub(super) membership: Membership<S>,
    pub(super) obs: Inbox<S, f32, Observation>,
    pub(super) action: Outbox<S, u8, Action>,
    pub(super) update: Inbox<S, u64, UpdateRequest>,
    /// Encoded at the run's `wire.precision` (`protocol::wire::precision`).
    pub(super) tensors: Outbox<S, u8, Tensors>,
    pub(super) grads: Inbox<S, u8, Gradients>,
    pub(super) estimate: Option<Inbox<S, u8, Estimate>>,
    /// A learner's values of each training episode, with `learning.split = "acting"`;
    /// encoded at the run's `wire.precision`.
    pub(super) acting: Option<Outbox<S, u8, ActingTensors>>,
}

impl<S: Transport> Ports<S> {
    /// Opens agent `options.index`'s services of the run on `wire`, for updates of up to
    /// `learning.batch_episodes` episodes of `slots` slots with χ of `hidden` values.
    pub(super) fn open(
        c: &RunConfig,
        wire: &Wire<S>,
        options: &AgentRoleOptions,
        slots: usize,
        hidden: usize,
    ) -> Result<Self, AgentRoleError> {
        let (run, index, count) = (wire.run(), options.index, c.uav_count());
        let role = names::agent_role(index);
        Ok(Self {
            membership: Membership::open(
                wire,
                &role,
                Sender::Agent(index as u32),
                options.instance,
            )?,
            obs: wire.inbox(&names::obs(run, index))?,
            action: wire.outbox(&names::action(run, index), 0, &role, "world")?,
            update: wire.inbox(&names::update(run, count))?,
            tensors: wire.outbox(
                &names::tensors(run, index),
                UpdateShape {
                    update: 0,
                    batch: c.learning.batch_episodes,
                    slots,
                    chi: hidden,
                    precision: c.wire.precision,
                }
                .tensors_bytes(),
                &role,
                "bs",
            )?,
            grads: wire.inbox(&names::grads(run, index))?,
            acting: (options.kind.learns() && c.learning.split == Split::Acting)
                .then(|| {
                    let bytes = UpdateShape::episode(c).tensors_bytes();
                    wire.outbox(&names::acting(run, index), bytes, &role, "bs")
                })
                .transpose()?,
            // The heuristic steers by the BS's estimate; a learner sees it with
            // `learning.observe_estimate`.
            estimate: (matches!(
                options.kind,
                AgentKind::Heuristic | AgentKind::HeuristicLevel
            ) || (options.kind.learns() && c.learning.observe_estimate))
                .then(|| wire.inbox(&names::estimate(run, count)))
                .transpose()?,
        })
    }

    /// The listeners a wait of the agent wakes on.
    pub(super) fn listeners(&self) -> Vec<&Listener<S>> {
        let mut listeners = vec![
            self.membership.control.listener(),
            self.obs.listener(),
            self.update.listener(),
            self.grads.listener(),
        ];
        listeners.extend(self.estimate.as_ref().map(|e| e.listener()));
        listeners
    }
}

/// The next message, checked; bulk payloads stay in the shared memory they arrived in.
pub(super) enum Next<S: Transport> {
    Control(Command, Control),
    Obs(Sample<S, [f32], Observation>),
    Update(Sample<S, [u64], UpdateRequest>),
    /// A replacement dropped messages meant for the running agent.
    Dropped,
}

pub(super) fn poll<S: Transport>(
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
pub(super) fn drain<S: Transport>(ports: &Ports<S>) -> Result<bool, TransportError> {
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
