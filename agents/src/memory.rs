//! The agent's own episode memory: its observations and actions, keyed by episode id. It
//! is an [`EpisodeStore`], as the BS's replay is, so that with the same capacity and
//! insertion order an update's batch of ids finds its data on both sides.

use armarl_protocol::episodes::EpisodeStore;

/// One episode as the agent saw and played it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    /// Observations `[T, obs]`.
    pub obs: Vec<f32>,
    /// The actions the network chose (indices into its own action set) `[T]`.
    pub actions: Vec<u32>,
}

pub type EpisodeMemory = EpisodeStore<EpisodeRecord>;
