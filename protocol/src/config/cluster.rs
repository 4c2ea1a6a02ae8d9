//! The cluster's tables: how the processes wait for each other, the restart policy of
//! each, and how the tensors travel between the agents and the BS.

use serde::{Deserialize, Serialize};

use crate::codes::Precision;

/// How the training split's tensors and gradients travel between the agents and the BS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wire {
    /// `f32` (exact, the default), `bf16` or `int8` for Q, χ and their gradients
    /// (`protocol::wire::precision`).
    pub precision: Precision,
}

/// How the processes of a training cluster wait for each other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cluster {
    /// How long the BS waits for every role's hello, and a role for the BS's answer (s).
    pub hello_timeout_s: f64,
    /// How long any role waits for a peer's next message before it fails the run (s).
    pub peer_timeout_s: f64,
    /// What the launcher does when a process of the cluster dies.
    pub restart: Restarts,
}

/// The restart policy of each kind of process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Restarts {
    pub bs: RestartPolicy,
    pub world: RestartPolicy,
    /// Each agent's own count.
    pub agents: RestartPolicy,
}

/// When a process dies (killed, crashed, timed out), the launcher stops the epoch, starts
/// the cluster again from the last finished epoch's checkpoints and runs the epoch again —
/// at most `max_restarts` times for that process over the run, after waiting `backoff_s`,
/// doubled on each further restart up to `backoff_max_s`. A process that fails on its
/// input (a refused hello, a bad config or checkpoint) is never restarted: it would fail
/// again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestartPolicy {
    pub policy: Restart,
    pub max_restarts: u32,
    pub backoff_s: f64,
    /// The longest wait before a restart (s), however many came before it.
    pub backoff_max_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    Never,
    OnFailure,
}

impl RestartPolicy {
    /// The default: restarted up to 3 times, after 0.5 s, 1 s, 2 s (at most 30 s each,
    /// when more restarts are allowed).
    pub const ON_FAILURE: Self = Self {
        policy: Restart::OnFailure,
        max_restarts: 3,
        backoff_s: 0.5,
        backoff_max_s: 30.0,
    };

    /// The wait before restart number `n` (from 0), or None when no restart is allowed:
    /// `backoff_s · 2ⁿ`, at most `backoff_max_s`.
    pub fn backoff(&self, n: u32) -> Option<std::time::Duration> {
        (self.policy == Restart::OnFailure && n < self.max_restarts).then(|| {
            let doubled = self.backoff_s * 2f64.powi(n.min(60) as i32);
            std::time::Duration::from_secs_f64(doubled.min(self.backoff_max_s))
        })
    }
}
