//! An agent's checkpoint: its networks, optimizer, memory, random streams and step count,
//! saved atomically and resumed exactly.

use std::path::Path;

use armarl_nn::checkpoint::{Checkpoint, CheckpointError, TensorSet};
use armarl_nn::{Adam, Real};
use rand_chacha::ChaCha8Rng;

use super::Agent;
use armarl_protocol::config::schema::Record;
use armarl_protocol::wire::{episode_code, episode_from_code};

use crate::memory::{EpisodeMemory, EpisodeRecord};
use crate::network::QNet;

impl<T: Real> Agent<T> {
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
        for (k, v) in Record::current().metadata() {
            set.add_metadata(k, &v);
        }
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
