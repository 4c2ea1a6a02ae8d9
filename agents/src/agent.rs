//! One learning agent: its online and target Q networks, ε-greedy acting with the hidden
//! state carried, its episode memory, and its half of an update (Algorithm 1, steps 2–3):
//! replay the batch through both networks and hand the BS `Q_k`, `χ_k`, the target value
//! at the online argmax and `χ^-_k`; then backpropagate the BS's `∂L/∂Q_k`, `∂L/∂χ_k`
//! through time and step its own Adam.

use std::path::Path;

use armarl_nn::checkpoint::{Checkpoint, CheckpointError, TensorSet};
use armarl_nn::{Adam, Module, Real};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, MovementMode, QHead};
use armarl_protocol::contract::actions::{Action, ActionSpace};
use armarl_protocol::contract::observation::ObservationLayout;
use armarl_protocol::contract::streams::stream;
use armarl_protocol::ids::EpisodeId;
use armarl_protocol::wire::{episode_code, episode_from_code};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::memory::{EpisodeMemory, EpisodeRecord};
use crate::network::{Head, NetKind, QNet, Unroll};

/// Domains of the agents' random streams.
const INIT_DOMAIN: u64 = 0x4147_4E54_494E_4954;
const EXPLORE_DOMAIN: u64 = 0x4147_4E54_4558_504C;
const PORT_DOMAIN: u64 = 0x4147_4E54_504F_5254;

/// Everything an agent needs to know, derived from the run config and its index.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentConfig {
    pub index: usize,
    pub kind: NetKind,
    pub obs_dim: usize,
    /// How the network scores the actions it chooses from.
    pub head: Head,
    /// With `no_fas`, a passive agent learns only its movement and its port is drawn
    /// uniformly from this many ports each slot.
    pub random_ports: Option<usize>,
    /// With `learning.movement = "straight"`, the movement every action of this agent
    /// takes (the network then scores its ports only, or nothing for the active UAV), and
    /// the port count that strides the wire's joint index.
    pub fixed_movement: Option<FixedMovement>,
    /// Where the port gains start in the observation, when the factorised head adds each
    /// port's own gain to its value (`learning.shared_port_scorer`).
    pub port_gain: Option<usize>,
    pub hidden: usize,
    pub slots: usize,
    pub lr: f64,
    pub grad_clip: f64,
    pub eps_start: f64,
    pub eps_end: f64,
    pub eps_anneal_steps: u64,
    pub buffer_episodes: usize,
    pub seed: u64,
}

impl AgentConfig {
    pub fn from_run(c: &RunConfig, index: usize) -> Self {
        let layout = ObservationLayout::new(c);
        let space = ActionSpace::new(&c.motion, c.fas.ports);
        let no_fas = c.learning.algo == Algo::NoFas && index > 0;
        let l = &c.learning;
        let fixed_movement = (l.movement == MovementMode::Straight).then(|| {
            let (heading_change, climb) = space.closest_to_level();
            FixedMovement {
                movement: space.encode(Action {
                    heading_change,
                    climb,
                    port: None,
                }),
                ports: if index == 0 { 1 } else { space.ports() as u64 },
            }
        });
        let movements = if fixed_movement.is_some() {
            1
        } else {
            space.movements()
        };
        let head = if index == 0 || no_fas {
            Head::Joint { actions: movements }
        } else {
            match l.q_head {
                QHead::Joint => Head::Joint {
                    actions: movements * space.ports(),
                },
                QHead::Factorised => Head::Factorised {
                    movements,
                    ports: space.ports(),
                },
            }
        };
        Self {
            index,
            kind: if l.algo == Algo::NoRnn {
                NetKind::Mlp
            } else {
                NetKind::Gru
            },
            obs_dim: layout.len(index),
            head,
            random_ports: no_fas.then_some(c.fas.ports),
            fixed_movement,
            port_gain: match head {
                Head::Factorised { .. } if l.shared_port_scorer => layout.port_gains_offset(),
                _ => None,
            },
            hidden: l.hidden,
            slots: c.motion.episode_slots,
            lr: l.lr,
            grad_clip: l.grad_clip,
            eps_start: l.eps_start,
            eps_end: l.eps_end,
            eps_anneal_steps: l.eps_anneal_steps,
            buffer_episodes: l.buffer_episodes,
            seed: c.seeds.seed,
        }
    }

    /// ε after `steps` training steps: linear from `eps_start` to `eps_end`.
    pub fn epsilon(&self, steps: u64) -> f64 {
        if self.eps_anneal_steps == 0 || steps >= self.eps_anneal_steps {
            return self.eps_end;
        }
        let f = steps as f64 / self.eps_anneal_steps as f64;
        self.eps_start + (self.eps_end - self.eps_start) * f
    }
}

/// The movement of a learner whose movement is frozen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FixedMovement {
    pub movement: u64,
    /// The stride of the wire's joint index `m·N + n`: a passive UAV's port count, 1 for
    /// the active UAV (whose network then has the one action 0).
    pub ports: u64,
}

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
            online = online.with_port_gain(offset);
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

    /// Ends the running episode; a training episode goes into the memory.
    pub fn end_episode(&mut self) -> Result<(), AgentError> {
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
        Ok(())
    }

    /// The forward half of an update over the episodes `ids`.
    pub fn update_forward(&mut self, ids: &[EpisodeId]) -> Result<AgentTensors<T>, AgentError> {
        let agent = self.config.index;
        let (b, t, d, h) = (
            ids.len(),
            self.config.slots,
            self.config.obs_dim,
            self.config.hidden,
        );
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

    /// Saves everything the agent carries from one epoch to the next, atomically: the online
    /// and target networks, the optimizer state, the episode memory, both random streams'
    /// positions and the step count. Loading it ([`Self::load`]) continues exactly.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let mut set = TensorSet::new();
        set.add_module(&self.online);
        set.add_module_prefixed(&self.target, TARGET_PREFIX);
        set.add_adam(&self.online, &self.adam, "adam");
        set.add_metadata("agent_index", &self.config.index.to_string());
        set.add_metadata("kind", self.config.kind.name());
        set.add_metadata("steps", &self.steps.to_string());
        set.add_metadata(
            "explore_rng_word_pos",
            &self.explore_rng.get_word_pos().to_string(),
        );
        set.add_metadata(
            "port_rng_word_pos",
            &self.port_rng.get_word_pos().to_string(),
        );
        let (t, d) = (self.config.slots, self.config.obs_dim);
        let ids: Vec<u64> = self
            .memory
            .ids()
            .iter()
            .map(|&id| episode_code(id))
            .collect();
        let mut obs = Vec::with_capacity(ids.len() * t * d);
        let mut actions = Vec::with_capacity(ids.len() * t);
        for id in self.memory.ids() {
            if let Some(r) = self.memory.get(id) {
                obs.extend_from_slice(&r.obs);
                actions.extend_from_slice(&r.actions);
            }
        }
        set.add_plain("memory.episodes", &[ids.len()], &ids);
        set.add_plain("memory.obs", &[ids.len(), t, d], &obs);
        set.add_plain("memory.actions", &[ids.len(), t], &actions);
        set.save(path)
    }

    /// Loads what [`Self::save`] wrote: networks, optimizer, memory, streams and steps. On
    /// error nothing changes and the error names the file and what did not fit.
    pub fn load(&mut self, path: &Path) -> Result<(), CheckpointError> {
        let ck = Checkpoint::open(path)?;
        let nets = self.read_networks(&ck)?;
        let state = self.read_state(&ck)?;
        self.set_networks(nets);
        self.set_state(state);
        Ok(())
    }

    /// Loads only the networks and optimizer state of a checkpoint (an agent swapped in
    /// with another one's weights keeps its own memory, streams and steps).
    pub fn load_networks(&mut self, path: &Path) -> Result<(), CheckpointError> {
        let ck = Checkpoint::open(path)?;
        let nets = self.read_networks(&ck)?;
        self.set_networks(nets);
        Ok(())
    }

    /// Loads only the memory, streams and steps of a checkpoint (the UAV's experience,
    /// whichever network flew it).
    pub fn load_state(&mut self, path: &Path) -> Result<(), CheckpointError> {
        let ck = Checkpoint::open(path)?;
        let state = self.read_state(&ck)?;
        self.set_state(state);
        Ok(())
    }

    fn read_networks(&self, ck: &Checkpoint) -> Result<Networks<T>, CheckpointError> {
        let kind = ck.metadata("kind");
        if kind.as_deref() != Some(self.config.kind.name()) {
            return Err(CheckpointError::Metadata {
                path: ck.path().to_string(),
                key: format!("kind (this agent is {})", self.config.kind.name()),
                found: kind,
            });
        }
        let mut online = self.online.clone();
        ck.load_module(&mut online)?;
        let mut target = self.target.clone();
        ck.load_module_prefixed(&mut target, TARGET_PREFIX)?;
        let mut adam = self.adam.clone();
        ck.load_adam(&online, &mut adam, "adam")?;
        Ok(Networks {
            online,
            target,
            adam,
        })
    }

    fn set_networks(&mut self, n: Networks<T>) {
        self.online = n.online;
        self.target = n.target;
        self.adam = n.adam;
    }

    fn read_state(&self, ck: &Checkpoint) -> Result<State, CheckpointError> {
        let index: usize = ck.metadata_parsed("agent_index")?;
        if index != self.config.index {
            return Err(CheckpointError::Metadata {
                path: ck.path().to_string(),
                key: format!("agent_index (this agent is {})", self.config.index),
                found: Some(index.to_string()),
            });
        }
        let steps = ck.metadata_number("steps")?;
        let explore: u128 = ck.metadata_parsed("explore_rng_word_pos")?;
        let port: u128 = ck.metadata_parsed("port_rng_word_pos")?;
        let (t, d) = (self.config.slots, self.config.obs_dim);
        let (_, ids) = ck.read_plain("memory.episodes", &|s| s.len() == 1)?;
        let e = ids.len();
        let (_, obs) = ck.read_plain("memory.obs", &|s| s == [e, t, d])?;
        let (_, actions) = ck.read_plain("memory.actions", &|s| s == [e, t])?;
        let mut memory = EpisodeMemory::new(self.config.buffer_episodes);
        for (i, &code) in ids.iter().enumerate() {
            memory.insert(
                episode_from_code(code),
                EpisodeRecord {
                    obs: obs[i * t * d..(i + 1) * t * d].to_vec(),
                    actions: actions[i * t..(i + 1) * t].to_vec(),
                },
            );
        }
        let mut explore_rng = self.explore_rng.clone();
        explore_rng.set_word_pos(explore);
        let mut port_rng = self.port_rng.clone();
        port_rng.set_word_pos(port);
        Ok(State {
            steps,
            explore_rng,
            port_rng,
            memory,
        })
    }

    fn set_state(&mut self, s: State) {
        self.steps = s.steps;
        self.explore_rng = s.explore_rng;
        self.port_rng = s.port_rng;
        self.memory = s.memory;
    }
}

struct Networks<T: Real> {
    online: QNet<T>,
    target: QNet<T>,
    adam: Adam<T>,
}

struct State {
    steps: u64,
    explore_rng: ChaCha8Rng,
    port_rng: ChaCha8Rng,
    memory: EpisodeMemory,
}

/// Checkpoint key prefix of the target network's copy.
const TARGET_PREFIX: &str = "target.";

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
