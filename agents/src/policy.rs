//! Policies that need no learning.

use armarl_sim_world::streams::stream;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Domain of the agents' action streams (separate from every world stream).
const ACTION_DOMAIN: u64 = 0x4143_5449_4F4E_0001;

/// Picks every action uniformly from the agent's action set, from a stream seeded by the
/// run seed and the agent's index, so that a run is repeatable and agents do not share
/// draws.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    actions: u64,
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    pub fn new(seed: u64, agent: usize, action_count: usize) -> Self {
        Self {
            actions: action_count.max(1) as u64,
            rng: stream(seed, ACTION_DOMAIN, agent as u64, 0),
        }
    }

    pub fn act(&mut self) -> u64 {
        self.rng.random_range(0..self.actions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covers_the_action_set_uniformly_and_repeatably() {
        let mut p = RandomPolicy::new(3, 1, 800);
        let mut counts = vec![0u32; 800];
        let draws: Vec<u64> = (0..80_000).map(|_| p.act()).collect();
        for &a in &draws {
            counts[a as usize] += 1;
        }
        // Expected 100 per action; 6 standard deviations is ±60.
        assert!(
            counts.iter().all(|&c| (40..=160).contains(&c)),
            "{:?}",
            counts.iter().min()
        );
        let mut again = RandomPolicy::new(3, 1, 800);
        assert!(draws.iter().all(|&a| a == again.act()));
        let mut other_agent = RandomPolicy::new(3, 2, 800);
        let other: Vec<u64> = (0..20).map(|_| other_agent.act()).collect();
        assert_ne!(other, draws[..20]);
    }
}
