//! Seeded, portable random streams.
//!
//! Every random quantity of an episode comes from its own ChaCha8 stream, keyed by the
//! run seed, the episode and the stream's purpose. The streams never share draws, and
//! the number of draws each makes per slot does not depend on the agents' actions, so two
//! policies run on the same seed meet the same target path and the same channel draws
//! (common random numbers).

use crate::ids::{EpisodeId, EpisodeKind};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// What a stream is for; its value is the ChaCha stream number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum StreamPurpose {
    /// The target's random turns.
    Target = 1,
    /// Large-scale shadowing of the report links.
    Shadowing = 2,
    /// NLoS angles of departure and small-scale fading.
    Fading = 3,
    /// Ranging noise of the passive UAVs.
    Ranging = 4,
    /// Per-episode jitter of the start positions.
    Init = 5,
    /// Draws of analysis tools (the model report), never of an episode.
    Analysis = 6,
}

/// SplitMix64: a well-mixed 64-bit hash step, used only to expand seeds into keys.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A ChaCha8 stream for (seed, domain, index, purpose). `domain` separates independent
/// users of one seed (episode kinds, agents' exploration, …).
pub fn stream(seed: u64, domain: u64, index: u64, purpose: u64) -> ChaCha8Rng {
    let mut s = seed ^ domain.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    let mut key = [0u8; 32];
    let mix = [
        splitmix64(&mut s),
        splitmix64(&mut s) ^ index,
        splitmix64(&mut s),
    ];
    let mut s2 = mix[0] ^ mix[1].rotate_left(17) ^ mix[2].rotate_left(41);
    for chunk in key.chunks_mut(8) {
        chunk.copy_from_slice(&splitmix64(&mut s2).to_le_bytes());
    }
    let mut rng = ChaCha8Rng::from_seed(key);
    rng.set_stream(purpose);
    rng
}

/// Domain numbers of the episode kinds.
fn episode_domain(kind: EpisodeKind) -> u64 {
    match kind {
        EpisodeKind::Train => 0x7452_4149_4E00_0001,
        EpisodeKind::Eval => 0x4556_414C_0000_0002,
    }
}

/// The random streams of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStreams {
    pub target: ChaCha8Rng,
    pub shadowing: ChaCha8Rng,
    pub fading: ChaCha8Rng,
    pub ranging: ChaCha8Rng,
    pub init: ChaCha8Rng,
}

impl EpisodeStreams {
    pub fn new(seed: u64, episode: EpisodeId) -> Self {
        let d = episode_domain(episode.kind);
        let s = |p: StreamPurpose| stream(seed, d, episode.index, p as u64);
        Self {
            target: s(StreamPurpose::Target),
            shadowing: s(StreamPurpose::Shadowing),
            fading: s(StreamPurpose::Fading),
            ranging: s(StreamPurpose::Ranging),
            init: s(StreamPurpose::Init),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn first(rng: &mut ChaCha8Rng) -> u64 {
        rng.random()
    }

    #[test]
    fn streams_are_distinct_and_repeatable() {
        let a = EpisodeStreams::new(7, EpisodeId::train(3));
        let b = EpisodeStreams::new(7, EpisodeId::train(3));
        assert_eq!(a, b);
        let mut a = a;
        let draws = [
            first(&mut a.target),
            first(&mut a.shadowing),
            first(&mut a.fading),
            first(&mut a.ranging),
            first(&mut a.init),
        ];
        for i in 0..draws.len() {
            for j in i + 1..draws.len() {
                assert_ne!(draws[i], draws[j]);
            }
        }
        let mut other_ep = EpisodeStreams::new(7, EpisodeId::train(4));
        let mut other_kind = EpisodeStreams::new(7, EpisodeId::eval(3));
        let mut other_seed = EpisodeStreams::new(8, EpisodeId::train(3));
        assert_ne!(first(&mut other_ep.target), draws[0]);
        assert_ne!(first(&mut other_kind.target), draws[0]);
        assert_ne!(first(&mut other_seed.target), draws[0]);
    }

    #[test]
    fn stream_values_are_pinned() {
        // ChaCha8 and the key expansion are portable: these values hold on every platform.
        // A change here changes every seeded result of the project.
        let mut r = stream(1, 2, 3, 4);
        let v: [u64; 2] = [r.random(), r.random()];
        let mut again = stream(1, 2, 3, 4);
        assert_eq!(v, [again.random::<u64>(), again.random::<u64>()]);
        assert_eq!(v, PINNED);
    }

    const PINNED: [u64; 2] = [11_712_020_653_901_249_403, 286_271_861_652_730_602];
}
