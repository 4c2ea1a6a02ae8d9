//! One update round with the agents: the batch's episodes out, every agent's tensors in
//! (each checked), the BS's step, every agent's gradients (or the round's skip) out.

use std::time::Instant;

use armarl_protocol::ids::EpisodeId;
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::bs_to_agent::{Gradients, UpdateRequest};
use armarl_protocol::wire::episode_code;
use armarl_protocol::wire::validate::{self, UpdateShape};

use super::schedule::Clock;
use super::{BsRoleError, Ctx};
use crate::learner::{AgentBatch, BsLearner, BsUpdate};

impl<S: Transport> Ctx<'_, S> {
    /// One update: the batch out, every agent's tensors in, the BS's step, the gradients out.
    /// Returns the loss, or None when a value was not finite: then nobody steps (the agents are
    /// told so instead of getting gradients) and the round is counted as skipped.
    pub(super) fn update(
        &mut self,
        learner: &mut BsLearner<f32>,
        ids: &[EpisodeId],
        update_no: u64,
        clock: &mut Clock,
    ) -> Result<Option<f64>, BsRoleError> {
        let ports = self.ports;
        let b = ids.len();
        let codes: Vec<u64> = ids.iter().map(|&id| episode_code(id)).collect();
        ports.update.send(
            UpdateRequest {
                stamp: self.stamp,
                update: update_no,
                batch: b as u32,
                _pad: 0,
            },
            &[&codes],
        )?;
        let t0 = Instant::now();
        let want = UpdateShape::new(self.c, update_no, b);
        let (tensors, finite) = match self.acting_split() {
            // The values the agents sent while acting, kept with the replay.
            true => (learner.acted_batch(ids)?, true),
            false => self.tensors(want)?,
        };
        clock.wait_agents += t0.elapsed();
        let t1 = Instant::now();
        // Each payload was decoded to exactly its parts (validate::tensors).
        let batches: Vec<AgentBatch<'_, f32>> = tensors
            .iter()
            .filter_map(|t| want.split_tensors(t))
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
        clock.bs_compute += t1.elapsed();
        self.send_gradients(want, upd.as_ref())?;
        Ok(upd.map(|u| u.output.loss))
    }

    /// Whether the agents send their values while acting (`learning.split = "acting"`).
    pub(super) fn acting_split(&self) -> bool {
        self.ports.agents.iter().any(|a| a.acting.is_some())
    }

    /// Waits for every agent's acting values of the training episode `id`, each checked and
    /// decoded (the acting split). A value that is not finite is kept and said: every
    /// update that samples the episode is then skipped, as an update with a non-finite
    /// tensor is.
    pub(super) fn acted(&mut self, id: EpisodeId) -> Result<Vec<Vec<f32>>, BsRoleError> {
        let (ports, run, code) = (self.ports, self.run, episode_code(id));
        let want = UpdateShape::episode(self.c);
        let mut values: Vec<Option<Vec<f32>>> = ports.agents.iter().map(|_| None).collect();
        self.wait(
            || format!("the agents' acting values of episode {id:?}"),
            |_| {
                for (i, a) in ports.agents.iter().enumerate() {
                    let Some(inbox) = a.acting.as_ref().filter(|_| values[i].is_none()) else {
                        continue;
                    };
                    if let Some(s) = inbox.try_recv()? {
                        let mut v = Vec::new();
                        let (h, p) = (s.user_header(), s.payload());
                        if !validate::acting_tensors(inbox.name(), h, p, run, (i, code), want, &mut v)? {
                            tracing::warn!(
                                episode = ?id,
                                "{}: a value is not finite; the updates that sample this episode are skipped",
                                inbox.name()
                            );
                        }
                        values[i] = Some(v);
                    }
                }
                Ok(values.iter().all(Option::is_some).then_some(()))
            },
        )?;
        Ok(values.into_iter().flatten().collect())
    }

    /// Waits for every agent's tensors of the update `want`, each checked and decoded; says
    /// whether all their values are finite.
    fn tensors(&mut self, want: UpdateShape) -> Result<(Vec<Vec<f32>>, bool), BsRoleError> {
        let (ports, run) = (self.ports, self.run);
        let mut samples: Vec<Option<Vec<f32>>> = ports.agents.iter().map(|_| None).collect();
        let mut finite = true;
        self.wait(
            || format!("the agents' tensors of update {}", want.update),
            |_| {
                for (i, a) in ports.agents.iter().enumerate() {
                    if samples[i].is_some() {
                        continue;
                    }
                    if let Some(s) = a.tensors.try_recv()? {
                        let mut values = Vec::new();
                        let ok = validate::tensors(
                            a.tensors.name(),
                            s.user_header(),
                            s.payload(),
                            run,
                            i,
                            want,
                            &mut values,
                        )?;
                        if !ok {
                            tracing::warn!(
                                update = want.update,
                                "{}: a value is not finite; the update is skipped",
                                a.tensors.name()
                            );
                        }
                        finite &= ok;
                        samples[i] = Some(values);
                    }
                }
                Ok(samples.iter().all(Option::is_some).then_some(()))
            },
        )?;
        Ok((samples.into_iter().flatten().collect(), finite))
    }

    /// Sends each agent its gradients of the update `want`, or (`upd` None) that the round
    /// is skipped.
    fn send_gradients(
        &self,
        want: UpdateShape,
        upd: Option<&BsUpdate<f32>>,
    ) -> Result<(), BsRoleError> {
        let header = want.gradients(self.stamp);
        let mut bytes = Vec::with_capacity(want.gradients_bytes());
        for (i, a) in self.ports.agents.iter().enumerate() {
            match upd {
                Some(u) => {
                    want.precision
                        .encode(&[&u.output.dq[i], &u.output.dchi[i]], &mut bytes);
                    a.grads.send(
                        Gradients {
                            sync_targets: u32::from(u.sync_targets),
                            ..header
                        },
                        &[&bytes],
                    )?
                }
                None => a.grads.send(
                    Gradients {
                        skipped: 1,
                        ..header
                    },
                    &[],
                )?,
            }
        }
        Ok(())
    }
}
