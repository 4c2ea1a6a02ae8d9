//! The agent's services, and reading the next message: a command from the BS, an
//! observation from the world or an update request, each checked once as it is read.

use armarl_protocol::codes::Command;
use armarl_protocol::ids::RunId;
use armarl_protocol::join::Membership;
use armarl_protocol::transport::{Inbox, Outbox, Sample, Transport, TransportError};
use armarl_protocol::wire::agent_to_bs::Tensors;
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::bs_to_agent::{Estimate, Gradients, UpdateRequest};
use armarl_protocol::wire::membership::Control;
use armarl_protocol::wire::validate;
use armarl_protocol::wire::world_to_agent::Observation;

use super::AgentRoleError;

pub(super) struct Ports<S: Transport> {
    pub(super) membership: Membership<S>,
    pub(super) obs: Inbox<S, f32, Observation>,
    pub(super) action: Outbox<S, u8, Action>,
    pub(super) update: Inbox<S, u64, UpdateRequest>,
    pub(super) tensors: Outbox<S, f32, Tensors>,
    pub(super) grads: Inbox<S, f32, Gradients>,
    pub(super) estimate: Option<Inbox<S, u8, Estimate>>,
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
