//! Acting in lockstep with the world: each observation (checked against the episode and
//! slot expected) is answered with one action; a learner keeps the episode in its memory.

use armarl_protocol::contract::Vec3;
use armarl_protocol::ids::EpisodeKind;
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::agent_to_world::Action;
use armarl_protocol::wire::validate::{self, UpdateShape};
use armarl_protocol::wire::world_to_agent::Observation;
use armarl_protocol::wire::{episode_from_code, expect_field};

use super::brain::Brain;
use super::{AgentRoleError, Session};
use crate::agent::AgentTensors;

/// One episode in progress.
pub(super) struct Running {
    episode: u64,
    next_slot: u32,
}

impl<S: Transport> Session<'_, S> {
    /// Answers the world's observation `o` (its values `values`) with this UAV's action.
    pub(super) fn on_observation(
        &mut self,
        o: Observation,
        values: &[f32],
    ) -> Result<(), AgentRoleError> {
        let name = self.ports.obs.name();
        let slot = o.slot;
        match &self.running {
            None => {
                expect_field(name, "slot", slot, 0)?;
                let id = episode_from_code(o.episode);
                if let Brain::Learner(a) = &mut self.brain {
                    a.begin_episode(id, id.kind == EpisodeKind::Train);
                }
                self.running = Some(Running {
                    episode: o.episode,
                    next_slot: 0,
                });
            }
            Some(r) => {
                expect_field(name, "episode", o.episode, r.episode)?;
                expect_field(name, "slot", slot, r.next_slot)?;
            }
        }
        if self.ports.estimate.is_some() {
            self.estimate = self.estimate_after(o.episode, slot)?;
        }
        let action = self.act(&o, values)?;
        self.ports.action.send(
            Action {
                stamp: self.stamp,
                episode: o.episode,
                slot,
                _pad: 0,
                action,
            },
            &[],
        )?;
        if o.last == 1 {
            if let Brain::Learner(a) = &mut self.brain
                && let Some(values) = a.end_episode()?
            {
                self.send_acted(o.episode, &values)?;
            }
            self.running = None;
        } else if let Some(r) = &mut self.running {
            r.next_slot = slot + 1;
        }
        Ok(())
    }

    /// Sends the BS this learner's values of the training episode `episode` as it acted
    /// it (the acting split), encoded at the run's precision.
    fn send_acted(&self, episode: u64, v: &AgentTensors<f32>) -> Result<(), AgentRoleError> {
        let Some(outbox) = &self.ports.acting else {
            return Ok(());
        };
        let want = UpdateShape::episode(self.config);
        let mut bytes = Vec::with_capacity(want.tensors_bytes());
        want.precision.encode(&v.parts().parts(), &mut bytes);
        outbox.send(want.acting(self.stamp, episode), &[&bytes])?;
        Ok(())
    }

    /// Waits for the BS's estimate after the slot before `slot` (its starting guess at
    /// slot 0).
    fn estimate_after(&self, episode: u64, slot: u32) -> Result<Vec3, AgentRoleError> {
        let Some(inbox) = &self.ports.estimate else {
            return Ok(self.estimate);
        };
        let after = slot.checked_sub(1).unwrap_or(u32::MAX);
        let run = self.run;
        self.waiter.wait(
            || format!("the BS's estimate after slot {after}"),
            || -> Result<_, AgentRoleError> {
                let Some(s) = inbox.try_recv()? else {
                    return Ok(None);
                };
                let e = *s.user_header();
                validate::estimate(inbox.name(), &e, run, (episode, after))?;
                Ok(Some(Vec3::from(e.position)))
            },
        )
    }

    /// The brain's action on observation `o`.
    fn act(&mut self, o: &Observation, values: &[f32]) -> Result<u64, AgentRoleError> {
        let layout = &self.layout;
        Ok(match &mut self.brain {
            Brain::Learner(a) if layout.estimate => {
                // The copy with the estimate is what the episode memory keeps.
                let mut seen = values.to_vec();
                layout.write_estimate(&mut seen, self.estimate, self.box_min, self.box_size);
                a.act(&seen)?
            }
            Brain::Learner(a) => a.act(values)?,
            Brain::Heuristic(p) => p.act(values, self.estimate),
            Brain::Straight(p) => p.act(values),
            Brain::Oracle => {
                if o.advice >= self.actions {
                    return Err(AgentRoleError::NoAdvice {
                        index: self.index,
                        advice: o.advice,
                        actions: self.actions,
                    });
                }
                o.advice
            }
        })
    }
}
