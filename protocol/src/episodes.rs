//! Per-episode data keyed by episode id, with a capacity: the agents' episode memories and
//! the BS's replay are both this store, so that with the same capacity and the same
//! insertion order they always hold the same episodes.

use std::collections::{HashMap, VecDeque};

use crate::ids::EpisodeId;

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeStore<V> {
    capacity: usize,
    order: VecDeque<EpisodeId>,
    items: HashMap<EpisodeId, V>,
}

impl<V> EpisodeStore<V> {
    /// A store of at most `capacity` episodes (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            order: VecDeque::new(),
            items: HashMap::new(),
        }
    }

    /// Stores an episode, evicting the oldest beyond capacity. A repeated id replaces the
    /// stored value and keeps its place.
    pub fn insert(&mut self, id: EpisodeId, value: V) {
        if self.items.insert(id, value).is_none() {
            self.order.push_back(id);
        }
        while self.order.len() > self.capacity {
            if let Some(old) = self.order.pop_front() {
                self.items.remove(&old);
            }
        }
    }

    pub fn get(&self, id: &EpisodeId) -> Option<&V> {
        self.items.get(id)
    }

    pub fn len(&self) -> usize {
        self.order.len()
    }

    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Stored ids, oldest first.
    pub fn ids(&self) -> &VecDeque<EpisodeId> {
        &self.order
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evicts_the_oldest_beyond_capacity() {
        let mut m = EpisodeStore::new(2);
        m.insert(EpisodeId::train(0), 0);
        m.insert(EpisodeId::train(1), 1);
        m.insert(EpisodeId::train(2), 2);
        assert_eq!(m.len(), 2);
        assert!(m.get(&EpisodeId::train(0)).is_none());
        assert_eq!(m.get(&EpisodeId::train(2)), Some(&2));
        m.insert(EpisodeId::train(1), 9);
        assert_eq!(m.len(), 2, "replacing does not grow the store");
        assert_eq!(m.get(&EpisodeId::train(1)), Some(&9));
        assert_eq!(
            m.ids().iter().copied().collect::<Vec<_>>(),
            [EpisodeId::train(1), EpisodeId::train(2)]
        );
    }
}
