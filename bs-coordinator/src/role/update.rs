//! One update round with the agents: the batch's episodes out, every agent's tensors in
//! (each checked), the BS's step, every agent's gradients (or the round's skip) out.

use std::time::Instant;

use armarl_protocol::ids::EpisodeId;
use armarl_protocol::transport::Transport;
use armarl_protocol::wire::agent_to_bs::TensorParts;
use armarl_protocol::wire::bs_to_agent::{Gradients, UpdateRequest};
use armarl_protocol::wire::episode_code;
use armarl_protocol::wire::validate::{self, UpdateShape};

use super::schedule::Clock;
use super::{BsRoleError, Ctx};
use crate::learner::{AgentBatch, BsLearner};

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
        let (t, h) = (self.c.motion.episode_slots, self.c.learning.hidden);
        let (ports, run) = (self.ports, self.run);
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
        let want = UpdateShape {
            update: update_no,
            batch: b,
            slots: t,
            chi: h,
        };
        let mut samples: Vec<Option<_>> = ports.agents.iter().map(|_| None).collect();
        let mut finite = true;
        self.wait(
            || format!("the agents' tensors of update {update_no}"),
            |_| {
                for (i, a) in ports.agents.iter().enumerate() {
                    if samples[i].is_some() {
                        continue;
                    }
                    if let Some(s) = a.tensors.try_recv()? {
                        let ok = validate::tensors(
                            a.tensors.name(),
                            s.user_header(),
                            s.payload(),
                            run,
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
        // Each payload was checked to hold exactly its parts (validate::tensors).
        let batches: Vec<AgentBatch<'_, f32>> = samples
            .iter()
            .flatten()
            .filter_map(|s| TensorParts::split(s.payload(), b, t, h))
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
            stamp: self.stamp,
            update: update_no,
            batch: b as u32,
            slots: t as u32,
            chi: h as u32,
            ..Gradients::default()
        };
        for (i, a) in ports.agents.iter().enumerate() {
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
}
