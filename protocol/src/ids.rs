//! Ids as newtypes: a run's id and an episode's (its stream and number).

use serde::{Deserialize, Serialize};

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

    /// Episode `index` of the final evaluation: evaluation episodes from
    /// [`FINAL_EVAL_FIRST`] on, a stream of their own, disjoint from the per-epoch ones
    /// (`epochs.eval_episodes` is at most 10⁶).
    pub fn final_eval(index: u64) -> Self {
        Self::eval(FINAL_EVAL_FIRST + index)
    }
}

/// The first evaluation episode index of the final evaluation.
pub const FINAL_EVAL_FIRST: u64 = 1 << 32;

/// One training run; names its services and its shared-memory files, so that any number of
/// clusters share one machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct RunId(pub u64);

impl RunId {
    /// A fresh id from the clock and the process id (not from the run's seed: two runs of
    /// one seed at once must still not share services).
    pub fn fresh() -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let pid = u64::from(std::process::id());
        // splitmix64 of the two, so that ids started close together differ in every digit
        let mut z = nanos ^ pid.rotate_left(32);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        Self(z ^ (z >> 31))
    }

    /// The iceoryx2 file prefix of this run: every shared-memory file it creates starts
    /// with it.
    pub fn shm_prefix(self) -> String {
        format!("armarl_{self}_")
    }

    pub fn parse(s: &str) -> Option<Self> {
        (s.len() == 16)
            .then(|| u64::from_str_radix(s, 16).ok())
            .flatten()
            .map(Self)
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:016x}", self.0)
    }
}
