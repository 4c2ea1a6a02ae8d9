//! The BS's replay: each episode's rewards, keyed by episode id, and uniform sampling of
//! update batches from a seeded stream. It holds the same episodes as every agent's
//! memory (same capacity, same insertion order). With `learning.split = "acting"` it also
//! keeps each agent's values of the episode as the agent acted it.

use armarl_protocol::episodes::EpisodeStore;
use armarl_protocol::ids::EpisodeId;
use armarl_protocol::wire::agent_to_bs::{TensorParts, tensors_len};
use rand::Rng;

use super::BsError;

/// One stored episode.
#[derive(Debug, Clone, PartialEq)]
struct Stored {
    /// The rewards `[T]`.
    rewards: Vec<f32>,
    /// With the acting split, each agent's acting values: one episode's tensors payload
    /// (`Q_k` `[T]`, `χ_k` `[T, H]`, `Q⁻_k` `[T]`, `χ⁻_k` `[T, H]`); empty otherwise.
    acted: Vec<Vec<f32>>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    episodes: EpisodeStore<Stored>,
}

impl Replay {
    pub fn new(capacity: usize) -> Self {
        Self {
            episodes: EpisodeStore::new(capacity),
        }
    }

    pub fn insert(&mut self, id: EpisodeId, rewards: Vec<f32>) {
        self.insert_acted(id, rewards, Vec::new());
    }

    /// Stores an episode with each agent's acting values (see [`Stored`]).
    pub fn insert_acted(&mut self, id: EpisodeId, rewards: Vec<f32>, acted: Vec<Vec<f32>>) {
        self.episodes.insert(id, Stored { rewards, acted });
    }

    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Stored ids, oldest first.
    pub fn ids(&self) -> impl Iterator<Item = &EpisodeId> {
        self.episodes.ids().iter()
    }

    pub fn rewards(&self, id: &EpisodeId) -> Option<&[f32]> {
        self.episodes.get(id).map(|e| e.rewards.as_slice())
    }

    /// Each agent's acting values of episode `id` (empty when none were stored).
    pub fn acted(&self, id: &EpisodeId) -> Option<&[Vec<f32>]> {
        self.episodes.get(id).map(|e| e.acted.as_slice())
    }

    /// Each of `agents` agents' tensors payload of the batch `ids` (batch-major, in payload
    /// order: `Q_k` `[B, T]`, `χ_k` `[B, T, H]`, `Q⁻_k`, `χ⁻_k`) from the episodes' acting
    /// values, each a one-episode payload of `slots` T and χ of `chi` H values.
    pub fn acted_batch(
        &self,
        ids: &[EpisodeId],
        agents: usize,
        slots: usize,
        chi: usize,
    ) -> Result<Vec<Vec<f32>>, BsError> {
        // Per episode, each agent's four parts.
        let mut episodes = Vec::with_capacity(ids.len());
        for id in ids {
            let acted = self.acted(id).ok_or(BsError::UnknownEpisode(*id))?;
            let parts: Option<Vec<_>> = acted
                .iter()
                .map(|v| TensorParts::split(v.as_slice(), 1, slots, chi).map(|p| p.parts()))
                .collect();
            match parts {
                Some(p) if p.len() == agents => episodes.push(p),
                _ => return Err(BsError::NoActingValues(*id)),
            }
        }
        Ok((0..agents)
            .map(|k| {
                let mut out = Vec::with_capacity(tensors_len(ids.len(), slots, chi));
                for part in 0..4 {
                    for e in &episodes {
                        out.extend_from_slice(e[k][part]);
                    }
                }
                out
            })
            .collect())
    }

    /// `batch` distinct episode ids drawn uniformly (a partial Fisher–Yates shuffle of the
    /// stored order), or `None` while fewer are stored.
    pub fn sample<R: Rng>(&self, batch: usize, rng: &mut R) -> Option<Vec<EpisodeId>> {
        let order = self.episodes.ids();
        if batch == 0 || order.len() < batch {
            return None;
        }
        let mut idx: Vec<usize> = (0..order.len()).collect();
        for i in 0..batch {
            let j = rng.random_range(i..idx.len());
            idx.swap(i, j);
        }
        Some(idx[..batch].iter().map(|&i| order[i]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn samples_distinct_ids_uniformly_and_repeatably() {
        let mut r = Replay::new(10);
        for i in 0..10 {
            r.insert(EpisodeId::train(i), vec![0.0; 3]);
        }
        assert!(
            r.sample(11, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0))
                .is_none()
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut counts = [0u32; 10];
        for _ in 0..10_000 {
            let s = r.sample(3, &mut rng).unwrap();
            assert!(s[0] != s[1] && s[1] != s[2] && s[0] != s[2]);
            for id in s {
                counts[id.index as usize] += 1;
            }
        }
        // Each id appears in 3/10 of the batches: 3000 ± 5σ (σ ≈ 46).
        assert!(
            counts.iter().all(|&c| (2770..=3230).contains(&c)),
            "{counts:?}"
        );
        let a = r.sample(5, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let b = r.sample(5, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        assert_eq!(a, b);
    }

    #[test]
    fn evicts_the_oldest() {
        let mut r = Replay::new(2);
        for i in 0..3 {
            r.insert(EpisodeId::train(i), vec![i as f32]);
        }
        assert_eq!(r.len(), 2);
        assert!(r.rewards(&EpisodeId::train(0)).is_none());
        assert_eq!(r.rewards(&EpisodeId::train(2)), Some(&[2.0f32][..]));
    }
}
