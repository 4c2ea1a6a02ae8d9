//! The BS's half of learning (Algorithm 1, steps 2–3): the coordinator and mixer, their
//! target copies, the weighted TD loss of eq. loss_updated with double-Q targets, the
//! replay of rewards, and the update that returns each agent's `∂L/∂Q_k` and `∂L/∂χ_k`.
//!
//! Modules:
//! - [`coordinator`]: the attention-based coordinator that turns χ histories into Ω_t.
//! - [`mixer`]: the QMIX-style hypernetwork mixer conditioned on a state.
//! - [`replay`]: rewards by episode id, and batch sampling.
//! - `mixing`: which of them a scheme combines the agents' values with ([`Mixing`]);
//! - `td`: the weighted TD loss with its targets.

pub mod coordinator;
pub mod mixer;
mod mixing;
pub mod replay;
mod td;

use std::path::Path;

use armarl_nn::checkpoint::{Checkpoint, CheckpointError, TensorSet};
use armarl_nn::{Adam, Module, Real};
use armarl_protocol::RunConfig;
use armarl_protocol::config::{Algo, Split};
use armarl_protocol::contract::streams::stream;
use armarl_protocol::ids::EpisodeId;
use armarl_protocol::wire::agent_to_bs::tensors_len;
use armarl_protocol::wire::{episode_code, episode_from_code};
use rand_chacha::ChaCha8Rng;

use coordinator::{CoordinatorCache, CoordinatorConfig};
use mixer::MixerCache;
pub use mixing::Mixing;
use replay::Replay;
use td::weighted_td;

const INIT_DOMAIN: u64 = 0x4253_494E_4954_0001;
const SAMPLE_DOMAIN: u64 = 0x4253_5341_4D50_0002;

/// What the BS learner needs, derived from the run config.
#[derive(Debug, Clone, PartialEq)]
pub struct BsConfig {
    pub algo: Algo,
    /// The agents, slots and χ size, and the coordinator's dimension, heads and band.
    pub shape: CoordinatorConfig,
    pub embed: usize,
    pub gamma: f64,
    pub delta: f64,
    pub lr: f64,
    pub grad_clip: f64,
    pub target_sync: u64,
    pub batch: usize,
    pub buffer: usize,
    pub seed: u64,
    /// `learning.split = "acting"`: the replay keeps each agent's acting values, and an
    /// update is computed on them.
    pub acting_split: bool,
}

impl BsConfig {
    pub fn from_run(c: &RunConfig) -> Self {
        let l = &c.learning;
        Self {
            algo: l.algo,
            shape: CoordinatorConfig {
                agents: c.uav_count(),
                slots: c.motion.episode_slots,
                chi_dim: l.hidden,
                dim: l.coordinator_dim,
                heads: l.coordinator_heads,
                band: l.history_slots,
            },
            embed: l.mixer_embed,
            gamma: l.gamma,
            delta: l.delta,
            lr: l.lr,
            grad_clip: l.grad_clip,
            target_sync: l.target_sync_updates as u64,
            batch: l.batch_episodes,
            buffer: l.buffer_episodes,
            seed: c.seeds.seed,
            acting_split: l.split == Split::Acting,
        }
    }
}

/// One agent's tensors for an update, batch-major (`b·T + t`): the parts of its
/// [`Tensors`](armarl_protocol::wire::agent_to_bs::Tensors) payload, whose layout is the
/// protocol's.
pub type AgentBatch<'a, T> = armarl_protocol::wire::agent_to_bs::TensorParts<'a, T>;

/// The loss and what goes back to the agents.
#[derive(Debug, Clone, PartialEq)]
pub struct LossOutput<T> {
    pub loss: f64,
    /// `∂L/∂Q_k` per agent `[B, T]`.
    pub dq: Vec<Vec<T>>,
    /// `∂L/∂χ_k` per agent `[B, T, H]`.
    pub dchi: Vec<Vec<T>>,
    /// Mean `Q_G` and mean TD target of the batch.
    pub mean_q: f64,
    pub mean_target: f64,
}

/// What an update did.
#[derive(Debug, Clone, PartialEq)]
pub struct BsUpdate<T> {
    pub output: LossOutput<T>,
    /// Number of this update (counted from 0).
    pub update_no: u64,
    /// Whether every target network is synced after this update.
    pub sync_targets: bool,
    /// The BS's own gradient norm before clipping.
    pub grad_norm: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BsError {
    #[error("expected tensors from {expected} agents, got {got}")]
    AgentCount { expected: usize, got: usize },
    #[error("agent {agent}: {what} has {got} values, expected {expected}")]
    Length {
        agent: usize,
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("agent {agent}: {what} value {index} is not finite")]
    NotFinite {
        agent: usize,
        what: &'static str,
        index: usize,
    },
    #[error("episode {0:?} is not in the replay")]
    UnknownEpisode(EpisodeId),
    #[error("episode {0:?} has no acting values of every agent in the replay")]
    NoActingValues(EpisodeId),
    #[error("the rewards of episode {episode:?} have {got} slots, expected {expected}")]
    RewardLength {
        episode: EpisodeId,
        got: usize,
        expected: usize,
    },
    #[error("the update produced a non-finite loss or gradient; it was not applied")]
    NonFiniteUpdate,
}

impl BsError {
    /// A non-finite input or result: the update is skipped everywhere, the run goes on.
    pub fn is_non_finite(&self) -> bool {
        matches!(self, BsError::NotFinite { .. } | BsError::NonFiniteUpdate)
    }
}

/// The learning half of the BS.
pub struct BsLearner<T: Real> {
    pub config: BsConfig,
    pub online: Mixing<T>,
    pub target: Mixing<T>,
    pub adam: Adam<T>,
    pub replay: Replay,
    sampler: ChaCha8Rng,
    /// Updates applied so far.
    pub updates: u64,
    /// Updates skipped because a tensor, the loss or a gradient was not finite.
    pub skipped: u64,
    /// Forward caches kept between updates so that their buffers are reused.
    caches: Caches<T>,
}

#[derive(Default)]
struct Caches<T> {
    coordinator: CoordinatorCache<T>,
    coordinator_target: CoordinatorCache<T>,
    mixer: MixerCache<T>,
    mixer_target: MixerCache<T>,
}

/// `[N, K, width]` from K sources of `[N, width]`.
fn interleave<T: Real>(sources: &[&[T]], rows: usize, width: usize) -> Vec<T> {
    let k = sources.len();
    let mut out = vec![T::zero(); rows * k * width];
    for (a, src) in sources.iter().enumerate() {
        for n in 0..rows {
            out[(n * k + a) * width..(n * k + a + 1) * width]
                .copy_from_slice(&src[n * width..(n + 1) * width]);
        }
    }
    out
}

impl<T: Real> BsLearner<T> {
    pub fn new(config: BsConfig) -> Self {
        let mut rng = stream(config.seed, INIT_DOMAIN, 0, 0);
        let online = Mixing::new(&config, &mut rng);
        let target = online.clone();
        let adam = Adam::new(&online, config.lr);
        Self {
            replay: Replay::new(config.buffer),
            sampler: stream(config.seed, SAMPLE_DOMAIN, 0, 0),
            config,
            online,
            target,
            adam,
            updates: 0,
            skipped: 0,
            caches: Caches::default(),
        }
    }

    /// Stores a finished training episode's rewards.
    pub fn store_episode(&mut self, id: EpisodeId, rewards: Vec<f32>) {
        self.replay.insert(id, rewards);
    }

    /// Stores a finished training episode's rewards with each agent's acting values (one
    /// episode's tensors payload each, decoded), for the acting split.
    pub fn store_acted_episode(&mut self, id: EpisodeId, rewards: Vec<f32>, acted: Vec<Vec<f32>>) {
        self.replay.insert_acted(id, rewards, acted);
    }

    /// With the acting split: each agent's tensors payload of the batch `ids`
    /// (batch-major, in payload order), assembled from the episodes' acting values, for
    /// [`Self::update`] to read as the agents' tensors.
    pub fn acted_batch(&self, ids: &[EpisodeId]) -> Result<Vec<Vec<f32>>, BsError> {
        let shape = &self.config.shape;
        self.replay
            .acted_batch(ids, shape.agents, shape.slots, shape.chi_dim)
    }

    /// The next update's batch of episode ids, once the replay holds a batch.
    pub fn sample_batch(&mut self) -> Option<Vec<EpisodeId>> {
        self.replay.sample(self.config.batch, &mut self.sampler)
    }

    fn check(&self, agents: &[AgentBatch<'_, T>], rows: usize) -> Result<(), BsError> {
        let (k, h) = (self.config.shape.agents, self.config.shape.chi_dim);
        if agents.len() != k {
            return Err(BsError::AgentCount {
                expected: k,
                got: agents.len(),
            });
        }
        for (agent, a) in agents.iter().enumerate() {
            for (what, v, n) in [
                ("Q", a.q_taken, rows),
                ("chi", a.chi, rows * h),
                ("target Q", a.q_target, rows),
                ("target chi", a.chi_target, rows * h),
            ] {
                if v.len() != n {
                    return Err(BsError::Length {
                        agent,
                        what,
                        got: v.len(),
                        expected: n,
                    });
                }
                if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                    return Err(BsError::NotFinite { agent, what, index });
                }
            }
        }
        Ok(())
    }

    /// The loss of eq. loss_updated for rewards `[B, T]` and the agents' tensors, with the
    /// gradients of the BS's own parameters accumulated (after zeroing) and the agents'
    /// gradients returned. Nothing is updated.
    pub fn loss_and_grads(
        &mut self,
        rewards: &[T],
        agents: &[AgentBatch<'_, T>],
    ) -> Result<LossOutput<T>, BsError> {
        let (h, t) = (self.config.shape.chi_dim, self.config.shape.slots);
        let rows = rewards.len();
        self.check(agents, rows)?;
        let batch = rows / t;
        let gamma = T::of(self.config.gamma);
        let delta = T::of(self.config.delta);
        let q = interleave(
            &agents.iter().map(|a| a.q_taken).collect::<Vec<_>>(),
            rows,
            1,
        );
        let qt = interleave(
            &agents.iter().map(|a| a.q_target).collect::<Vec<_>>(),
            rows,
            1,
        );
        self.online.zero_grad();
        if let Mixing::Independent = self.online {
            return Ok(self.independent_loss(&q, &qt, rewards));
        }
        let tokens = interleave(&agents.iter().map(|a| a.chi).collect::<Vec<_>>(), rows, h);
        let tokens_t = interleave(
            &agents.iter().map(|a| a.chi_target).collect::<Vec<_>>(),
            rows,
            h,
        );
        let (q_g, q_g_t, omega) = self.mix(&q, &qt, &tokens, &tokens_t, batch, rows);
        let td = weighted_td(&q_g, &q_g_t, rewards, t, gamma, delta);
        let (dq_flat, dchi_flat) = self.unmix(&q, &tokens, &omega, &td.grad, rows);
        let (dq, dchi) = self.per_agent(&dq_flat, &dchi_flat, rows);
        Ok(LossOutput {
            loss: td.loss,
            dq,
            dchi,
            mean_q: td.mean_q,
            mean_target: td.mean_target,
        })
    }

    /// Independent Q: each agent's own TD loss on the shared reward, averaged over agents.
    fn independent_loss(&self, q: &[T], qt: &[T], rewards: &[T]) -> LossOutput<T> {
        let (k, h, t) = (
            self.config.shape.agents,
            self.config.shape.chi_dim,
            self.config.shape.slots,
        );
        let rows = rewards.len();
        let gamma = T::of(self.config.gamma);
        let delta = T::of(self.config.delta);
        let mut out = LossOutput {
            loss: 0.0,
            dq: Vec::with_capacity(k),
            dchi: vec![vec![T::zero(); rows * h]; k],
            mean_q: 0.0,
            mean_target: 0.0,
        };
        let share = T::of(1.0 / k as f64);
        for a in 0..k {
            let qa: Vec<T> = (0..rows).map(|n| q[n * k + a]).collect();
            let qta: Vec<T> = (0..rows).map(|n| qt[n * k + a]).collect();
            let td = weighted_td(&qa, &qta, rewards, t, gamma, delta);
            out.loss += td.loss / k as f64;
            out.mean_q += td.mean_q / k as f64;
            out.mean_target += td.mean_target / k as f64;
            out.dq
                .push(td.grad.into_iter().map(|g| g * share).collect());
        }
        out
    }

    /// `Q_G`, online and target, from the agents' Q values (`q`, `qt`) and tokens
    /// (`tokens`, `tokens_t`), each row's agents side by side; and the coordinator's
    /// weights ω (empty unless it attends).
    fn mix(
        &mut self,
        q: &[T],
        qt: &[T],
        tokens: &[T],
        tokens_t: &[T],
        batch: usize,
        rows: usize,
    ) -> (Vec<T>, Vec<T>, Vec<T>) {
        let k = self.config.shape.agents;
        let caches = &mut self.caches;
        match (&self.online, &self.target) {
            (
                Mixing::Attention { coordinator, mixer },
                Mixing::Attention {
                    coordinator: tc,
                    mixer: tm,
                },
            ) => {
                let omega = coordinator.forward(tokens, batch, &mut caches.coordinator);
                let q_g = mixer.forward(q, &omega, rows, &mut caches.mixer);
                let omega_t = tc.forward(tokens_t, batch, &mut caches.coordinator_target);
                let q_g_t = tm.forward(qt, &omega_t, rows, &mut caches.mixer_target);
                (q_g, q_g_t, omega)
            }
            (Mixing::Concat { mixer }, Mixing::Concat { mixer: tm }) => (
                mixer.forward(q, tokens, rows, &mut caches.mixer),
                tm.forward(qt, tokens_t, rows, &mut caches.mixer_target),
                Vec::new(),
            ),
            _ => {
                let sum = |v: &[T]| -> Vec<T> {
                    v.chunks_exact(k)
                        .map(|c| c.iter().fold(T::zero(), |s, &x| s + x))
                        .collect()
                };
                (sum(q), sum(qt), Vec::new())
            }
        }
    }

    /// Back from `dL/dQ_G` to each row's agents: `(dL/dQ, dL/dχ)`, agents side by side.
    fn unmix(
        &mut self,
        q: &[T],
        tokens: &[T],
        omega: &[T],
        d_qg: &[T],
        rows: usize,
    ) -> (Vec<T>, Vec<T>) {
        let (k, h) = (self.config.shape.agents, self.config.shape.chi_dim);
        match &mut self.online {
            Mixing::Attention { coordinator, mixer } => {
                let (dq, d_omega) = mixer.backward(q, omega, &self.caches.mixer, d_qg);
                (
                    dq,
                    coordinator.backward(tokens, &self.caches.coordinator, &d_omega),
                )
            }
            Mixing::Concat { mixer } => mixer.backward(q, tokens, &self.caches.mixer, d_qg),
            _ => {
                let dq: Vec<T> = d_qg
                    .iter()
                    .flat_map(|&g| std::iter::repeat_n(g, k))
                    .collect();
                (dq, vec![T::zero(); rows * k * h])
            }
        }
    }

    /// The gradients split by agent: `(dq[a], dchi[a])` for each agent `a`.
    fn per_agent(&self, dq_flat: &[T], dchi_flat: &[T], rows: usize) -> (Vec<Vec<T>>, Vec<Vec<T>>) {
        let (k, h) = (self.config.shape.agents, self.config.shape.chi_dim);
        let mut dq = vec![vec![T::zero(); rows]; k];
        let mut dchi = vec![vec![T::zero(); rows * h]; k];
        for n in 0..rows {
            for a in 0..k {
                dq[a][n] = dq_flat[n * k + a];
                dchi[a][n * h..(n + 1) * h]
                    .copy_from_slice(&dchi_flat[(n * k + a) * h..(n * k + a + 1) * h]);
            }
        }
        (dq, dchi)
    }

    /// One update on episodes `ids`: loss, BS step, and the agents' gradients. A
    /// non-finite tensor, loss or gradient changes nothing but the [`Self::skipped`] count
    /// (the error says which: [`BsError::is_non_finite`]).
    pub fn update(
        &mut self,
        ids: &[EpisodeId],
        agents: &[AgentBatch<'_, T>],
    ) -> Result<BsUpdate<T>, BsError> {
        let result = self.try_update(ids, agents);
        if matches!(&result, Err(e) if e.is_non_finite()) {
            self.skipped += 1;
        }
        result
    }

    fn try_update(
        &mut self,
        ids: &[EpisodeId],
        agents: &[AgentBatch<'_, T>],
    ) -> Result<BsUpdate<T>, BsError> {
        let t = self.config.shape.slots;
        let mut rewards = Vec::with_capacity(ids.len() * t);
        for id in ids {
            let r = self
                .replay
                .rewards(id)
                .ok_or(BsError::UnknownEpisode(*id))?;
            if r.len() != t {
                return Err(BsError::RewardLength {
                    episode: *id,
                    got: r.len(),
                    expected: t,
                });
            }
            rewards.extend(r.iter().map(|&x| T::of(f64::from(x))));
        }
        let output = self.loss_and_grads(&rewards, agents)?;
        let finite = output.loss.is_finite()
            && self.online.grads_finite()
            && output
                .dq
                .iter()
                .chain(&output.dchi)
                .all(|v| v.iter().all(|x| x.is_finite()));
        if !finite {
            return Err(BsError::NonFiniteUpdate);
        }
        let grad_norm = self.online.clip_grad_norm(self.config.grad_clip);
        self.adam.step(&mut self.online);
        let update_no = self.updates;
        self.updates += 1;
        let sync_targets = self.updates % self.config.target_sync.max(1) == 0;
        if sync_targets {
            self.target.copy_values_from(&self.online);
        }
        Ok(BsUpdate {
            output,
            update_no,
            sync_targets,
            grad_norm,
        })
    }

    /// Saves everything the BS learner carries from one epoch to the next, atomically: the
    /// online and target coordinator and mixer, the optimizer state, the replay, the
    /// sampler's stream position and the update count; `epoch` is written beside them.
    pub fn save(&self, path: &Path, epoch: u64) -> Result<(), CheckpointError> {
        let mut set = TensorSet::new();
        set.add_module(&self.online);
        set.add_module_prefixed(&self.target, "target.");
        set.add_adam(&self.online, &self.adam, "adam");
        set.add_metadata("updates", &self.updates.to_string());
        set.add_metadata("skipped_updates", &self.skipped.to_string());
        set.add_metadata("epoch", &epoch.to_string());
        set.add_metadata("algo", &format!("{:?}", self.config.algo));
        set.add_metadata("sampler_word_pos", &self.sampler.get_word_pos().to_string());
        let record = armarl_protocol::config::schema::Record::current().metadata();
        record.iter().for_each(|(k, v)| set.add_metadata(k, v));
        let t = self.config.shape.slots;
        let ids: Vec<u64> = self.replay.ids().map(|&id| episode_code(id)).collect();
        let mut rewards = Vec::with_capacity(ids.len() * t);
        for id in self.replay.ids() {
            rewards.extend_from_slice(self.replay.rewards(id).unwrap_or(&[]));
        }
        set.add_plain("replay.episodes", &[ids.len()], &ids);
        set.add_plain("replay.rewards", &[ids.len(), t], &rewards);
        if self.config.acting_split {
            // Each episode's acting values `[E, N, 2T(1 + H)]`.
            let one = tensors_len(1, t, self.config.shape.chi_dim);
            let n = self.config.shape.agents;
            let mut acted = Vec::with_capacity(ids.len() * n * one);
            for id in self.replay.ids() {
                let values = self.replay.acted(id).unwrap_or(&[]);
                for k in 0..n {
                    match values.get(k) {
                        Some(v) if v.len() == one => acted.extend_from_slice(v),
                        _ => acted.extend(std::iter::repeat_n(f32::NAN, one)),
                    }
                }
            }
            set.add_plain("replay.acting", &[ids.len(), n, one], &acted);
        }
        set.save(path)
    }

    /// Loads what [`Self::save`] wrote and returns its epoch; on error nothing changes and
    /// the error names the file and what did not fit.
    pub fn load(&mut self, path: &Path) -> Result<u64, CheckpointError> {
        let ck = Checkpoint::open(path)?;
        let algo = format!("{:?}", self.config.algo);
        if ck.metadata("algo").as_deref() != Some(algo.as_str()) {
            return Err(CheckpointError::Metadata {
                path: path.display().to_string(),
                key: format!("algo (this run is {algo})"),
                found: ck.metadata("algo"),
            });
        }
        let mut online = self.online.clone();
        ck.load_module(&mut online)?;
        let mut target = self.target.clone();
        ck.load_module_prefixed(&mut target, "target.")?;
        let mut adam = self.adam.clone();
        ck.load_adam(&online, &mut adam, "adam")?;
        let updates = ck.metadata_number("updates")?;
        let skipped = ck.metadata_number("skipped_updates")?;
        let epoch = ck.metadata_number("epoch")?;
        let pos: u128 = ck.metadata_parsed("sampler_word_pos")?;
        let t = self.config.shape.slots;
        let (_, ids) = ck.read_plain("replay.episodes", &|s| s.len() == 1)?;
        let e = ids.len();
        let (_, rewards) = ck.read_plain("replay.rewards", &|s| s == [e, t])?;
        let (n, one) = (
            self.config.shape.agents,
            tensors_len(1, t, self.config.shape.chi_dim),
        );
        let acted = match self.config.acting_split {
            true => ck.read_plain("replay.acting", &|s| s == [e, n, one])?.1,
            false => Vec::new(),
        };
        // Each agent's values in turn, n per episode (none without the acting split).
        let mut values = acted.chunks_exact(one).map(<[f32]>::to_vec);
        let mut replay = Replay::new(self.config.buffer);
        for (i, &code) in ids.iter().enumerate() {
            replay.insert_acted(
                episode_from_code(code),
                rewards[i * t..(i + 1) * t].to_vec(),
                values.by_ref().take(n).collect(),
            );
        }
        self.online = online;
        self.target = target;
        self.adam = adam;
        self.updates = updates;
        self.skipped = skipped;
        self.sampler.set_word_pos(pos);
        self.replay = replay;
        Ok(epoch)
    }
}
