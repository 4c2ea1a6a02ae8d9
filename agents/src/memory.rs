//! The agent's own episode memory: its observations and actions, keyed by episode id.
//! It holds the same episodes as the BS's replay (same capacity, same insertion order), so
//! that an update's batch of ids finds its data on both sides.

use std::collections::{HashMap, VecDeque};

use armarl_protocol::ids::EpisodeId;

/// One episode as the agent saw and played it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    /// Observations `[T, obs]`.
    pub obs: Vec<f32>,
    /// The actions the network chose (indices into its own action set) `[T]`.
    pub actions: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMemory {
    capacity: usize,
    order: VecDeque<EpisodeId>,
    episodes: HashMap<EpisodeId, EpisodeRecord>,
}

impl EpisodeMemory {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            order: VecDeque::new(),
            episodes: HashMap::new(),
        }
    }

    /// Stores an episode, evicting the oldest beyond capacity. A repeated id replaces the
    /// stored episode.
    pub fn insert(&mut self, id: EpisodeId, record: EpisodeRecord) {
        if self.episodes.insert(id, record).is_none() {
            self.order.push_back(id);
        }
        while self.order.len() > self.capacity {
            if let Some(old) = self.order.pop_front() {
                self.episodes.remove(&old);
            }
        }
    }

    pub fn get(&self, id: &EpisodeId) -> Option<&EpisodeRecord> {
        self.episodes.get(id)
    }

    pub fn len(&self) -> usize {
        self.order.len()
    }

    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Stored ids, oldest first.
    pub fn ids(&self) -> impl Iterator<Item = &EpisodeId> {
        self.order.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(a: u32) -> EpisodeRecord {
        EpisodeRecord {
            obs: vec![0.0; 2],
            actions: vec![a],
        }
    }

    #[test]
    fn evicts_the_oldest_beyond_capacity() {
        let mut m = EpisodeMemory::new(2);
        m.insert(EpisodeId::train(0), rec(0));
        m.insert(EpisodeId::train(1), rec(1));
        m.insert(EpisodeId::train(2), rec(2));
        assert_eq!(m.len(), 2);
        assert!(m.get(&EpisodeId::train(0)).is_none());
        assert_eq!(m.get(&EpisodeId::train(2)).unwrap().actions, [2]);
        m.insert(EpisodeId::train(1), rec(9));
        assert_eq!(m.len(), 2, "replacing does not grow the memory");
        assert_eq!(
            m.ids().copied().collect::<Vec<_>>(),
            [EpisodeId::train(1), EpisodeId::train(2)]
        );
    }
}
