//! Ids as newtypes, so that an agent index is never confused with an update number.

use serde::{Deserialize, Serialize};

/// Index of a controlled UAV: 0 is the active UAV, 1.. the passive ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct AgentIndex(pub u32);

impl AgentIndex {
    pub const ACTIVE: Self = Self(0);

    pub fn is_active(self) -> bool {
        self == Self::ACTIVE
    }

    pub fn as_usize(self) -> usize {
        self.0 as usize
    }
}

/// Which stream of episodes an episode belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EpisodeKind {
    /// Training episodes, seeded by `seeds.seed`.
    Train,
    /// Evaluation episodes, seeded by `seeds.eval_seed`: the same at every epoch.
    Eval,
}

/// One episode: its kind and its number within that kind. With the run's seeds it fixes the
/// episode's target path and every channel draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct EpisodeId {
    pub kind: EpisodeKind,
    pub index: u64,
}

impl EpisodeId {
    pub fn train(index: u64) -> Self {
        Self {
            kind: EpisodeKind::Train,
            index,
        }
    }

    pub fn eval(index: u64) -> Self {
        Self {
            kind: EpisodeKind::Eval,
            index,
        }
    }
}

/// Number of a learning update, counted from 0 over the whole run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct UpdateNo(pub u64);
