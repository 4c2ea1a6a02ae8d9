//! The agent's half of an update: its forward pass over the batch's episodes out to the
//! BS, the BS's gradients in (or the round's skip), its backward pass and optimizer step.

use std::time::Instant;

use armarl_protocol::ids::RunId;
use armarl_protocol::transport::{Transport, Waiter};
use armarl_protocol::wire::bs_to_agent::{Gradients, UpdateRequest};
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::{Stamp, WireError, episode_from_code};

use super::brain::Brain;
use super::ports::Ports;
use super::{AgentRoleError, Session};
use crate::agent::AgentTensors;

impl<S: Transport> Session<'_, S> {
    /// Runs this agent's half of update `req` over the episodes `codes`.
    pub(super) fn on_update(
        &mut self,
        req: UpdateRequest,
        codes: &[u64],
    ) -> Result<(), AgentRoleError> {
        let (index, options) = (self.index, self.options);
        let Brain::Learner(agent) = &mut self.brain else {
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
        let want = UpdateShape::new(self.config, req.update, ids.len());
        let t0 = Instant::now();
        if self.ports.acting.is_some() {
            // The acting split: the BS has this agent's values of the batch from acting.
            agent.prepare_backward(&ids)?;
            self.forward_s += t0.elapsed().as_secs_f64();
        } else {
            let mut out = agent.update_forward(&ids)?;
            if options.poison_update == Some(req.update) {
                tracing::warn!(update = req.update, "fault injection: a NaN in Q");
                out.q_taken[0] = f32::NAN;
            }
            self.forward_s += t0.elapsed().as_secs_f64();
            send_tensors(self.ports, self.stamp, want, &out)?;
        }
        let (g, payload) = receive_gradients(self.ports, &self.waiter, self.run, want)?;
        if g.skipped == 1 {
            tracing::warn!(
                agent = index,
                update = req.update,
                "the BS skipped this update (a value was not finite)"
            );
            agent.discard_update();
            return Ok(());
        }
        let (dq, dchi) =
            want.split_gradients(&payload)
                .ok_or_else(|| WireError::PayloadLength {
                    service: self.ports.grads.name().into(),
                    got: payload.len(),
                    expected: want.gradients_len(),
                })?;
        let t1 = Instant::now();
        agent.update_backward(dq, dchi)?;
        self.backward_s += t1.elapsed().as_secs_f64();
        if g.sync_targets == 1 {
            agent.sync_target();
        }
        Ok(())
    }
}

/// Sends this agent's forward tensors of the update `want`, encoded at its precision.
fn send_tensors<S: Transport>(
    ports: &Ports<S>,
    stamp: Stamp,
    want: UpdateShape,
    out: &AgentTensors<f32>,
) -> Result<(), AgentRoleError> {
    let mut bytes = Vec::with_capacity(want.tensors_bytes());
    want.precision.encode(&out.parts().parts(), &mut bytes);
    ports.tensors.send(want.tensors(stamp), &[&bytes])?;
    Ok(())
}

/// Waits for the BS's gradients of the update `want`: their header and their values,
/// decoded (none when the round was skipped).
fn receive_gradients<S: Transport>(
    ports: &Ports<S>,
    waiter: &Waiter<'_, S>,
    run: RunId,
    want: UpdateShape,
) -> Result<(Gradients, Vec<f32>), AgentRoleError> {
    let mut payload = Vec::new();
    let g = waiter.wait(
        || format!("the BS's gradients of update {}", want.update),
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
                &mut payload,
            )?;
            Ok(Some(*s.user_header()))
        },
    )?;
    Ok((g, payload))
}
