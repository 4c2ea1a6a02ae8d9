//! One learning agent: its online and target Q networks, ε-greedy acting with the hidden
//! state carried, its episode memory, and its half of an update (Algorithm 1, steps 2–3):
//! replay the batch through both networks and hand the BS `Q_k`, `χ_k`, the target value
//! at the online argmax and `χ^-_k`; then backpropagate the BS's `∂L/∂Q_k`, `∂L/∂χ_k`
//! through time and step its own Adam.
//!
//! `config`: what an agent is built from ([`AgentConfig`]); `checkpoint`: saving and
//! resuming everything it carries from one epoch to the next.

use armarl_nn::{Adam, Module, Real};
use armarl_protocol::contract::streams::stream;
use armarl_protocol::ids::EpisodeId;
use armarl_protocol::wire::agent_to_bs::TensorParts;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::memory::{EpisodeMemory, EpisodeRecord};
use crate::network::{QNet, Unroll};

mod checkpoint;
mod config;

pub use config::{AgentConfig, FixedMovement};

/// Domains of the agents' random streams.
const INIT_DOMAIN: u64 = 0x4147_4E54_494E_4954;
const EXPLORE_DOMAIN: u64 = 0x4147_4E54_4558_504C;
const PORT_DOMAIN: u64 = 0x4147_4E54_504F_5254;

/// What an agent hands the BS for one update; batch-major (`b·T + t`).
#[derive(Debug, Clone, PartialEq)]
pub struct AgentTensors<T> {
    /// `Q_k` of the taken actions `[B, T]`.
    pub q_taken: Vec<T>,
    /// `χ_k` `[B, T, H]`.
    pub chi: Vec<T>,
    /// The target network's value at the online argmax `[B, T]`.
    pub q_target: Vec<T>,
    /// `χ^-_k` `[B, T, H]`.
    pub chi_target: Vec<T>,
}

impl<T> AgentTensors<T> {
    /// The four parts as a tensors payload holds them, in its order.
    pub fn parts(&self) -> TensorParts<'_, T> {
        TensorParts {
            q_taken: &self.q_taken,
            chi: &self.chi,
            q_target: &self.q_target,
            chi_target: &self.chi_target,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AgentError {
    #[error("agent {agent}: observation has {got} values, expected {expected}")]
    ObservationLength {
        agent: usize,
        got: usize,
        expected: usize,
    },
    #[error("agent {agent}: observation value {index} is not finite ({value})")]
    ObservationNotFinite {
        agent: usize,
        index: usize,
        value: f32,
    },
    #[error("agent {agent}: no episode is running")]
    NoEpisode { agent: usize },
    #[error("agent {agent}: episode {episode:?} has {got} steps, expected {expected}")]
    EpisodeLength {
        agent: usize,
        episode: EpisodeId,
        got: usize,
        expected: usize,
    },
    #[error("agent {agent}: episode {episode:?} is not in its memory")]
    UnknownEpisode { agent: usize, episode: EpisodeId },
    #[error("agent {agent}: an update needs at least one episode")]
    EmptyBatch { agent: usize },
    #[error("agent {agent}: gradients arrived without a forward pass of that update")]
    NoPendingUpdate { agent: usize },
    #[error("agent {agent}: {what} has {got} values, expected {expected}")]
    GradientLength {
        agent: usize,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("agent {agent}: {what} value {index} is not finite")]
    GradientNotFinite {
        agent: usize,
        what: &'static str,
        index: usize,
    },
}

struct Running<T> {
    id: EpisodeId,
    explore: bool,
    record: EpisodeRecord,
    chi: Vec<T>,
    prev: Option<u32>,
    /// With the acting split, in a training episode: the target network's hidden state and
    /// what both networks gave the slots so far.
    acted: Option<Acted<T>>,
}

struct Acted<T> {
    chi_target: Vec<T>,
    values: AgentTensors<T>,
}

/// An update's episodes as the networks' inputs, time-major (`t·B + b`).
struct BatchInputs<T> {
    /// The observations `[T, B, D]`.
    x: Vec<T>,
    /// Each slot's previous action (none at the first).
    prev: Vec<Option<u32>>,
    /// The action taken.
    taken: Vec<u32>,
}

struct Pending<T> {
    unroll: Unroll<T>,
    /// Taken actions, time-major.
    taken: Vec<u32>,
}

/// What an update's backward pass measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentUpdateStats {
    /// Gradient norm before clipping.
    pub grad_norm: f64,
}

pub struct Agent<T: Real> {
    pub config: AgentConfig,
    pub online: QNet<T>,
    pub target: QNet<T>,
    pub adam: Adam<T>,
    pub memory: EpisodeMemory,
    explore_rng: ChaCha8Rng,
    port_rng: ChaCha8Rng,
    /// Training steps acted (drives ε).
    pub steps: u64,
    running: Option<Running<T>>,
    pending: Option<Pending<T>>,
}

impl<T: Real> Agent<T> {
    pub fn new(config: AgentConfig) -> Self {
        let mut init = stream(config.seed, INIT_DOMAIN, config.index as u64, 0);
        let mut online = QNet::new(
            config.kind,
            config.head,
            config.obs_dim,
            config.hidden,
            &mut init,
        );
        if let Some(offset) = config.port_gain {
            online = online.with_port_gain(offset, config.port_level);
        }
        let target = online.clone();
        let adam = Adam::new(&online, config.lr);
        Self {
            explore_rng: stream(config.seed, EXPLORE_DOMAIN, config.index as u64, 0),
            port_rng: stream(config.seed, PORT_DOMAIN, config.index as u64, 0),
            memory: EpisodeMemory::new(config.buffer_episodes),
            config,
            online,
            target,
            adam,
            steps: 0,
            running: None,
            pending: None,
        }
    }

    pub fn epsilon(&self) -> f64 {
        self.config.epsilon(self.steps)
    }

    /// Starts an episode: hidden state zero, no previous action. `explore` is true for
    /// training episodes (ε-greedy, recorded) and false for evaluation (greedy).
    pub fn begin_episode(&mut self, id: EpisodeId, explore: bool) {
        self.running = Some(Running {
            id,
            explore,
            record: EpisodeRecord {
                obs: Vec::with_capacity(self.config.slots * self.config.obs_dim),
                actions: Vec::with_capacity(self.config.slots),
            },
            chi: vec![T::zero(); self.config.hidden],
            prev: None,
            acted: (explore && self.config.acting_split).then(|| {
                let (t, h) = (self.config.slots, self.config.hidden);
                Acted {
                    chi_target: vec![T::zero(); h],
                    values: AgentTensors {
                        q_taken: Vec::with_capacity(t),
                        chi: Vec::with_capacity(t * h),
                        q_target: Vec::with_capacity(t),
                        chi_target: Vec::with_capacity(t * h),
                    },
                }
            }),
        });
    }

    /// Acts on one observation; returns the action for the world (`m·N + n` for a passive
    /// UAV).
    pub fn act(&mut self, obs: &[f32]) -> Result<u64, AgentError> {
        let agent = self.config.index;
        if obs.len() != self.config.obs_dim {
            return Err(AgentError::ObservationLength {
                agent,
                got: obs.len(),
                expected: self.config.obs_dim,
            });
        }
        if let Some((index, &value)) = obs.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(AgentError::ObservationNotFinite {
                agent,
                index,
                value,
            });
        }
        let eps = self.epsilon();
        let run = self
            .running
            .as_mut()
            .ok_or(AgentError::NoEpisode { agent })?;
        let x: Vec<T> = obs.iter().map(|&v| T::of(f64::from(v))).collect();
        let q = self.online.act_step(&x, run.prev, &mut run.chi);
        let action = if run.explore && self.explore_rng.random::<f64>() < eps {
            self.explore_rng
                .random_range(0..self.config.head.actions() as u32)
        } else {
            self.config.head.greedy(&q)
        };
        if run.explore {
            self.steps += 1;
            run.record.obs.extend_from_slice(obs);
            run.record.actions.push(action);
        }
        if let Some(acted) = &mut run.acted {
            // What the update's forward pass gives this slot (`update_forward`), from the
            // networks as they are now.
            let head = self.config.head;
            self.target.act_step(&x, run.prev, &mut acted.chi_target);
            let v = &mut acted.values;
            v.q_taken.push(head.value(&q, action));
            v.chi.extend_from_slice(&run.chi);
            v.q_target
                .push(self.target.q_of(&acted.chi_target, &x, head.greedy(&q)));
            v.chi_target.extend_from_slice(&acted.chi_target);
        }
        run.prev = Some(action);
        let a = u64::from(action);
        Ok(
            match (self.config.fixed_movement, self.config.random_ports) {
                (None, None) => a,
                (None, Some(ports)) => {
                    a * ports as u64 + self.port_rng.random_range(0..ports as u64)
                }
                (Some(f), Some(ports)) => {
                    f.movement * ports as u64 + self.port_rng.random_range(0..ports as u64)
                }
                (Some(f), None) => f.movement * f.ports + a,
            },
        )
    }

    /// Ends the running episode; a training episode goes into the memory. With the acting
    /// split, returns what the networks gave a training episode's slots as it was acted
    /// (one episode's update tensors, `B` = 1), for the BS.
    pub fn end_episode(&mut self) -> Result<Option<AgentTensors<T>>, AgentError> {
        let agent = self.config.index;
        let run = self.running.take().ok_or(AgentError::NoEpisode { agent })?;
        if run.explore {
            let got = run.record.actions.len();
            if got != self.config.slots {
                return Err(AgentError::EpisodeLength {
                    agent,
                    episode: run.id,
                    got,
                    expected: self.config.slots,
                });
            }
            self.memory.insert(run.id, run.record);
        }
        Ok(run.acted.map(|a| a.values))
    }

    /// The forward half of an update over the episodes `ids`.
    pub fn update_forward(&mut self, ids: &[EpisodeId]) -> Result<AgentTensors<T>, AgentError> {
        let (b, t, d, h) = (
            ids.len(),
            self.config.slots,
            self.config.obs_dim,
            self.config.hidden,
        );
        let BatchInputs { x, prev, taken } = self.batch_inputs(ids)?;
        let online = self.online.unroll(x.clone(), prev.clone(), b, t);
        let q_all = self.online.all_q(&online);
        let target = self.target.unroll(x, prev, b, t);
        let (head, a) = (self.config.head, self.online.outputs);
        let mut out = AgentTensors {
            q_taken: vec![T::zero(); b * t],
            chi: vec![T::zero(); b * t * h],
            q_target: vec![T::zero(); b * t],
            chi_target: vec![T::zero(); b * t * h],
        };
        for s in 0..t {
            for bi in 0..b {
                let row = s * b + bi;
                let dst = bi * t + s;
                let q_row = &q_all[row * a..(row + 1) * a];
                out.q_taken[dst] = head.value(q_row, taken[row]);
                let best = head.greedy(q_row);
                let x_row = &target.x[row * d..(row + 1) * d];
                out.q_target[dst] = self.target.q_of(target.chi_at(s, bi), x_row, best);
                out.chi[dst * h..(dst + 1) * h].copy_from_slice(online.chi_at(s, bi));
                out.chi_target[dst * h..(dst + 1) * h].copy_from_slice(target.chi_at(s, bi));
            }
        }
        self.pending = Some(Pending {
            unroll: online,
            taken,
        });
        Ok(out)
    }

    /// The forward half of an update with the acting split: the BS computes its gradients
    /// on the values sent while acting, so only the online network is unrolled over the
    /// episodes `ids`, through the current weights, for the backward half to run through.
    pub fn prepare_backward(&mut self, ids: &[EpisodeId]) -> Result<(), AgentError> {
        let BatchInputs { x, prev, taken } = self.batch_inputs(ids)?;
        let unroll = self.online.unroll(x, prev, ids.len(), self.config.slots);
        self.pending = Some(Pending { unroll, taken });
        Ok(())
    }

    /// The stored episodes `ids` as the networks' inputs.
    fn batch_inputs(&self, ids: &[EpisodeId]) -> Result<BatchInputs<T>, AgentError> {
        let agent = self.config.index;
        let (b, t, d) = (ids.len(), self.config.slots, self.config.obs_dim);
        if b == 0 {
            return Err(AgentError::EmptyBatch { agent });
        }
        let mut records = Vec::with_capacity(b);
        for id in ids {
            records.push(self.memory.get(id).ok_or(AgentError::UnknownEpisode {
                agent,
                episode: *id,
            })?);
        }
        let mut x = vec![T::zero(); t * b * d];
        let mut prev = vec![None; t * b];
        let mut taken = vec![0u32; t * b];
        for (bi, r) in records.iter().enumerate() {
            for s in 0..t {
                let row = s * b + bi;
                for (dst, &src) in x[row * d..(row + 1) * d]
                    .iter_mut()
                    .zip(&r.obs[s * d..(s + 1) * d])
                {
                    *dst = T::of(f64::from(src));
                }
                taken[row] = r.actions[s];
                prev[row] = if s == 0 { None } else { Some(r.actions[s - 1]) };
            }
        }
        Ok(BatchInputs { x, prev, taken })
    }

    /// The backward half without the optimizer step: gradients of the loss with respect to
    /// every online parameter, from the BS's `∂L/∂Q_k` `[B, T]` and `∂L/∂χ_k` `[B, T, H]`.
    pub fn backward(&mut self, dq: &[T], dchi: &[T]) -> Result<AgentUpdateStats, AgentError> {
        let agent = self.config.index;
        let Some(pending) = &self.pending else {
            return Err(AgentError::NoPendingUpdate { agent });
        };
        let (b, t, h) = (
            pending.unroll.batch,
            pending.unroll.slots,
            self.config.hidden,
        );
        check_gradient(agent, "dL/dQ", dq, b * t)?;
        check_gradient(agent, "dL/dchi", dchi, b * t * h)?;
        let mut dq_tm = vec![T::zero(); b * t];
        let mut dchi_tm = vec![T::zero(); b * t * h];
        for bi in 0..b {
            for s in 0..t {
                let (src, dst) = (bi * t + s, s * b + bi);
                dq_tm[dst] = dq[src];
                dchi_tm[dst * h..(dst + 1) * h].copy_from_slice(&dchi[src * h..(src + 1) * h]);
            }
        }
        // Checked above; a refused gradient leaves the pending update for a valid one.
        let Some(mut pending) = self.pending.take() else {
            return Err(AgentError::NoPendingUpdate { agent });
        };
        self.online.zero_grad();
        self.online
            .backward(&mut pending.unroll, &pending.taken, &dq_tm, &dchi_tm);
        Ok(AgentUpdateStats {
            grad_norm: self.online.grad_sq_norm().sqrt(),
        })
    }

    /// Clips the gradient norm and steps Adam.
    pub fn step(&mut self) {
        self.online.clip_grad_norm(self.config.grad_clip);
        self.adam.step(&mut self.online);
    }

    /// The whole backward half: gradients, clipping, Adam.
    pub fn update_backward(
        &mut self,
        dq: &[T],
        dchi: &[T],
    ) -> Result<AgentUpdateStats, AgentError> {
        let stats = self.backward(dq, dchi)?;
        self.step();
        Ok(stats)
    }

    /// Copies the online network into the target network.
    /// Forgets the forward half of an update the BS skipped.
    pub fn discard_update(&mut self) {
        self.pending = None;
    }

    pub fn sync_target(&mut self) {
        self.target.copy_values_from(&self.online);
    }
}

fn check_gradient<T: Real>(
    agent: usize,
    what: &'static str,
    g: &[T],
    expected: usize,
) -> Result<(), AgentError> {
    if g.len() != expected {
        return Err(AgentError::GradientLength {
            agent,
            what,
            got: g.len(),
            expected,
        });
    }
    if let Some(index) = g.iter().position(|v| !v.is_finite()) {
        return Err(AgentError::GradientNotFinite { agent, what, index });
    }
    Ok(())
}
